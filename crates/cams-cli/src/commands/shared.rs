//! Pieces several commands use: loading the hand model, the built-in generator.

use std::path::{Path, PathBuf};

use anyhow::Context;
use cams_core::hand::{Hand, HandModel};
use cams_core::object::{ArticulatedObject, Category};
use cams_core::request::{ObjectSource, SynthRequest};

use crate::exit::InputError;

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
        Some(0) => return Err(InputError("--jobs must be at least 1".into()).into()),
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

/// A file a command is about to write: the flag that names it and the extensions its
/// format takes (lower case, without the dot).
pub struct Output<'a> {
    pub flag: &'static str,
    pub path: &'a Path,
    pub extensions: &'static [&'static str],
}

impl<'a> Output<'a> {
    /// `-o`, a .glb.
    pub fn glb(path: &'a Path) -> Self {
        Output {
            flag: "-o",
            path,
            extensions: &["glb"],
        }
    }

    /// `--params`, MANO parameters as .npz or .json.
    pub fn params(path: &'a Path) -> Self {
        Output {
            flag: "--params",
            path,
            extensions: &["npz", "json"],
        }
    }
}

/// Refuses, before anything is written, outputs that would lose a file: one that is a
/// file the command reads (`inputs`: each path with what it is, "the goals file"), one
/// without its format's extension (so that a slip of a flag cannot put a .glb over a mesh
/// or a goals file), and two outputs that are one file (the second would replace the
/// first). Existing files of the output's own format are replaced, as `-o` does.
pub fn check_outputs(outputs: &[Output<'_>], inputs: &[(&Path, &str)]) -> Result<(), InputError> {
    for (k, out) in outputs.iter().enumerate() {
        if let Some((path, what)) = inputs.iter().find(|(input, _)| same_file(out.path, input)) {
            return Err(InputError(format!(
                "{} {}: would replace {what} {}",
                out.flag,
                out.path.display(),
                path.display()
            )));
        }
        let ext = out
            .path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .unwrap_or_default();
        if !out.extensions.contains(&ext.as_str()) {
            let wanted: Vec<String> = out.extensions.iter().map(|e| format!(".{e}")).collect();
            return Err(InputError(format!(
                "{} {}: the file name must end in {}",
                out.flag,
                out.path.display(),
                wanted.join(" or ")
            )));
        }
        if let Some(earlier) = outputs[..k].iter().find(|o| same_file(o.path, out.path)) {
            return Err(InputError(format!(
                "{} {} and {} {} are the same file",
                earlier.flag,
                earlier.path.display(),
                out.flag,
                out.path.display()
            )));
        }
    }
    Ok(())
}

/// Whether two paths name one file: the same path once symbolic links and `..` are
/// resolved (for a file not there yet, its folder's), or, for two existing files, one
/// file under two hard links.
fn same_file(a: &Path, b: &Path) -> bool {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        if let (Ok(x), Ok(y)) = (std::fs::metadata(a), std::fs::metadata(b)) {
            return x.dev() == y.dev() && x.ino() == y.ino();
        }
    }
    match (resolved(a), resolved(b)) {
        (Some(x), Some(y)) => x == y,
        _ => a == b,
    }
}

/// The path with links and `..` resolved: the file's own where it exists, else its
/// folder's joined with its name.
fn resolved(path: &Path) -> Option<PathBuf> {
    if let Ok(p) = path.canonicalize() {
        return Some(p);
    }
    let name = path.file_name()?;
    let parent = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    Some(parent.canonicalize().ok()?.join(name))
}

/// The mesh files a request was read from (absolute, or relative to the working folder),
/// for [`check_outputs`].
pub fn mesh_inputs(goals: &Path, request: &SynthRequest) -> Vec<PathBuf> {
    match &request.object_source {
        ObjectSource::Meshes(files) => {
            let base = goals.parent().unwrap_or(Path::new(""));
            files.iter().map(|f| base.join(f)).collect()
        }
        ObjectSource::Generated { .. } => Vec::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_that_would_lose_a_file_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        let goals = d.join("goals.toml");
        std::fs::write(&goals, "# mine").unwrap();
        let inputs = [(goals.as_path(), "the goals file")];
        let (a, b) = (d.join("a.glb"), d.join("sub/../b.glb"));
        std::fs::create_dir(d.join("sub")).unwrap();
        assert!(check_outputs(&[Output::glb(&a), Output::glb(&b)], &inputs).is_ok());
        // The input through another spelling, a hard link, or a link with the right
        // extension.
        let spelled = d.join("sub/../goals.toml");
        std::fs::hard_link(&goals, d.join("linked.toml")).unwrap();
        #[cfg(unix)]
        std::os::unix::fs::symlink(&goals, d.join("sneaky.glb")).unwrap();
        for path in [spelled, d.join("linked.toml"), d.join("sneaky.glb")] {
            if !path.exists() {
                continue;
            }
            let e = check_outputs(&[Output::glb(&path)], &inputs).unwrap_err().0;
            assert!(e.contains("would replace the goals file"), "{e}");
        }
        let e = check_outputs(&[Output::glb(&d.join("a.GLB.txt"))], &inputs)
            .unwrap_err()
            .0;
        assert!(e.contains("must end in .glb"), "{e}");
        assert!(check_outputs(&[Output::glb(&d.join("A.GLB"))], &inputs).is_ok());
        // Two outputs that are one file, though neither exists yet.
        let e = check_outputs(&[Output::glb(&a), Output::glb(&d.join("sub/../a.glb"))], &inputs)
            .unwrap_err()
            .0;
        assert!(e.contains("are the same file"), "{e}");
        assert_eq!(std::fs::read_to_string(&goals).unwrap(), "# mine");
    }
}
