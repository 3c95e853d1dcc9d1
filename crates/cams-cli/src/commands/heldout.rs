//! `cams heldout`: the paper's quantitative comparison on demonstrations the planner never
//! saw. For each demonstration of a dataset folder (normally `cams dataset --split eval`,
//! whose instances no training set shares) it scores the demonstration itself (ground
//! truth), then plans from the demonstration's own condition (object, initial hand) and
//! scores the motion without and with the contact stage, on the demonstration's object
//! trajectory.

use std::io::Write;
use std::process::ExitCode;
use std::time::Instant;

use cams_core::hand::Hand;
use cams_eval::{EvalConfig, Report};
use cams_planner::{Condition, Latent};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;

use super::shared::{create_folder, in_order, progress_bar, same_folder};
use super::synth::{Task, grasp_of, latent_seed, load_planner, realize_in, scene_of, sequence_of};
use super::train::read_folder;
use crate::cli::{GlobalArgs, HeldoutArgs};
use crate::exit::InputError;

/// Pen, Mov and Art of one motion.
#[derive(Clone, Copy, Debug, Default, Serialize)]
struct Scores {
    penetration_percent: f64,
    contact_movement: f64,
    articulation: f64,
}

impl Scores {
    fn of(r: &Report) -> Self {
        Self {
            penetration_percent: r.penetration_percent,
            contact_movement: r.contact_movement,
            articulation: r.articulation,
        }
    }

    fn mean(all: impl Iterator<Item = Self>) -> Self {
        let (mut sum, mut n) = (Self::default(), 0.0);
        for s in all {
            sum.penetration_percent += s.penetration_percent;
            sum.contact_movement += s.contact_movement;
            sum.articulation += s.articulation;
            n += 1.0;
        }
        Self {
            penetration_percent: sum.penetration_percent / n,
            contact_movement: sum.contact_movement / n,
            articulation: sum.articulation / n,
        }
    }
}

/// One demonstration's three rows.
#[derive(Debug, Serialize)]
struct Row {
    file: String,
    style: String,
    grasp: Vec<String>,
    demonstration: Scores,
    without_contact_optimization: Scores,
    cams: Scores,
    plan_seconds: f64,
    synthesis_seconds: f64,
}

pub fn run(global: &GlobalArgs, args: &HeldoutArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    if args.limit == Some(0) {
        return Err(InputError("--limit must be at least 1".into()).into());
    }
    let folder = read_folder(&args.data, None, args.limit)?;
    let (files, records) = (&folder.files[..], &folder.demos[..]);
    let category = records[0].meta.category;
    // A train split scores a planner on what it learnt from: legal (a sanity check), but
    // not held out, which the table's title would otherwise claim.
    let split = folder
        .manifest
        .get("split")
        .and_then(|s| s.as_str())
        .map(str::to_string);
    if split.as_deref() == Some("train") && !global.quiet {
        eprintln!(
            "warning: {} is a train split (its manifest.json): planners are trained on such \
             demonstrations, so these scores are not held out; use `cams dataset --split eval`",
            args.data.display()
        );
    }
    let (planner, origin) = load_planner(
        args.model.as_deref(),
        category,
        records[0].object.parts.len(),
        records[0].trajectory.stage_end_frames.len(),
        global.quiet,
    )?;
    if let Some(dir) = &args.save {
        // Not among the dataset's own files (`cams dataset --glb` writes `<demo>.glb`
        // too); over an earlier save's only with --force.
        if same_folder(dir, &args.data) {
            return Err(InputError(format!(
                "--save {}: that is the --data folder; save into another one",
                dir.display()
            ))
            .into());
        }
        // Two demonstrations may not claim one file (`x.npz`'s stage 1 and `x-stage1.npz`).
        let mut claimed: std::collections::HashMap<std::path::PathBuf, &std::path::Path> =
            std::collections::HashMap::new();
        for f in files {
            for suffix in SUFFIXES {
                if let Some(other) = claimed.insert(saved_path(dir, f, suffix), f.as_path()) {
                    return Err(InputError(format!(
                        "--save {}: {} and {} would both be saved as {}; rename one",
                        dir.display(),
                        other.display(),
                        f.display(),
                        saved_path(dir, f, suffix).display()
                    ))
                    .into());
                }
            }
        }
        if !args.force
            && let Some(existing) = files
                .iter()
                .flat_map(|f| SUFFIXES.map(|suffix| saved_path(dir, f, suffix)))
                .find(|p| p.exists())
        {
            return Err(InputError(format!(
                "--save {}: {} exists; pass --force to replace it or choose another --save",
                dir.display(),
                existing.display()
            ))
            .into());
        }
        create_folder("--save", dir)?;
    }
    let hand = Hand::open();
    let config = EvalConfig::default();
    let progress = progress_bar(
        global,
        records.len(),
        "{bar:30} {pos}/{len} demonstrations  {elapsed} (eta {eta})",
    );
    let rows: Vec<anyhow::Result<Row>> = files
        .par_iter()
        .zip(records)
        .map(|(file, record)| {
            let task = Task {
                hand: &hand,
                object: &record.object,
                trajectory: &record.trajectory,
                initial_hand: &record.hand_params[0],
            };
            let demo = super::dataset::sequence_of(record, &hand)?;
            let clock = Instant::now();
            let condition = Condition::new(
                &record.object,
                &record.trajectory.states[0],
                &record.hand_params[0],
                planner.config().points_per_part,
                args.seed,
            );
            let plan = if args.ground_truth_plans {
                record.plan.clone()
            } else {
                planner.sample(&condition, &Latent::Seed(latent_seed(args.seed, 0)))?
            };
            let plan_seconds = clock.elapsed().as_secs_f64();
            let clock = Instant::now();
            let scene = scene_of(&task, &plan)?;
            let synthesis = realize_in(&scene, true)?;
            let synthesis_seconds = clock.elapsed().as_secs_f64();
            // The three scorings share the synthesis' part BVHs.
            let part_bvhs: Vec<_> = scene.surfaces().iter().map(|s| &s.bvh).collect();
            let evaluator = cams_eval::Evaluator::with_bvhs(&record.object, &part_bvhs);
            let score = |motion: &[cams_core::hand::HandParams], suffix: &str| -> anyhow::Result<Scores> {
                let mut seq = sequence_of(&task, category, motion, Some(&synthesis.contacts), &plan)?;
                let report = evaluator.evaluate(&seq, &hand, &config);
                if let Some(dir) = &args.save {
                    report.store_in(&mut seq);
                    cams_io::write_sequence_glb(&saved_path(dir, file, suffix), &seq, &hand)?;
                }
                Ok(Scores::of(&report))
            };
            let row = Row {
                file: file.file_name().unwrap_or_default().to_string_lossy().into_owned(),
                style: record.meta.style.clone(),
                grasp: grasp_of(&plan, &record.object),
                demonstration: Scores::of(&evaluator.evaluate(&demo, &hand, &config)),
                without_contact_optimization: score(&synthesis.stage1_hand_params, SUFFIXES[1])?,
                cams: score(&synthesis.hand_params, SUFFIXES[0])?,
                plan_seconds,
                synthesis_seconds,
            };
            progress.inc(1);
            Ok(row)
        })
        .collect();
    let rows = in_order(rows)?;
    progress.finish_and_clear();

    let demonstrations = Scores::mean(rows.iter().map(|r| r.demonstration));
    let without = Scores::mean(rows.iter().map(|r| r.without_contact_optimization));
    let cams = Scores::mean(rows.iter().map(|r| r.cams));
    let n = rows.len() as f64;
    let plan_seconds = rows.iter().map(|r| r.plan_seconds).sum::<f64>() / n;
    let synthesis_seconds = rows.iter().map(|r| r.synthesis_seconds).sum::<f64>() / n;
    let mut out = std::io::stdout().lock();
    if global.json {
        let value = json!({
            "category": category.name(),
            "data": args.data,
            "split": split,
            "planner": origin,
            "ground_truth_plans": args.ground_truth_plans,
            "seed": args.seed,
            "demonstrations": rows.len(),
            "mean": {
                "demonstration": demonstrations,
                "without_contact_optimization": without,
                "cams": cams,
            },
            "mean_plan_seconds": plan_seconds,
            "mean_synthesis_seconds": synthesis_seconds,
            "elapsed_seconds": started.elapsed().as_secs_f64(),
            "rows": rows,
        });
        writeln!(out, "{value}")?;
    } else if !global.quiet {
        let plans = if args.ground_truth_plans {
            "the demonstrations' own plans".to_string()
        } else {
            format!("planner: {origin}")
        };
        let kind = if split.as_deref() == Some("train") {
            "train-split (not held-out)"
        } else {
            "held-out"
        };
        writeln!(out, "{} {kind} {} demonstrations, {plans}", rows.len(), category.name())?;
        writeln!(out, "{:<34} {:>8} {:>6} {:>6}", "", "Pen %", "Mov", "Art")?;
        for (name, s) in [
            ("demonstrations (ground truth)", demonstrations),
            ("cams without contact optimization", without),
            ("cams", cams),
        ] {
            writeln!(
                out,
                "{name:<34} {:>8.3} {:>6.3} {:>6.3}",
                s.penetration_percent, s.contact_movement, s.articulation
            )?;
        }
        writeln!(
            out,
            "mean per demonstration: plan {plan_seconds:.3} s, synthesis {synthesis_seconds:.3} s; total {:.1} s",
            started.elapsed().as_secs_f64()
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The name suffixes of `--save`'s files: the synthesis, and its stage 1 alone.
const SUFFIXES: [&str; 2] = ["", "-stage1"];

/// Where `--save` puts a demonstration's motion: `<demo><suffix>.glb` in `dir`.
fn saved_path(dir: &std::path::Path, demo: &std::path::Path, suffix: &str) -> std::path::PathBuf {
    let name = demo.file_stem().unwrap_or_default().to_string_lossy();
    dir.join(format!("{name}{suffix}.glb"))
}
