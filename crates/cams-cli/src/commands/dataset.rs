//! `cams dataset`: physically checked demonstrations as training data. Each wanted
//! demonstration `d` is tried up to `--tries` times (attempt `i = d * tries + t`); the
//! first try that passes the acceptance thresholds is written as `demo_{d:06}.npz`, so
//! the set depends on the seed alone, never on `--jobs` or `--shard`.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use cams_core::hand::{Hand, HandParams};
use cams_core::object::{ArticulatedObject, Category, ObjectTrajectory};
use cams_core::sequence::ManipulationSequence;
use cams_io::dataset::{DemoMeta, DemoRecord, read_demo, write_demo};
use cams_optim::{ExtractSettings, PartSurface};
use cams_shapes::demo::{Acceptance, DemoError, demonstrate_task, grasp_styles, sample_task, score};
use rayon::prelude::*;
use serde::Serialize;

use super::import;
use super::shared::{check_points, command_line, create_folder, in_order, progress_bar, worker_pool};
use crate::cli::{DatasetArgs, DatasetCommand, GenerateArgs, GlobalArgs};
use crate::exit::InputError;

/// The manifest's `format`.
const MANIFEST_FORMAT: &str = "cams-dataset";
/// The manifest layout's version.
const MANIFEST_VERSION: u32 = 1;
/// `--seed` stays below this so that `2 * (seed * 2^32 + i) + 1` fits in 64 bits.
const MAX_SEED: u64 = 1 << 31;
/// The rule, as the manifest states it.
const SEED_RULE: &str = "attempt i (demo d, try t: i = d * tries + t) of --seed S: base = S * 2^32 + i; \
                         variation seed = base; instance seed = 2 * base + (0 for train, 1 for eval), \
                         so train instance seeds are even and eval ones odd";

pub fn run(global: &GlobalArgs, args: &DatasetArgs) -> anyhow::Result<ExitCode> {
    match &args.import {
        Some(DatasetCommand::Import(a)) => import::run(global, a),
        None => generate(global, &args.generate),
    }
}

/// The instance and variation seeds of attempt `i` (see [`SEED_RULE`]).
fn attempt_seeds(seed: u64, eval: bool, i: u64) -> (u64, u64) {
    let base = (seed << 32) | i;
    (2 * base + u64::from(eval), base)
}

/// A demonstration's numbers as the manifest lists them.
#[derive(Clone, Debug, Serialize)]
struct Entry {
    file: String,
    demo: usize,
    attempt: u64,
    instance_seed: u64,
    variation_seed: u64,
    style: String,
    penetration_percent: f64,
    contact_movement: f64,
    articulation: f64,
}

/// A try that was not accepted.
struct Rejected {
    style: &'static str,
    kinds: Vec<&'static str>,
}

/// What became of one wanted demonstration.
enum Outcome {
    /// Made now in the given style, after the rejected tries.
    Made(Entry, &'static str, Vec<Rejected>),
    /// Its file was already there and valid.
    Reused(Entry),
    /// Every try was rejected.
    GaveUp(Vec<Rejected>),
}

/// The record of a motion: its plan extracted from the motion itself (on the object's
/// prepared `surfaces`), keypoints, and each part's point cloud (seeded by `point_seed`
/// and the part's index).
#[allow(clippy::too_many_arguments)]
pub(super) fn build_record(
    hand: &Hand,
    meta: DemoMeta,
    object: ArticulatedObject,
    trajectory: ObjectTrajectory,
    hand_params: Vec<HandParams>,
    points: usize,
    point_seed: u64,
    surfaces: &[PartSurface],
) -> DemoRecord {
    let plan = cams_optim::extract_plan_with(
        hand,
        surfaces,
        &hand_params,
        &object,
        &trajectory.states,
        &trajectory.stage_end_frames,
        &ExtractSettings::default(),
    );
    let part_points = object
        .parts
        .iter()
        .enumerate()
        .map(|(k, part)| cams_core::object::npcs_point_cloud(&part.mesh, points, point_seed.wrapping_add(k as u64)))
        .collect();
    DemoRecord {
        meta,
        keypoints: hand_params.iter().map(|p| hand.pose(p).keypoints()).collect(),
        hand_params,
        trajectory,
        plan,
        part_points,
        object,
    }
}

/// The record as a viewable sequence, its plan attached.
pub(super) fn sequence_of(record: &DemoRecord, hand: &Hand) -> anyhow::Result<ManipulationSequence> {
    let task = super::synth::Task {
        hand,
        object: &record.object,
        trajectory: &record.trajectory,
        initial_hand: &record.hand_params[0],
    };
    super::synth::sequence_of(&task, record.meta.category, &record.hand_params, None, &record.plan)
}

/// Why a scored demonstration fails the thresholds, by kind.
pub(super) fn rejection_kinds(report: &cams_eval::Report, within_limits: bool, a: &Acceptance) -> Vec<&'static str> {
    let mut kinds = Vec::new();
    if report.penetration_percent > a.max_penetration_percent {
        kinds.push("penetration");
    }
    if report.contact_movement < a.min_contact_movement {
        kinds.push("contact_movement");
    }
    if report.articulation < a.min_articulation {
        kinds.push("articulation");
    }
    if report.table_penetration_percent > a.max_table_penetration_percent {
        kinds.push("table");
    }
    if !within_limits {
        kinds.push("joint_limits");
    }
    kinds
}

struct Plan<'a> {
    hand: &'a Hand,
    category: Category,
    seed: u64,
    eval: bool,
    tries: usize,
    points: usize,
    glb: bool,
    force: bool,
    out: &'a Path,
}

fn entry_of(demo: usize, attempt: u64, record: &DemoRecord) -> Entry {
    let m = &record.meta;
    Entry {
        file: demo_file(demo),
        demo,
        attempt,
        instance_seed: m.instance_seed.unwrap_or_default(),
        variation_seed: m.variation_seed.unwrap_or_default(),
        style: m.style.clone(),
        penetration_percent: m.penetration_percent,
        contact_movement: m.contact_movement,
        articulation: m.articulation,
    }
}

fn demo_file(demo: usize) -> String {
    format!("demo_{demo:06}.npz")
}

impl Plan<'_> {
    /// An existing file of demonstration `d` that this dataset would have written, with
    /// its attempt; `Ok(None)` when there is none (or `--force` discards it).
    fn existing(&self, d: usize, path: &Path) -> anyhow::Result<Option<(u64, DemoRecord)>> {
        if !path.exists() || self.force {
            return Ok(None);
        }
        let foreign = || {
            InputError(format!(
                "{} exists and is not demonstration {d} of this dataset (category {}, --seed {}, --split {}, \
                 --points {}); pass --force to replace it or choose another --out",
                path.display(),
                self.category.name(),
                self.seed,
                if self.eval { "eval" } else { "train" },
                self.points
            ))
        };
        let record = read_demo(path).map_err(|_| foreign())?;
        let attempt = (0..self.tries as u64).map(|t| (d * self.tries) as u64 + t).find(|i| {
            let (instance, variation) = attempt_seeds(self.seed, self.eval, *i);
            record.meta.instance_seed == Some(instance) && record.meta.variation_seed == Some(variation)
        });
        match attempt {
            Some(i)
                if record.meta.category == self.category
                    && record.part_points.iter().all(|p| p.len() == self.points) =>
            {
                Ok(Some((i, record)))
            }
            _ => Err(foreign().into()),
        }
    }

    fn write(&self, d: usize, record: &DemoRecord) -> anyhow::Result<()> {
        write_demo(&self.out.join(demo_file(d)), record)?;
        self.write_glb(d, record)
    }

    fn write_glb(&self, d: usize, record: &DemoRecord) -> anyhow::Result<()> {
        if self.glb {
            let path = self.out.join(format!("demo_{d:06}.glb"));
            cams_io::write_sequence_glb(&path, &sequence_of(record, self.hand)?, self.hand)?;
        }
        Ok(())
    }

    fn demo(&self, d: usize) -> anyhow::Result<Outcome> {
        let path = self.out.join(demo_file(d));
        if let Some((attempt, record)) = self.existing(d, &path)? {
            if self.glb && !self.out.join(format!("demo_{d:06}.glb")).exists() {
                self.write_glb(d, &record)?;
            }
            return Ok(Outcome::Reused(entry_of(d, attempt, &record)));
        }
        let styles = grasp_styles(self.category);
        let acceptance = Acceptance::default();
        let mut rejected = Vec::new();
        for t in 0..self.tries {
            let i = (d * self.tries + t) as u64;
            let (instance_seed, variation_seed) = attempt_seeds(self.seed, self.eval, i);
            let task = sample_task(self.hand, self.category, instance_seed, variation_seed);
            let style = styles[task.style].name;
            let demo = match demonstrate_task(self.hand, &task) {
                Ok(demo) => demo,
                Err(e) => {
                    let kind = match e {
                        DemoError::NoSurface { .. } => "no_surface",
                        DemoError::Synth { .. } => "synthesis_failed",
                    };
                    rejected.push(Rejected {
                        style,
                        kinds: vec![kind],
                    });
                    continue;
                }
            };
            let verdict = score(self.hand, &task, &demo, &acceptance);
            if verdict.rejection.is_some() {
                rejected.push(Rejected {
                    style,
                    kinds: rejection_kinds(&verdict.report, verdict.within_limits, &acceptance),
                });
                continue;
            }
            let meta = DemoMeta {
                category: self.category,
                instance_seed: Some(instance_seed),
                variation_seed: Some(variation_seed),
                style: style.to_string(),
                penetration_percent: verdict.report.penetration_percent,
                contact_movement: verdict.report.contact_movement,
                articulation: verdict.report.articulation,
            };
            let record = build_record(
                self.hand,
                meta,
                task.object,
                task.trajectory,
                demo.hand_params,
                self.points,
                instance_seed,
                &demo.surfaces,
            );
            self.write(d, &record)?;
            return Ok(Outcome::Made(entry_of(d, i, &record), style, rejected));
        }
        Ok(Outcome::GaveUp(rejected))
    }
}

/// `K/N` with 1 <= K <= N.
fn parse_shard(text: &str) -> Result<(usize, usize), InputError> {
    let bad = || InputError(format!("--shard `{text}`: expected K/N with 1 <= K <= N, e.g. 2/4"));
    let (k, n) = text.split_once('/').ok_or_else(bad)?;
    let (k, n): (usize, usize) = (
        k.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if k == 0 || k > n {
        return Err(bad());
    }
    Ok((k, n))
}

#[derive(Default, Serialize)]
struct StyleCounts {
    attempted: usize,
    accepted: usize,
    rejected: BTreeMap<&'static str, usize>,
}

#[derive(Serialize)]
struct Counts {
    wanted: usize,
    attempted: usize,
    accepted: usize,
    reused: usize,
    rejected: usize,
    given_up: usize,
    acceptance_rate: Option<f64>,
}

#[derive(Serialize)]
struct Means {
    penetration_percent: f64,
    contact_movement: f64,
    articulation: f64,
}

#[derive(Serialize)]
struct Manifest {
    format: &'static str,
    version: u32,
    demo_format_version: i64,
    category: &'static str,
    seed: u64,
    split: String,
    instance_seed_rule: &'static str,
    shard: Option<[usize; 2]>,
    tries: usize,
    points_per_part: usize,
    counts: Counts,
    rejections_by_kind: BTreeMap<&'static str, usize>,
    by_style: BTreeMap<&'static str, StyleCounts>,
    accepted_means: Option<Means>,
    elapsed_seconds: f64,
    jobs: usize,
    command_line: Vec<String>,
    demos: Vec<Entry>,
}

/// Counts rejected tries by style and kind; returns how many there were.
fn tally(
    by_style: &mut BTreeMap<&'static str, StyleCounts>,
    by_kind: &mut BTreeMap<&'static str, usize>,
    rejected: &[Rejected],
) -> usize {
    for r in rejected {
        let style = by_style.entry(r.style).or_default();
        style.attempted += 1;
        for kind in &r.kinds {
            *style.rejected.entry(kind).or_default() += 1;
            *by_kind.entry(*kind).or_default() += 1;
        }
    }
    rejected.len()
}

fn generate(global: &GlobalArgs, args: &GenerateArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    // clap enforces these three without a subcommand.
    let name = args.category.as_deref().expect("clap requires --category");
    let count = args.count.expect("clap requires --count");
    let out = args.out.as_deref().expect("clap requires --out");
    let category =
        Category::from_name(name).ok_or_else(|| InputError(format!("--category: unknown category `{name}`")))?;
    if count == 0 {
        return Err(InputError("--count must be at least 1".into()).into());
    }
    if args.tries == 0 {
        return Err(InputError("--tries must be at least 1".into()).into());
    }
    check_points(args.points)?;
    if args.seed >= MAX_SEED {
        return Err(InputError(format!("--seed {} must be below 2^31 ({MAX_SEED})", args.seed)).into());
    }
    if (count as u64).saturating_mul(args.tries as u64) > u64::from(u32::MAX) {
        return Err(InputError("--count x --tries must stay below 2^32 attempts".into()).into());
    }
    let (pool, jobs) = worker_pool(args.jobs, count)?;
    let shard = args.shard.as_deref().map(parse_shard).transpose()?;
    let manifest_name = match shard {
        Some((k, n)) => format!("manifest-shard-{k}-of-{n}.json"),
        None => "manifest.json".to_string(),
    };
    let eval = args.split == "eval";
    create_folder("--out", out)?;
    check_other_manifests(out, category, args, eval)?;
    check_demos_beyond(out, count, args.force)?;

    let hand = Hand::open();
    let plan = Plan {
        hand: &hand,
        category,
        seed: args.seed,
        eval,
        tries: args.tries,
        points: args.points,
        glb: args.glb,
        force: args.force,
        out,
    };
    let demos: Vec<usize> = (0..count)
        .filter(|d| shard.is_none_or(|(k, n)| d % n == k - 1))
        .collect();
    let progress = progress_bar(
        global,
        demos.len(),
        "{bar:30} {pos}/{len} demonstrations  {elapsed} (eta {eta})  {msg}",
    );
    let outcomes: Vec<Outcome> = in_order(pool.install(|| {
        demos
            .par_iter()
            .map(|d| {
                let outcome = plan.demo(*d);
                progress.inc(1);
                outcome
            })
            .collect()
    }))?;
    progress.finish_and_clear();

    let mut entries = Vec::new();
    let mut rejections_by_kind = BTreeMap::new();
    let mut by_style: BTreeMap<&'static str, StyleCounts> = BTreeMap::new();
    let (mut made, mut reused, mut rejected_count, mut given_up) = (0, 0, 0, 0);
    for outcome in outcomes {
        match outcome {
            Outcome::Made(entry, style, rejected) => {
                rejected_count += tally(&mut by_style, &mut rejections_by_kind, &rejected);
                made += 1;
                let style = by_style.entry(style).or_default();
                style.attempted += 1;
                style.accepted += 1;
                entries.push(entry);
            }
            Outcome::Reused(entry) => {
                reused += 1;
                entries.push(entry);
            }
            Outcome::GaveUp(rejected) => {
                rejected_count += tally(&mut by_style, &mut rejections_by_kind, &rejected);
                given_up += 1;
            }
        }
    }
    let attempted = made + rejected_count;
    let n = entries.len() as f64;
    let mean = |f: fn(&Entry) -> f64| entries.iter().map(f).sum::<f64>() / n;
    let accepted_means = (!entries.is_empty()).then(|| Means {
        penetration_percent: mean(|e| e.penetration_percent),
        contact_movement: mean(|e| e.contact_movement),
        articulation: mean(|e| e.articulation),
    });
    let manifest = Manifest {
        format: MANIFEST_FORMAT,
        version: MANIFEST_VERSION,
        demo_format_version: cams_io::dataset::DEMO_FORMAT_VERSION,
        category: category.name(),
        seed: args.seed,
        split: args.split.clone(),
        instance_seed_rule: SEED_RULE,
        shard: shard.map(|(k, n)| [k, n]),
        tries: args.tries,
        points_per_part: args.points,
        counts: Counts {
            wanted: demos.len(),
            attempted,
            accepted: made,
            reused,
            rejected: rejected_count,
            given_up,
            acceptance_rate: (attempted > 0).then(|| made as f64 / attempted as f64),
        },
        rejections_by_kind,
        by_style,
        accepted_means,
        elapsed_seconds: started.elapsed().as_secs_f64(),
        jobs,
        command_line: command_line(),
        demos: entries,
    };
    let text = serde_json::to_string_pretty(&manifest)? + "\n";
    let manifest_path = out.join(&manifest_name);
    cams_io::write_atomic(&manifest_path, text.as_bytes())?;
    report(global, &manifest, &manifest_path)?;
    Ok(ExitCode::SUCCESS)
}

/// Refuses a folder holding demonstrations numbered from `count` on (an earlier, larger
/// run, perhaps interrupted), which training would read beside the manifest's; with
/// `--force` they are removed.
fn check_demos_beyond(out: &Path, count: usize, force: bool) -> anyhow::Result<()> {
    let mut beyond: Vec<PathBuf> = Vec::new();
    for entry in std::fs::read_dir(out).with_context(|| format!("reading {}", out.display()))? {
        let path = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let index = name
            .strip_prefix("demo_")
            .and_then(|rest| rest.strip_suffix(".npz").or_else(|| rest.strip_suffix(".glb")))
            .and_then(|digits| digits.parse::<usize>().ok());
        if index.is_some_and(|i| i >= count) {
            beyond.push(path);
        }
    }
    beyond.sort();
    let Some(first) = beyond.first() else {
        return Ok(());
    };
    if !force {
        let (more, is, it) = match beyond.len() - 1 {
            0 => (String::new(), "is", "it"),
            n => (format!(" and {n} more"), "are", "them"),
        };
        return Err(InputError(format!(
            "--out: {}{more} {is} beyond --count {count} (from an earlier, larger run); \
             pass --force to remove {it}, or a --count that covers {it}",
            first.display()
        ))
        .into());
    }
    for path in &beyond {
        std::fs::remove_file(path).with_context(|| format!("removing {}", path.display()))?;
    }
    Ok(())
}

/// Refuses a folder holding another dataset's manifest unless `--force`.
fn check_other_manifests(out: &Path, category: Category, args: &GenerateArgs, eval: bool) -> anyhow::Result<()> {
    if args.force {
        return Ok(());
    }
    let split = if eval { "eval" } else { "train" };
    for entry in std::fs::read_dir(out).with_context(|| format!("reading {}", out.display()))? {
        let path: PathBuf = entry?.path();
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        if !(name.starts_with("manifest") && name.ends_with(".json")) {
            continue;
        }
        let text = std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
        let value: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            InputError(format!(
                "--out: {} is not a manifest cams can read ({e}); pass --force to replace the \
                 folder's demonstrations or choose another --out",
                path.display()
            ))
        })?;
        let same = value["format"] == MANIFEST_FORMAT
            && value["category"] == category.name()
            && value["seed"] == args.seed
            && value["split"] == split
            && value["tries"] == args.tries
            && value["points_per_part"] == args.points;
        if !same {
            return Err(InputError(format!(
                "--out: {} belongs to another dataset (not {} --seed {} --split {split} --tries {} --points {}); \
                 pass --force to replace its demonstrations or choose another --out",
                path.display(),
                category.name(),
                args.seed,
                args.tries,
                args.points
            ))
            .into());
        }
    }
    Ok(())
}

fn report(global: &GlobalArgs, m: &Manifest, path: &Path) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    if global.json {
        let value = serde_json::json!({
            "manifest": path,
            "category": m.category,
            "seed": m.seed,
            "split": m.split,
            "counts": m.counts,
            "accepted_means": m.accepted_means,
            "elapsed_seconds": m.elapsed_seconds,
        });
        writeln!(out, "{value}")?;
    } else if !global.quiet {
        let c = &m.counts;
        writeln!(
            out,
            "{} {}: {} of {} demonstrations ({} made from {} attempts, {} reused) in {:.1} s; wrote {}",
            m.category,
            m.split,
            c.accepted + c.reused,
            c.wanted,
            c.accepted,
            c.attempted,
            c.reused,
            m.elapsed_seconds,
            path.display()
        )?;
        if let Some(means) = &m.accepted_means {
            writeln!(
                out,
                "accepted set: Pen {:.3} %  Mov {:.3}  Art {:.3}",
                means.penetration_percent, means.contact_movement, means.articulation
            )?;
        }
    }
    if m.counts.given_up > 0 && !global.quiet {
        eprintln!(
            "note: {} demonstration(s) failed all {} tries and are missing (see {})",
            m.counts.given_up,
            m.tries,
            path.display()
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn train_and_eval_seeds_never_meet() {
        for seed in [0, 1, MAX_SEED - 1] {
            for i in [0, 1, 77, u64::from(u32::MAX)] {
                let (train, v1) = attempt_seeds(seed, false, i);
                let (eval, v2) = attempt_seeds(seed, true, i);
                assert_eq!((train % 2, eval % 2), (0, 1));
                assert_eq!(v1, v2);
            }
        }
        assert_ne!(attempt_seeds(0, false, 1 << 31), attempt_seeds(1, false, 0));
    }

    #[test]
    fn shards_parse_one_based() {
        assert_eq!(parse_shard("2/4").unwrap(), (2, 4));
        for bad in ["0/4", "5/4", "2", "a/b", "1/0"] {
            assert!(parse_shard(bad).unwrap_err().0.contains("--shard"), "{bad}");
        }
    }
}
