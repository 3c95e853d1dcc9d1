//! Pieces several commands use: loading the hand model, the built-in generator.

use std::path::Path;

use anyhow::Context;
use cams_core::hand::{Hand, HandModel};
use cams_core::object::{ArticulatedObject, Category};
use cams_core::request::SynthRequest;

/// The open hand, or a MANO model from an `.npz`.
pub fn load_hand_model(mano: Option<&Path>) -> anyhow::Result<HandModel> {
    match mano {
        Some(path) => {
            let arrays = cams_io::read_mano_npz(path)?;
            Ok(HandModel::from_mano(arrays).with_context(|| format!("{}", path.display()))?)
        }
        None => Ok(HandModel::open()),
    }
}

/// The built-in instances, with sizes kept to half the smallest to twice the largest of
/// the category's range.
pub fn generate(category: Category, seed: u64, size: Option<f64>) -> Result<ArticulatedObject, String> {
    let [lo, hi] = cams_shapes::size_range(category);
    if let Some(s) = size
        && !(s >= 0.5 * lo && s <= 2.0 * hi)
    {
        return Err(format!(
            "size {s} m is outside what a {} can be here ({:.3} to {:.3} m)",
            category.name(),
            0.5 * lo,
            2.0 * hi
        ));
    }
    Ok(cams_shapes::generate(category, seed, &cams_shapes::Overrides { size }))
}

/// The hand (open, or MANO from `mano`) and the validated request of a goals file.
pub fn load_request(goals: &Path, mano: Option<&Path>) -> anyhow::Result<(Hand, SynthRequest)> {
    let hand = load_hand_model(mano)?.shaped(&[])?;
    let ctx = cams_io::GoalsContext {
        generator: &generate,
        frames: hand.anatomical_frames(),
    };
    let request = cams_io::read_goals(goals, &ctx)?;
    Ok((hand, request))
}

/// A progress bar of `len` steps drawn with `template`, hidden under `--quiet` or `--json`.
pub fn progress_bar(global: &crate::cli::GlobalArgs, len: usize, template: &str) -> indicatif::ProgressBar {
    let bar = if global.quiet || global.json {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(len as u64)
    };
    bar.set_style(indicatif::ProgressStyle::with_template(template).expect("a valid template"));
    bar
}

/// The worker threads of `--jobs` (default: every core), with their count.
pub fn worker_pool(jobs: Option<usize>) -> anyhow::Result<(rayon::ThreadPool, usize)> {
    let jobs = match jobs {
        Some(0) => return Err(crate::exit::InputError("--jobs must be at least 1".into()).into()),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("starting the worker threads")?;
    Ok((pool, jobs))
}

/// The results of a parallel map in order, or the error of the first item that failed.
/// Collecting a parallel iterator straight into a `Result` returns whichever error a
/// thread met first, so the message would vary from run to run.
pub fn in_order<T>(results: Vec<anyhow::Result<T>>) -> anyhow::Result<Vec<T>> {
    results.into_iter().collect()
}
