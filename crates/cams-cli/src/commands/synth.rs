//! `cams synth`: the whole pipeline. Validate the goals, build the object's trajectory,
//! sample plans from the planner, synthesize each (stage 1, then contact and penetration),
//! write every sample as an animated .glb with its plan, and score it.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use cams_core::hand::{Finger, Hand, HandParams};
use cams_core::object::{ArticulatedObject, Category, ObjectTrajectory};
use cams_core::plan::CamsPlan;
use cams_core::sequence::ManipulationSequence;
use cams_optim::{BuildQuality, PartSurface, Scene, SynthInput, SynthSettings, Synthesis};
use cams_planner::{Condition, Latent, Planner};
use rayon::prelude::*;
use serde_json::json;

use super::models::ModelFiles;
use super::shared::{
    Output, check_outputs, in_order, load_request, mesh_inputs, progress_bar, task_inputs, worker_pool,
};
use crate::cli::{GlobalArgs, SynthArgs};
use crate::exit::InputError;

/// Most samples one `cams synth` writes (each a .glb of a few megabytes).
const MAX_SAMPLES: usize = 1000;

/// The latent seed of sample `k` of `--seed`: distinct per sample, fixed by the two.
pub(super) fn latent_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (k as u64).wrapping_mul(0xD1B5_4A32_D192_ED03)
}

/// The planner for a task of `category` with `num_parts` parts and `num_stages` stages:
/// from `model` when given, else the shipped weights; with where it came from. A model
/// without its training record is loaded with a warning (unless `quiet`): its category
/// cannot be checked.
pub(super) fn load_planner(
    model: Option<&Path>,
    category: Category,
    num_parts: usize,
    num_stages: usize,
    quiet: bool,
) -> anyhow::Result<(Planner, String)> {
    let how_to_train = format!(
        "train one with `cams dataset --category {c} --count 200 --out data/{c}` and \
         `cams train --category {c} --data data/{c} --out models/{c}`, then pass `--model models/{c}.bpk`",
        c = category.name()
    );
    let (planner, origin, trained_on) = match model {
        Some(path) => {
            let files = ModelFiles::to_load(path);
            let config: cams_planner::PlannerConfig = cams_io::read_json(&files.config).map_err(|e| {
                InputError(format!(
                    "{e}; not a model configuration cams can read (`cams train` writes it beside the weights)"
                ))
            })?;
            if let Some(problem) = config.problem() {
                return Err(InputError(format!("{}: {problem}", files.config.display())).into());
            }
            let planner = Planner::load(config, &files.weights).map_err(|e| InputError(e.to_string()))?;
            let trained_on = trained_on(&files);
            if trained_on.is_none() && !quiet {
                eprintln!(
                    "warning: {}: no training record beside the weights, so their category is not checked",
                    files.record.display()
                );
            }
            (planner, files.weights.display().to_string(), trained_on)
        }
        None => (
            cams_planner::shipped::planner(category)
                .with_context(|| format!("loading the shipped {} planner", category.name()))?,
            format!("the shipped {} planner", category.name()),
            None,
        ),
    };
    let c = planner.config();
    if c.num_parts != num_parts || c.num_stages != num_stages {
        let count = |n: usize, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
        return Err(InputError(format!(
            "{origin} was trained for objects of {} and {}, but this task has {} and {}; {how_to_train}",
            count(c.num_parts, "part"),
            count(c.num_stages, "stage"),
            count(num_parts, "part"),
            count(num_stages, "stage"),
        ))
        .into());
    }
    // Weights of another category with the same parts and stages load (the networks are
    // alike) but plan for the wrong object.
    if let Some(trained_on) = trained_on
        && trained_on != category.name()
    {
        return Err(InputError(format!(
            "{origin} was trained on the {trained_on} category, but this task is a {}; {how_to_train}",
            category.name()
        ))
        .into());
    }
    Ok((planner, origin))
}

/// The category in a model's training record (`<stem>.train.json`), where there is one.
fn trained_on(files: &ModelFiles) -> Option<String> {
    let text = std::fs::read_to_string(&files.record).ok()?;
    let record: serde_json::Value = serde_json::from_str(&text).ok()?;
    record["category"].as_str().map(str::to_string)
}

/// A task to synthesize: the object, its motion and the hand at frame 0.
pub(super) struct Task<'a> {
    pub hand: &'a Hand,
    pub object: &'a ArticulatedObject,
    pub trajectory: &'a ObjectTrajectory,
    pub initial_hand: &'a HandParams,
}

/// The prepared synthesis of `plan` for `task`; [`Scene::for_plan`] gives the task's
/// other plans without preparing its parts again. The parts' trees are Balanced: the
/// scoring shares them and asks them far more than a synthesis does.
pub(super) fn scene_of<'a>(task: &Task<'a>, plan: &'a CamsPlan) -> anyhow::Result<Scene<'a>> {
    let surfaces = task
        .object
        .parts
        .iter()
        .map(|p| PartSurface::with_quality(&p.mesh, BuildQuality::Balanced))
        .collect();
    let input = SynthInput {
        hand: task.hand,
        object: task.object,
        states: &task.trajectory.states,
        stage_end_frames: &task.trajectory.stage_end_frames,
        initial_hand: task.initial_hand,
        plan,
    };
    Ok(Scene::with_surfaces(input, surfaces)?)
}

/// Synthesizes a prepared scene's plan (stage 2 unless `contact_stage` is false).
pub(super) fn realize_in(scene: &Scene<'_>, contact_stage: bool) -> anyhow::Result<Synthesis> {
    let settings = SynthSettings {
        contact_stage,
        ..SynthSettings::default()
    };
    Ok(cams_optim::synthesize_in(scene, &settings, &mut cams_optim::Silent)?)
}

/// The sequence of a motion, with its plan and (when known) the frames' contacts.
pub(super) fn sequence_of(
    task: &Task<'_>,
    category: Category,
    motion: &[HandParams],
    contacts: Option<&[[bool; 5]]>,
    plan: &CamsPlan,
) -> anyhow::Result<ManipulationSequence> {
    let stages = category
        .info()
        .stages
        .iter()
        .zip(&task.trajectory.stage_end_frames)
        .map(|(s, end)| (s.name.to_string(), *end))
        .collect();
    let mut seq = ManipulationSequence::new(
        task.trajectory.fps,
        Some(category),
        task.hand,
        Vec::new(),
        motion.to_vec(),
        task.object.clone(),
        task.trajectory.states.clone(),
        stages,
    )?;
    if let Some(contacts) = contacts {
        seq.contacts = contacts.to_vec();
    }
    seq.plan = Some(plan.clone());
    Ok(seq)
}

/// The grasp a plan makes at its first transition: `finger@part` for every contact.
pub(super) fn grasp_of(plan: &CamsPlan, object: &ArticulatedObject) -> Vec<String> {
    let Some(first) = plan.contacts.first() else {
        return Vec::new();
    };
    let mut grasp = Vec::new();
    for (p, fingers) in first.iter().enumerate() {
        for (f, target) in fingers.iter().enumerate() {
            if target.is_some() {
                grasp.push(format!("{}@{}", Finger::ALL[f].name(), object.parts[p].name));
            }
        }
    }
    grasp
}

/// `path` for sample `k` of `n`: itself when `n` is 1, else `<stem>-k.<ext>`.
fn numbered(path: &Path, k: usize, n: usize) -> PathBuf {
    if n == 1 {
        return path.to_path_buf();
    }
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    let name = match path.extension() {
        Some(ext) => format!("{stem}-{k}.{}", ext.to_string_lossy()),
        None => format!("{stem}-{k}"),
    };
    path.with_file_name(name)
}

/// What one sample gave.
struct Sample {
    output: PathBuf,
    params: Option<PathBuf>,
    latent_seed: u64,
    grasp: Vec<String>,
    report: cams_eval::Report,
    stage1_secs: f64,
    /// `None` without the contact stage (`--no-contact-opt`).
    stage2_secs: Option<f64>,
}

pub fn run(global: &GlobalArgs, args: &SynthArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    if !(1..=MAX_SAMPLES).contains(&args.samples) {
        return Err(InputError(format!("--samples {}: must be 1 to {MAX_SAMPLES}", args.samples)).into());
    }
    let (pool, _) = worker_pool(args.jobs, args.samples)?;
    let outputs: Vec<(PathBuf, Option<PathBuf>)> = (0..args.samples)
        .map(|k| {
            (
                numbered(&args.output, k, args.samples),
                args.params.as_deref().map(|p| numbered(p, k, args.samples)),
            )
        })
        .collect();
    let (hand, request, _) = load_request(&args.goals, args.mano.as_deref(), global.quiet)?;
    let meshes = mesh_inputs(&args.goals, &request);
    let model = args.model.as_deref().map(ModelFiles::to_load);
    let mut inputs = task_inputs(&args.goals, &meshes, args.mano.as_deref());
    if let Some(files) = &model {
        inputs.extend([
            (files.weights.as_path(), "the model"),
            (files.config.as_path(), "the model's configuration"),
            (files.record.as_path(), "the model's training record"),
        ]);
    }
    let planned: Vec<Output<'_>> = outputs
        .iter()
        .flat_map(|(o, p)| std::iter::once(Output::glb(o)).chain(p.as_deref().map(Output::params)))
        .collect();
    check_outputs(&planned, &inputs)?;
    let category = request.category;
    let object = &request.object;
    let trajectory = &request.trajectory;
    let (planner, origin) = load_planner(
        args.model.as_deref(),
        category,
        object.parts.len(),
        trajectory.stage_end_frames.len(),
        global.quiet,
    )?;

    let sample_clock = Instant::now();
    let condition = Condition::new(
        object,
        &trajectory.states[0],
        &request.initial_hand,
        planner.config().points_per_part,
        args.seed,
    );
    let plans = (0..args.samples)
        .map(|k| {
            let seed = latent_seed(args.seed, k);
            Ok((seed, planner.sample(&condition, &Latent::Seed(seed))?))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let sample_secs = sample_clock.elapsed().as_secs_f64();

    let task = Task {
        hand: &hand,
        object,
        trajectory,
        initial_hand: &request.initial_hand,
    };
    let progress = progress_bar(
        global,
        args.samples,
        "{bar:30} {pos}/{len} samples synthesized  {elapsed}",
    );
    // The parts are prepared once (their BVHs serve every sample and the scoring).
    let base = scene_of(&task, &plans[0].1)?;
    let part_bvhs: Vec<_> = base.surfaces().iter().map(|s| &s.bvh).collect();
    let evaluator = cams_eval::Evaluator::with_bvhs(object, &part_bvhs);
    let samples: Vec<Sample> = in_order(pool.install(|| {
        plans
            .par_iter()
            .zip(&outputs)
            .map(|((latent_seed, plan), (output, params))| {
                let realized = realize_in(&base.for_plan(plan)?, !args.no_contact_opt)?;
                let mut seq = sequence_of(&task, category, &realized.hand_params, Some(&realized.contacts), plan)?;
                let report = evaluator.evaluate(&seq, &hand, &cams_eval::EvalConfig::default());
                report.store_in(&mut seq);
                cams_io::write_sequence_glb(output, &seq, &hand)?;
                if let Some(path) = params {
                    cams_io::write_params(path, &seq)?;
                }
                progress.inc(1);
                Ok(Sample {
                    output: output.clone(),
                    params: params.clone(),
                    latent_seed: *latent_seed,
                    grasp: grasp_of(plan, object),
                    report,
                    stage1_secs: realized.stage1.seconds,
                    stage2_secs: realized.stage2.map(|r| r.seconds),
                })
            })
            .collect()
    }))?;
    progress.finish_and_clear();
    report(
        global,
        args,
        &origin,
        &samples,
        trajectory,
        sample_secs,
        started.elapsed().as_secs_f64(),
    )?;
    Ok(ExitCode::SUCCESS)
}

fn report(
    global: &GlobalArgs,
    args: &SynthArgs,
    origin: &str,
    samples: &[Sample],
    trajectory: &ObjectTrajectory,
    sample_secs: f64,
    total_secs: f64,
) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    if global.json {
        let value = json!({
            "goals": args.goals,
            "planner": origin,
            "seed": args.seed,
            "contact_optimization": !args.no_contact_opt,
            "frames": trajectory.states.len(),
            "fps": trajectory.fps,
            "plan_sampling_seconds": sample_secs,
            "total_seconds": total_secs,
            "samples": samples.iter().map(|s| json!({
                "output": s.output,
                "params": s.params,
                "latent_seed": s.latent_seed,
                "grasp": s.grasp,
                "penetration_percent": s.report.penetration_percent,
                "max_penetration_m": s.report.max_penetration_m,
                "contact_movement": s.report.contact_movement,
                "articulation": s.report.articulation,
                "stage1_seconds": s.stage1_secs,
                "stage2_seconds": s.stage2_secs,
            })).collect::<Vec<_>>(),
        });
        writeln!(out, "{value}")?;
    } else if !global.quiet {
        for s in samples {
            writeln!(
                out,
                "{}: Pen {:.3} %  Mov {:.3}  Art {:.3}  grasp {}",
                s.output.display(),
                s.report.penetration_percent,
                s.report.contact_movement,
                s.report.articulation,
                if s.grasp.is_empty() {
                    "none".to_string()
                } else {
                    s.grasp.join(" ")
                }
            )?;
        }
        writeln!(
            out,
            "{} sample(s) of {} frames from {origin} in {total_secs:.2} s (plans {sample_secs:.3} s)",
            samples.len(),
            trajectory.states.len()
        )?;
    }
    Ok(())
}
