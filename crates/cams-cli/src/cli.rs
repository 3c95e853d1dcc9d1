//! The command-line interface, declared with clap.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

/// cams: synthesize functional hand-object manipulation (CAMS, CVPR 2023).
#[derive(Debug, Parser)]
#[command(name = "cams", version, about, long_about = None)]
pub struct Cli {
    /// Options every command takes.
    #[command(flatten)]
    pub global: GlobalArgs,
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Options every command takes.
#[derive(Debug, Args)]
pub struct GlobalArgs {
    /// Print nothing but errors.
    #[arg(long, short, global = true)]
    pub quiet: bool,
    /// Print the result as JSON on stdout.
    #[arg(long, global = true)]
    pub json: bool,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Synthesize the hand motion of a goals file: sample plans from the CAMS planner,
    /// fit each (contacts, no penetration, smooth), write .glb files and score them.
    Synth(SynthArgs),
    /// Write a posed hand (the open hand, or a MANO model) as a glTF mesh.
    Hand(HandArgs),
    /// Validate a goals.toml and print a summary of the task.
    Check(CheckArgs),
    /// Write a ready-to-run goals.toml for a category's default task.
    Example(ExampleArgs),
    /// Play a goals file's object trajectory with the hand riding on a part, as an
    /// animated .glb (a sequence without synthesis, for tests and for looking).
    Replay(ReplayArgs),
    /// Score a sequence (.glb written by cams): penetration, contact-movement and
    /// articulation consistency.
    Eval(EvalArgs),
    /// Look at sequences (.glb written by cams): a window to scrub, play and compare
    /// them, or with --screenshot one frame rendered to a PNG without a display.
    View(ViewArgs),
    /// Generate physically checked demonstrations (one .npz each, plus manifest.json),
    /// or import recorded ones with `cams dataset import`.
    Dataset(DatasetArgs),
    /// Train the CAMS planner (the CVAE) of one category on `cams dataset` folders.
    Train(TrainArgs),
    /// Score the planner on held-out demonstrations in the paper's form: the
    /// demonstrations themselves, cams without contact optimization, and cams.
    Heldout(HeldoutArgs),
}

/// `cams heldout`.
#[derive(Debug, Args)]
pub struct HeldoutArgs {
    /// A dataset folder of one category, normally `cams dataset --split eval` (instances
    /// no training set has).
    #[arg(long)]
    pub data: PathBuf,
    /// Planner weights from `cams train`; default: the shipped planner.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// The seed of the latent codes and shape points.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Only the first N demonstrations (by file name; the others are not read).
    #[arg(long)]
    pub limit: Option<usize>,
    /// Synthesize the demonstrations' own plans instead of sampled ones (the synthesizer's
    /// round trip: what a perfect planner would reach).
    #[arg(long)]
    pub ground_truth_plans: bool,
    /// Also write each synthesized motion as `<demo>.glb` (and `<demo>-stage1.glb`,
    /// without contact optimization) into this folder.
    #[arg(long)]
    pub save: Option<PathBuf>,
    /// Replace motions an earlier `--save` wrote there.
    #[arg(long)]
    pub force: bool,
}

/// `cams synth`.
#[derive(Debug, Args)]
pub struct SynthArgs {
    /// The goals file (see `cams example`).
    pub goals: PathBuf,
    /// Where to write the animated .glb; with several samples `<stem>-0.glb`,
    /// `<stem>-1.glb`, ..
    #[arg(long, short)]
    pub output: PathBuf,
    /// Plans to sample from the planner (different grasps of one task), each synthesized,
    /// written and scored.
    #[arg(long, default_value_t = 1)]
    pub samples: usize,
    /// The seed of the latent codes and the shape points: the same inputs and seed give
    /// byte-identical files.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Also write MANO parameters as .npz or .json (numbered like the .glb).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Skip the contact stage (contact, penetration, smoothing): the plan's fit only.
    #[arg(long)]
    pub no_contact_opt: bool,
    /// Planner weights from `cams train` (`<stem>.bpk`, its `<stem>.json` beside);
    /// default: the planner shipped for the category.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// A MANO model (.npz); default: the open hand.
    #[arg(long)]
    pub mano: Option<PathBuf>,
    /// Worker threads for the samples; default: every core.
    #[arg(long)]
    pub jobs: Option<usize>,
}

/// `cams train`.
#[derive(Debug, Args)]
pub struct TrainArgs {
    /// The category: laptop, bucket, scissors, pliers or kettle.
    #[arg(long, value_parser = ["laptop", "bucket", "scissors", "pliers", "kettle"])]
    pub category: String,
    /// Dataset folders (as `cams dataset` writes); several are pooled.
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Held-out demonstrations to validate on each epoch (e.g. a `cams dataset --split eval`
    /// folder); default: every tenth demonstration of --data is held out.
    #[arg(long)]
    pub validation: Option<PathBuf>,
    /// The model's path: `<stem>.bpk` (weights), `<stem>.json` (configuration),
    /// `<stem>.train.json` (how it was trained) and `<stem>.loss.png` are written.
    #[arg(long, short)]
    pub out: PathBuf,
    /// Passes over the training samples.
    #[arg(long, default_value_t = 120)]
    pub epochs: usize,
    /// Weights, shuffling and noise follow from this seed (same inputs and seed: the same
    /// weights, bit for bit).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// AdamW's learning rate.
    #[arg(long, default_value_t = 1e-3)]
    pub learning_rate: f64,
    /// Samples per optimizer step.
    #[arg(long, default_value_t = 32)]
    pub batch_size: usize,
    /// The KL divergence's weight in the loss (after annealing).
    #[arg(long, default_value_t = 1.0)]
    pub kl_weight: f64,
    /// Epochs over which the KL weight ramps up to its full value (0: none).
    #[arg(long, default_value_t = 10)]
    pub kl_warmup_epochs: usize,
    /// Shape points sampled per part.
    #[arg(long, default_value_t = 256)]
    pub points: usize,
    /// Training samples drawn per demonstration (each with its own shape points and
    /// time samples).
    #[arg(long, default_value_t = 2)]
    pub draws: usize,
    /// Save the weights every this many epochs into `<stem>.checkpoints/` (0: never).
    #[arg(long, default_value_t = 0)]
    pub checkpoint_every: usize,
    /// Replace the model's files when they exist.
    #[arg(long)]
    pub force: bool,
}

/// `cams view`.
#[derive(Debug, Args)]
pub struct ViewArgs {
    /// The sequences; several (samples of one task) can be compared side by side. The
    /// window also opens with none, to drop files on.
    pub files: Vec<PathBuf>,
    /// The MANO model (.npz) the sequences were made with, when not the open hand.
    #[arg(long)]
    pub mano: Option<PathBuf>,
    /// Render one frame to this PNG and exit (no window; no display needed). Several
    /// files are drawn side by side.
    #[arg(long, requires = "files")]
    pub screenshot: Option<PathBuf>,
    /// The frame to render, or to open the window paused on (default: the window plays
    /// from frame 0); with several files, a shorter sequence shows its last frame.
    #[arg(long)]
    pub frame: Option<usize>,
    /// The screenshot's size in pixels, WIDTHxHEIGHT.
    #[arg(long, default_value = "1280x720", value_parser = parse_size, requires = "screenshot")]
    pub size: [u32; 2],
    /// Overlays to show, comma-separated: grid, skeleton, contacts (touching vertices
    /// green, penetrating red by depth), plan, axes (joint axes), frames (part frames),
    /// or none. Default: grid,contacts,plan,axes.
    #[arg(
        long,
        value_delimiter = ',',
        value_parser = ["grid", "skeleton", "contacts", "plan", "axes", "frames", "none"]
    )]
    pub overlays: Option<Vec<String>>,
    /// Close the window after drawing this many frames (for smoke tests).
    #[arg(long, conflicts_with = "screenshot")]
    pub quit_after_frames: Option<u64>,
}

/// A size as WIDTHxHEIGHT, each 1 to 8192 pixels.
fn parse_size(text: &str) -> Result<[u32; 2], String> {
    let bad = || format!("expected WIDTHxHEIGHT in pixels, each 1 to 8192 (e.g. 1280x720), found `{text}`");
    let (w, h) = text.split_once(['x', 'X']).ok_or_else(bad)?;
    let [w, h] = [w, h].map(|v| v.trim().parse::<u32>().ok().filter(|v| (1..=8192).contains(v)));
    Ok([w.ok_or_else(bad)?, h.ok_or_else(bad)?])
}

/// `cams dataset`: generate demonstrations, or `import` recorded ones.
#[derive(Debug, Args)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
pub struct DatasetArgs {
    /// `import`: recorded demonstrations instead of generated ones.
    #[command(subcommand)]
    pub import: Option<DatasetCommand>,
    /// What to generate.
    #[command(flatten)]
    pub generate: GenerateArgs,
}

/// What `cams dataset` does besides generating.
#[derive(Debug, Subcommand)]
pub enum DatasetCommand {
    /// Import a recorded demonstration: a folder with params.npz (as `cams replay
    /// --params` writes), one `<part name>.obj` per part in the category's canonical
    /// frame, and meta.toml (category, stage_end_frames, optional [[joint]]s).
    Import(ImportArgs),
}

/// `cams dataset import`.
#[derive(Debug, Args)]
pub struct ImportArgs {
    /// The recorded demonstration's folder.
    pub input: PathBuf,
    /// The dataset folder to write the .npz into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// The file name in `--out` (`.npz` added unless given); default: the input folder's name.
    #[arg(long)]
    pub name: Option<String>,
    /// Refuse (exit 1, nothing written) a demonstration that fails the acceptance
    /// thresholds (Pen <= 0.5 %, Mov >= 0.95, Art >= 0.95, joint limits); by default it
    /// is scored, reported and written.
    #[arg(long)]
    pub reject: bool,
    /// Points sampled on each part.
    #[arg(long, default_value_t = 1024)]
    pub points: usize,
    /// Replace an existing file of that name.
    #[arg(long)]
    pub force: bool,
}

/// `cams dataset` (generation).
#[derive(Debug, Args)]
pub struct GenerateArgs {
    /// The category: laptop, bucket, scissors, pliers or kettle.
    #[arg(long, required = true, value_parser = ["laptop", "bucket", "scissors", "pliers", "kettle"])]
    pub category: Option<String>,
    /// Accepted demonstrations wanted (over all shards).
    #[arg(long, required = true)]
    pub count: Option<usize>,
    /// The dataset's seed; attempt i's instance and variation seeds follow from it and i.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Which instance-seed pool: `train` (even instance seeds) or `eval` (odd), so the
    /// two never share an instance.
    #[arg(long, default_value = "train", value_parser = ["train", "eval"])]
    pub split: String,
    /// The folder to write into (created if missing).
    #[arg(long, required = true)]
    pub out: Option<PathBuf>,
    /// Produce only shard K of N (1-based, `K/N`): demonstration d belongs to shard
    /// `d mod N + 1`.
    #[arg(long)]
    pub shard: Option<String>,
    /// Worker threads; default: every core.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Tries per demonstration before it is given up (so at most tries x count attempts).
    #[arg(long, default_value_t = 4)]
    pub tries: usize,
    /// Points sampled on each part.
    #[arg(long, default_value_t = 1024)]
    pub points: usize,
    /// Also write each accepted demonstration as an animated .glb (with its plan).
    #[arg(long)]
    pub glb: bool,
    /// Replace a folder's demonstrations of another dataset (different category, seed,
    /// split, tries or points) instead of refusing, and remove demonstrations numbered
    /// beyond --count.
    #[arg(long)]
    pub force: bool,
}

/// `cams eval`.
#[derive(Debug, Args)]
pub struct EvalArgs {
    /// The sequence.
    pub sequence: PathBuf,
    /// The MANO model (.npz) the sequence was made with, when it was not the open hand.
    #[arg(long)]
    pub mano: Option<PathBuf>,
    /// Also print the per-frame table.
    #[arg(long)]
    pub frames: bool,
}

/// `cams replay`.
#[derive(Debug, Args)]
pub struct ReplayArgs {
    /// The goals file.
    pub goals: PathBuf,
    /// Where to write the animated .glb.
    #[arg(long, short)]
    pub output: PathBuf,
    /// The part the hand rides with (keeping its frame-0 pose relative to it); default:
    /// the category's moving part, or the root of a rigid object.
    #[arg(long)]
    pub attach: Option<String>,
    /// Also write MANO parameters as .npz or .json (hand_pose, hand_trans, obj_traj,
    /// fps, part_names, keypoints).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// A MANO model (.npz); default: the open hand.
    #[arg(long)]
    pub mano: Option<PathBuf>,
}

/// `cams check`.
#[derive(Debug, Args)]
pub struct CheckArgs {
    /// The goals file.
    pub goals: PathBuf,
    /// A MANO model (.npz) to pose hand presets with; default: the open hand.
    #[arg(long)]
    pub mano: Option<PathBuf>,
}

/// `cams example`.
#[derive(Debug, Args)]
pub struct ExampleArgs {
    /// The category: laptop, bucket, scissors, pliers or kettle.
    #[arg(value_parser = ["laptop", "bucket", "scissors", "pliers", "kettle"])]
    pub category: String,
    /// The built-in instance's seed (at most 2^63 - 1: TOML's integers are signed).
    #[arg(long, default_value_t = 0, value_parser = clap::value_parser!(u64).range(..=i64::MAX as u64))]
    pub seed: u64,
    /// The folder to write goals.toml into (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Also write the instance's parts as OBJ meshes and reference them, as a starting
    /// point for your own meshes.
    #[arg(long)]
    pub meshes: bool,
    /// Replace an existing goals.toml (and meshes) in the folder.
    #[arg(long)]
    pub force: bool,
}

/// `cams hand`.
#[derive(Debug, Args)]
pub struct HandArgs {
    /// Where to write the .glb.
    #[arg(long, short)]
    pub output: PathBuf,
    /// A pose as JSON: {"pose": [48 axis-angle numbers, radians], "wrist": [x, y, z]}
    /// (metres). Default: the flat hand with its wrist at the origin.
    #[arg(long, conflicts_with = "preset")]
    pub pose: Option<PathBuf>,
    /// A named finger pose instead of a pose file: flat, relaxed, fist or pinch.
    #[arg(long, value_parser = ["flat", "relaxed", "fist", "pinch"])]
    pub preset: Option<String>,
    /// A MANO model as .npz with MANO's keys (v_template, shapedirs, posedirs,
    /// J_regressor, weights, f, kintree_table; optionally hands_mean, hands_components,
    /// tip_vertices). Default: cams' open hand.
    #[arg(long)]
    pub mano: Option<PathBuf>,
    /// MANO shape coefficients, comma-separated (needs --mano).
    #[arg(long, value_delimiter = ',', allow_hyphen_values = true, requires = "mano")]
    pub betas: Vec<f64>,
    /// Also write the hand model in MANO's .npz layout (for numpy users, or to check a
    /// MANO loader against the open hand).
    #[arg(long)]
    pub save_npz: Option<PathBuf>,
}
