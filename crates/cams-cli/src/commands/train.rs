//! `cams train`: the CAMS planner of one category from `cams dataset` folders. Writes the
//! weights (`<stem>.bpk`), the network's configuration (`<stem>.json`, needed to load
//! them), the training record (`<stem>.train.json`: command, data, seeds, losses) and the
//! loss curve (`<stem>.loss.png`), each atomically.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use cams_core::object::Category;
use cams_io::dataset::{DemoRecord, read_demo};
use cams_planner::{EpochReport, Latent, LossParts, LossWeights, PlannerConfig, TrainConfig, TrainingSample};
use rayon::prelude::*;
use serde_json::json;

use super::models::ModelFiles;
use super::shared::{check_points, command_line, create_folder, in_order, progress_bar, refuse_replacing, same_folder};
use crate::cli::{GlobalArgs, TrainArgs};
use crate::exit::InputError;

/// Without `--validation`, every this-many-th demonstration is held out.
const HOLD_OUT_EVERY: usize = 10;

/// The demonstrations of one folder, in file-name order, with what its manifest says.
pub(super) struct Folder {
    pub dir: PathBuf,
    pub manifest: serde_json::Value,
    pub files: Vec<PathBuf>,
    pub demos: Vec<DemoRecord>,
}

/// Reads the `*.npz` of `dir` (a dataset folder; the first `limit` of them in name order
/// where given), refusing demonstrations of another category than `category` (default:
/// the first file's) with the file's name, and a manifest.json that is there but not JSON.
pub(super) fn read_folder(dir: &Path, category: Option<Category>, limit: Option<usize>) -> anyhow::Result<Folder> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("--data: reading {}", dir.display()))
        .map_err(|e| InputError(format!("{e:#}")))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "npz"))
        .collect();
    files.sort();
    files.truncate(limit.unwrap_or(usize::MAX));
    let Some(first) = files.first() else {
        return Err(InputError(format!(
            "{}: no demonstrations (.npz); make some with `cams dataset --category {} --count 200 --out {}`",
            dir.display(),
            category.map_or("C", Category::name),
            dir.display()
        ))
        .into());
    };
    let category = match category {
        Some(c) => c,
        None => read_demo(first)?.meta.category,
    };
    let demos = files
        .par_iter()
        .map(|path| {
            let record = read_demo(path)?;
            if record.meta.category != category {
                return Err(InputError(format!(
                    "{}: a {} demonstration, not {}",
                    path.display(),
                    record.meta.category.name(),
                    category.name()
                ))
                .into());
            }
            Ok(record)
        })
        .collect();
    let demos = in_order(demos)?;
    // The manifest is a record of provenance only; a folder of imported files has none.
    let path = dir.join("manifest.json");
    let manifest = match cams_io::read_json(&path) {
        Ok(value) => value,
        Err(cams_io::Error::Io { error, .. }) if error.kind() == std::io::ErrorKind::NotFound => {
            serde_json::Value::Null
        }
        Err(e) => {
            return Err(InputError(format!(
                "{e}; not a manifest cams can read (remove it or make the dataset again)"
            ))
            .into());
        }
    };
    Ok(Folder {
        dir: dir.to_path_buf(),
        manifest,
        files,
        demos,
    })
}

/// `draws` training samples of a demonstration (each its own shape points and times).
fn samples_of(record: &DemoRecord, points: usize, draws: usize, seed: u64) -> anyhow::Result<Vec<TrainingSample>> {
    (0..draws as u64)
        .map(|draw| {
            Ok(TrainingSample::from_plan(
                &record.object,
                &record.trajectory.states[0],
                &record.hand_params[0],
                &record.plan,
                points,
                seed.wrapping_mul(0x9E37_79B9_7F4A_7C15).wrapping_add(draw),
            )?)
        })
        .collect()
}

fn losses_json(l: &LossParts) -> serde_json::Value {
    json!({
        "total": l.total, "flags": l.flags, "position": l.position, "normal": l.normal,
        "tip": l.tip, "directions": l.directions, "kl": l.kl,
    })
}

/// A dataset folder as the training record names it.
fn folder_json(f: &Folder) -> serde_json::Value {
    json!({
        "dir": f.dir,
        "demonstrations": f.demos.len(),
        "dataset_seed": f.manifest.get("seed"),
        "split": f.manifest.get("split"),
        "dataset_command": f.manifest.get("command_line"),
    })
}

pub fn run(global: &GlobalArgs, args: &TrainArgs) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let category = Category::from_name(&args.category)
        .ok_or_else(|| InputError(format!("--category: unknown category `{}`", args.category)))?;
    check_points(args.points)?;
    for (name, value) in [
        ("--epochs", args.epochs),
        ("--batch-size", args.batch_size),
        ("--draws", args.draws),
    ] {
        if value == 0 {
            return Err(InputError(format!("{name} must be at least 1")).into());
        }
    }
    for (name, value) in [("--learning-rate", args.learning_rate), ("--kl-weight", args.kl_weight)] {
        if !(value.is_finite() && value > 0.0) {
            return Err(InputError(format!("{name} {value} must be a positive number")).into());
        }
    }
    let files = ModelFiles::of(&args.out);
    // One folder twice, or validation on the training data, would score the model on
    // what it learned from.
    for (k, dir) in args.data.iter().enumerate() {
        if let Some(other) = args.data[..k].iter().find(|d| same_folder(d, dir)) {
            return Err(InputError(format!(
                "--data {} and {} are one folder",
                other.display(),
                dir.display()
            ))
            .into());
        }
        if let Some(v) = args.validation.as_deref().filter(|v| same_folder(v, dir)) {
            return Err(InputError(format!(
                "--validation {} is the --data folder {}: validate on demonstrations not trained on",
                v.display(),
                dir.display()
            ))
            .into());
        }
    }
    // The model's files beside the demonstrations are fine, but not over a dataset's
    // manifest (its .json), whatever `--force` says.
    let manifests: Vec<PathBuf> = args
        .data
        .iter()
        .chain(&args.validation)
        .map(|dir| dir.join("manifest.json"))
        .collect();
    let inputs: Vec<(&Path, &str)> = manifests
        .iter()
        .map(|m| (m.as_path(), "the dataset manifest"))
        .collect();
    refuse_replacing(files.all().map(|p| ("--out", p)), &inputs)?;
    // An earlier run's checkpoints beside this run's weights would pass for this run's.
    let checkpoints = files.checkpoints.exists();
    if checkpoints && !args.force {
        return Err(InputError(format!(
            "{} exists; pass --force to replace it or choose another --out",
            files.checkpoints.display()
        ))
        .into());
    }
    if !args.force {
        for path in files.all() {
            if path.exists() {
                return Err(InputError(format!(
                    "{} exists; pass --force to replace it or choose another --out",
                    path.display()
                ))
                .into());
            }
        }
    }

    let folders = args
        .data
        .iter()
        .map(|dir| read_folder(dir, Some(category), None))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let held_out = args
        .validation
        .as_deref()
        .map(|d| read_folder(d, Some(category), None))
        .transpose()?;
    // Demonstrations in a stable order; without a validation folder every tenth is held
    // out (each generated demonstration has its own instance, so these are unseen shapes).
    let mut train_demos: Vec<(usize, &Path, &DemoRecord)> = Vec::new();
    let mut valid_demos: Vec<(usize, &Path, &DemoRecord)> = Vec::new();
    for (path, demo) in folders.iter().flat_map(|f| f.files.iter().zip(&f.demos)) {
        let i = train_demos.len() + valid_demos.len();
        if held_out.is_none() && i % HOLD_OUT_EVERY == HOLD_OUT_EVERY - 1 {
            valid_demos.push((i, path, demo));
        } else {
            train_demos.push((i, path, demo));
        }
    }
    if let Some(f) = &held_out {
        let base = train_demos.len();
        valid_demos.extend(
            f.files
                .iter()
                .zip(&f.demos)
                .enumerate()
                .map(|(i, (p, d))| (base + i, p.as_path(), d)),
        );
    }
    if train_demos.is_empty() {
        return Err(InputError("--data: every demonstration went to validation; give more".into()).into());
    }
    if valid_demos.is_empty() && !global.quiet {
        eprintln!(
            "note: fewer than {HOLD_OUT_EVERY} demonstrations and no --validation: none is held out, \
             so there is no validation loss"
        );
    }
    let build = |demos: &[(usize, &Path, &DemoRecord)], draws: usize| -> anyhow::Result<Vec<TrainingSample>> {
        let nested = in_order(
            demos
                .par_iter()
                .map(|(i, path, d)| {
                    // A demonstration whose numbers cannot make a sample is the file's fault.
                    samples_of(d, args.points, draws, args.seed ^ *i as u64)
                        .map_err(|e| InputError(format!("{}: {e:#}", path.display())).into())
                })
                .collect(),
        )?;
        Ok(nested.into_iter().flatten().collect())
    };
    let samples = build(&train_demos, args.draws)?;
    let validation = build(&valid_demos, 1)?;

    let info = category.info();
    let num_parts = train_demos[0].2.object.parts.len();
    let model = PlannerConfig::new(num_parts, info.stages.len()).with_points_per_part(args.points);
    let config = TrainConfig::new(model.clone())
        .with_loss(LossWeights::new().with_kl(args.kl_weight))
        .with_epochs(args.epochs)
        .with_batch_size(args.batch_size)
        .with_learning_rate(args.learning_rate)
        .with_kl_warmup_epochs(args.kl_warmup_epochs)
        .with_checkpoint_every(args.checkpoint_every)
        .with_checkpoint_dir((args.checkpoint_every > 0).then(|| files.checkpoints.clone()));

    if checkpoints {
        // An earlier run's checkpoints would otherwise sit beside this run's.
        std::fs::remove_dir_all(&files.checkpoints)
            .with_context(|| format!("removing {}", files.checkpoints.display()))?;
    }
    let progress = progress_bar(
        global,
        args.epochs,
        "{bar:30} epoch {pos}/{len}  {elapsed} (eta {eta})  {msg}",
    );
    let (planner, history) = cams_planner::train(&config, &samples, &validation, args.seed, |e: &EpochReport| {
        let valid = e
            .validation
            .map_or(String::new(), |v| format!("  valid {:.4}", v.total));
        progress.set_message(format!("train {:.4}{valid}", e.train.total));
        progress.inc(1);
    })?;
    progress.finish_and_clear();

    // A loss that left the numbers (a learning rate too high) leaves weights that plan
    // nothing: none are written. An epoch's loss is taken before its last update, so the
    // weights themselves are checked too (one epoch can end in NaN weights at a finite loss).
    let diverged = history
        .epochs
        .iter()
        .find(|e| !e.train.total.is_finite())
        .map(|bad| {
            format!(
                "the loss is {} at epoch {} of {}",
                bad.train.total,
                bad.epoch + 1,
                args.epochs
            )
        })
        .or_else(|| {
            let n = planner.non_finite_weights();
            (n > 0).then(|| format!("{n} weights are not finite numbers after epoch {}", args.epochs))
        })
        .or_else(|| {
            // Finite weights can still overflow on the way through the network: the
            // planner must plan its first training task in finite numbers.
            let c = planner.config();
            let plan = planner.sample(&samples[0].condition, &Latent::Seed(0));
            match plan
                .map_err(|e| e.to_string())
                .and_then(|p| p.check(c.num_stages, c.num_parts).map_err(|e| e.to_string()))
            {
                Ok(()) => None,
                Err(e) => Some(format!(
                    "the trained planner's plan for a training task is unusable ({e})"
                )),
            }
        });
    if let Some(why) = diverged {
        if args.checkpoint_every > 0 && files.checkpoints.exists() {
            std::fs::remove_dir_all(&files.checkpoints)
                .with_context(|| format!("removing {}", files.checkpoints.display()))?;
        }
        return Err(InputError(format!(
            "training diverged: {why}; the weights were not written (lower --learning-rate, now {})",
            args.learning_rate
        ))
        .into());
    }
    let last = history.epochs.last().expect("at least one epoch");
    let train_secs: f64 = history.epochs.iter().map(|e| e.train_secs).sum();
    let record = json!({
        "format": "cams-planner-training",
        "version": 1,
        "category": category.name(),
        "command_line": command_line(),
        "seed": args.seed,
        "data": folders.iter().map(folder_json).collect::<Vec<_>>(),
        "validation": match &held_out {
            Some(f) => folder_json(f),
            None => json!({ "held_out_every": HOLD_OUT_EVERY, "demonstrations": valid_demos.len() }),
        },
        "training_demonstrations": train_demos.len(),
        "training_samples": samples.len(),
        "validation_samples": validation.len(),
        "draws_per_demonstration": args.draws,
        "epochs": args.epochs,
        "batch_size": args.batch_size,
        "learning_rate": args.learning_rate,
        "kl_warmup_epochs": args.kl_warmup_epochs,
        "loss_weights": serde_json::to_value(&config.loss)?,
        "parameters": planner.num_params(),
        "train_seconds": train_secs,
        "elapsed_seconds": started.elapsed().as_secs_f64(),
        "final": {
            "train": losses_json(&last.train),
            "validation": last.validation.as_ref().map(losses_json),
        },
        "history": history.epochs.iter().map(|e| json!({
            "epoch": e.epoch,
            "train": e.train.total,
            "validation": e.validation.map(|v| v.total),
            "kl_scale": e.kl_scale,
        })).collect::<Vec<_>>(),
    });
    if let Some(parent) = files.weights.parent().filter(|p| !p.as_os_str().is_empty()) {
        create_folder("--out", parent)?;
    }
    cams_io::write_atomic(&files.weights, &planner.to_bytes()?)?;
    cams_io::write_atomic(&files.config, format!("{model}\n").as_bytes())?;
    cams_io::write_atomic(
        &files.record,
        (serde_json::to_string_pretty(&record)? + "\n").as_bytes(),
    )?;
    cams_io::write_atomic(&files.loss_curve, &cams_planner::loss_curve_png(&history)?)?;

    let mut out = std::io::stdout().lock();
    if global.json {
        let value = json!({
            "weights": files.weights,
            "config": files.config,
            "record": files.record,
            "loss_curve": files.loss_curve,
            "category": category.name(),
            "parameters": planner.num_params(),
            "training_samples": samples.len(),
            "validation_samples": validation.len(),
            "epochs": args.epochs,
            "train_seconds": train_secs,
            "final": record["final"],
        });
        writeln!(out, "{value}")?;
    } else if !global.quiet {
        let valid = last
            .validation
            .map_or(String::from("none"), |v| format!("{:.4}", v.total));
        writeln!(
            out,
            "{}: {} parameters, {} epochs over {} samples ({} demonstrations) in {:.0} s; final loss train {:.4}, \
             validation {valid} ({} samples); wrote {}",
            category.name(),
            planner.num_params(),
            args.epochs,
            samples.len(),
            train_demos.len(),
            train_secs,
            last.train.total,
            validation.len(),
            files.weights.display()
        )?;
    }
    Ok(ExitCode::SUCCESS)
}
