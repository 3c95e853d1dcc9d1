//! Pieces several commands use: loading the hand model, the built-in generator.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use cams_core::hand::{Hand, HandModel};
use cams_core::object::{ArticulatedObject, Category, JointKind, Rigid};
use cams_core::request::{ObjectSource, SynthRequest, object_bounds};
use cams_planner::MAX_SHAPE_POINTS;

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

/// The hand (open, or MANO from `mano`), the validated request of a goals file and its
/// [`task_warnings`], which also go to stderr unless `quiet`.
pub fn load_request(
    goals: &Path,
    mano: Option<&Path>,
    quiet: bool,
) -> anyhow::Result<(Hand, SynthRequest, Vec<String>)> {
    let hand = load_hand_model(mano)?.shaped(&[])?;
    let ctx = cams_io::GoalsContext {
        generator: &generate,
        frames: hand.anatomical_frames(),
    };
    let request = cams_io::read_goals(goals, &ctx)?;
    let warnings = task_warnings(&hand, &request);
    if !quiet {
        for warning in &warnings {
            eprintln!("warning: {}: {warning}", goals.display());
        }
    }
    Ok((hand, request, warnings))
}

/// What in a valid task looks like a mistake: meshes in another unit or with another up
/// axis, a hinge away from its parent part, a goal that takes the object through the
/// table, an initial hand in the object or under the table. Valid tasks can do these on
/// purpose, so they are warnings, not errors.
fn task_warnings(hand: &Hand, request: &SynthRequest) -> Vec<String> {
    let (object, category) = (&request.object, request.category);
    let mut out = Vec::new();
    let (start_lo, _) = object_bounds(object, &request.goals.initial);
    if matches!(request.object_source, ObjectSource::Meshes(_)) {
        let [lo, hi] = cams_shapes::size_range(category);
        let size = cams_shapes::size_of(category, object);
        if !(size >= 0.5 * lo && size <= 2.0 * hi) {
            out.push(format!(
                "the meshes make a {} of {size:.3} m, outside {:.3} to {:.3} m: are they in metres?",
                category.name(),
                0.5 * lo,
                2.0 * hi
            ));
        }
        // Laptops, scissors and pliers lie flat, closed in their own frame: their
        // smallest extent is the height. (At the start a laptop may stand open.)
        let (rest_lo, rest_hi) = object_bounds(object, &object.rest_state(Rigid::IDENTITY));
        let extent = rest_hi - rest_lo;
        let flat = matches!(category, Category::Laptop | Category::Scissors | Category::Pliers);
        if flat && extent.y > extent.x.min(extent.z) {
            out.push(format!(
                "the {} is {:.3} m tall (y) but {:.3} m thin along a level axis: cams takes +y as up (a z-up mesh?)",
                category.name(),
                extent.y,
                extent.z.min(extent.x)
            ));
        }
        for joint in &object.joints {
            if let JointKind::Revolute { pivot, .. } = joint.kind {
                let (a, b) = object.parts[joint.parent].mesh.bounds();
                let gap = pivot.clamp(a, b).distance(pivot);
                if gap > 0.25 * extent.max_element() {
                    out.push(format!(
                        "joint `{}`'s pivot is {gap:.3} m from its parent part `{}`",
                        joint.name, object.parts[joint.parent].name
                    ));
                }
            }
        }
    }
    // The table is at y = 0, or where the object starts if that is lower; an object that
    // starts raised may well be put down on it.
    let table = start_lo.y.min(0.0);
    for stage in &request.goals.stages {
        let below = table - object_bounds(object, &stage.end).0.y;
        if below > 0.01 {
            out.push(format!(
                "stage `{}` ends with the object {below:.3} m below the table (y = {table:.3} m)",
                stage.name
            ));
        }
    }
    out.extend(initial_hand_warnings(hand, request, table));
    out
}

/// Frame 0 is the initial hand as given (no stage moves it): one that starts inside a
/// part, deeper than the penetration metric's threshold, or under the table shows in the
/// result's first frames and its scores.
fn initial_hand_warnings(hand: &Hand, request: &SynthRequest, table: f64) -> Vec<String> {
    let depth_m = cams_eval::EvalConfig::default().penetration_depth_m;
    let vertices = hand.pose(&request.initial_hand).vertices();
    let object = &request.object;
    let mut out = Vec::new();
    for (part, pose) in object.parts.iter().zip(object.part_poses(&request.goals.initial)) {
        let bvh = cams_geom::MeshBvh::with_quality(&part.mesh, cams_geom::BuildQuality::Fast);
        let part_from_world = pose.inverse();
        let depths: Vec<f64> = vertices
            .iter()
            .map(|v| -bvh.signed_distance(part_from_world.transform_point(*v)))
            .filter(|d| *d > depth_m)
            .collect();
        if let Some(deepest) = depths.iter().copied().reduce(f64::max) {
            out.push(format!(
                "the initial hand starts {:.1} mm inside part `{}` ({} of its {} vertices deeper than {:.0} mm), and frame 0 keeps it there",
                deepest * 1e3,
                part.name,
                depths.len(),
                vertices.len(),
                depth_m * 1e3
            ));
        }
    }
    let under = vertices.iter().filter(|v| table - v.y > depth_m).count();
    if under > 0 {
        let lowest = vertices.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
        out.push(format!(
            "the initial hand reaches {:.1} mm below the table (y = {table:.3} m; {under} vertices deeper than {:.0} mm)",
            (table - lowest) * 1e3,
            depth_m * 1e3
        ));
    }
    out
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

/// Most worker threads `--jobs` may ask for.
const MAX_JOBS: usize = 1024;

/// The worker threads of `--jobs` (default: every core) for `items` pieces of work, with
/// their count: never more threads than pieces, which would only cost their start.
pub fn worker_pool(jobs: Option<usize>, items: usize) -> anyhow::Result<(rayon::ThreadPool, usize)> {
    let jobs = match jobs {
        Some(0) => return Err(InputError("--jobs must be at least 1".into()).into()),
        Some(j) if j > MAX_JOBS => return Err(InputError(format!("--jobs {j}: at most {MAX_JOBS}")).into()),
        Some(j) => j,
        None => std::thread::available_parallelism().map_or(1, usize::from),
    };
    let jobs = jobs.min(items.max(1));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .context("starting the worker threads")?;
    Ok((pool, jobs))
}

/// The command line as run, for provenance records (a word that is not UTF-8, as a
/// folder may be named, with replacement characters: `std::env::args` would panic).
pub fn command_line() -> Vec<String> {
    std::env::args_os().map(|a| a.to_string_lossy().into_owned()).collect()
}

/// `--points` within 1 to [`MAX_SHAPE_POINTS`].
pub fn check_points(points: usize) -> Result<(), InputError> {
    if (1..=MAX_SHAPE_POINTS).contains(&points) {
        Ok(())
    } else {
        Err(InputError(format!(
            "--points {points}: must be 1 to {MAX_SHAPE_POINTS}"
        )))
    }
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

/// Refuses, before anything is written, outputs that would lose a file or are a slip: one
/// that names a file the command reads (`inputs`: each path with what it is, "the goals
/// file"), under any spelling or link (written atomically, it would replace that name's
/// file, or the link itself); one without its format's extension (so that a slip of a
/// flag cannot put a .glb over a mesh or a goals file); a folder, or one in a folder that
/// is not there; and two outputs that are one file (the second would replace the first). Existing files of the output's own
/// format are replaced, as `-o` does.
pub fn check_outputs(outputs: &[Output<'_>], inputs: &[(&Path, &str)]) -> Result<(), InputError> {
    refuse_replacing(outputs.iter().map(|o| (o.flag, o.path)), inputs)?;
    let mut written: HashMap<FileId, &Output<'_>> = HashMap::with_capacity(outputs.len());
    for out in outputs {
        let id = FileId::of(out.path);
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
        if out.path.is_dir() {
            return Err(InputError(format!("{} {}: is a folder", out.flag, out.path.display())));
        }
        // Found now, not after the work that the file was to hold.
        if let Some(folder) = out.path.parent().filter(|p| !p.as_os_str().is_empty())
            && !folder.is_dir()
        {
            let why = if folder.exists() {
                "is a file, not a folder"
            } else {
                "is not there"
            };
            return Err(InputError(format!(
                "{} {}: there is no folder {} (it {why})",
                out.flag,
                out.path.display(),
                folder.display()
            )));
        }
        if let Some(earlier) = written.insert(id, out) {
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

/// Refuses outputs (each with the flag that names it) that name a file the command reads
/// (`inputs`: each path with what it is), under any spelling or link, whatever `--force`
/// says: written atomically, an output would replace that name's file, or the link itself.
pub fn refuse_replacing<'a>(
    outputs: impl IntoIterator<Item = (&'a str, &'a Path)>,
    inputs: &[(&Path, &str)],
) -> Result<(), InputError> {
    let read: Vec<(FileId, &Path, &str)> = inputs.iter().map(|&(p, what)| (FileId::of(p), p, what)).collect();
    for (flag, out) in outputs {
        let id = FileId::of(out);
        if let Some((_, path, what)) = read.iter().find(|(input, ..)| *input == id) {
            return Err(InputError(format!(
                "{flag} {}: would replace {what} {}",
                out.display(),
                path.display()
            )));
        }
    }
    Ok(())
}

/// What makes two paths one file: for an existing file its device and inode (one file
/// under two hard links), else the path with links and `..` resolved (for a file not
/// there yet, its folder's joined with its name).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
enum FileId {
    #[cfg(unix)]
    Inode(u64, u64),
    Path(PathBuf),
}

impl FileId {
    fn of(path: &Path) -> Self {
        #[cfg(unix)]
        if let Ok(meta) = std::fs::metadata(path) {
            use std::os::unix::fs::MetadataExt;
            return FileId::Inode(meta.dev(), meta.ino());
        }
        if let Ok(p) = path.canonicalize() {
            return FileId::Path(p);
        }
        let parent = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        match (parent.canonicalize(), path.file_name()) {
            (Ok(folder), Some(name)) => FileId::Path(folder.join(name)),
            _ => FileId::Path(path.to_path_buf()),
        }
    }
}

/// Creates the folder an output goes into (`flag` names it in errors), with its parents;
/// a file already at that path is the user's slip, said so rather than as an OS error.
pub fn create_folder(flag: &str, dir: &Path) -> anyhow::Result<()> {
    if dir.exists() && !dir.is_dir() {
        return Err(InputError(format!("{flag} {}: is a file, not a folder", dir.display())).into());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))
}

/// Whether two paths are one existing folder.
pub fn same_folder(a: &Path, b: &Path) -> bool {
    matches!((a.canonicalize(), b.canonicalize()), (Ok(x), Ok(y)) if x == y)
}

/// The files a task reads, for [`check_outputs`]: its goals file, the meshes
/// [`mesh_inputs`] lists and the MANO model, if any.
pub fn task_inputs<'a>(
    goals: &'a Path,
    meshes: &'a [PathBuf],
    mano: Option<&'a Path>,
) -> Vec<(&'a Path, &'static str)> {
    let mut inputs = vec![(goals, "the goals file")];
    inputs.extend(meshes.iter().map(|m| (m.as_path(), "the mesh")));
    inputs.extend(mano.map(|m| (m, "the MANO model")));
    inputs
}

/// The mesh files a request was read from, glTF buffers included (absolute, or relative
/// to the working folder), for [`check_outputs`].
pub fn mesh_inputs(goals: &Path, request: &SynthRequest) -> Vec<PathBuf> {
    match &request.object_source {
        ObjectSource::Meshes(files) => {
            let base = goals.parent().unwrap_or(Path::new(""));
            files.iter().flat_map(|f| cams_io::mesh_files(&base.join(f))).collect()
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
        std::fs::create_dir(d.join("q.glb")).unwrap();
        let e = check_outputs(&[Output::glb(&d.join("q.glb"))], &inputs).unwrap_err().0;
        assert!(e.contains("is a folder"), "{e}");
        let e = check_outputs(&[Output::glb(&d.join("new/r.glb"))], &inputs)
            .unwrap_err()
            .0;
        assert!(
            e.contains("there is no folder") && e.contains("(it is not there)"),
            "{e}"
        );
        // A file where the folder belongs says so.
        let e = check_outputs(&[Output::glb(&goals.join("r.glb"))], &inputs)
            .unwrap_err()
            .0;
        assert!(e.contains("(it is a file, not a folder)"), "{e}");
        assert_eq!(std::fs::read_to_string(&goals).unwrap(), "# mine");
    }
}
