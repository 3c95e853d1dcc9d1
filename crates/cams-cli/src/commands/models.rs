//! Planner weights on disk: the files `cams train` writes for one model.

use std::path::{Path, PathBuf};

/// The configuration file in a checkpoint folder, shared by its `epoch-NNNN.bpk` files.
const CHECKPOINT_CONFIG: &str = "planner.json";

/// The files of one trained model, named from a common stem.
pub struct ModelFiles {
    /// Burnpack weights, `<stem>.bpk`.
    pub weights: PathBuf,
    /// The network's configuration, `<stem>.json` (needed to load the weights).
    pub config: PathBuf,
    /// How it was trained, `<stem>.train.json`.
    pub record: PathBuf,
    /// The loss curve, `<stem>.loss.png`.
    pub loss_curve: PathBuf,
    /// Checkpoints, `<stem>.checkpoints/`.
    pub checkpoints: PathBuf,
}

impl ModelFiles {
    /// The files of `path` (`laptop` or `laptop.bpk` both give `laptop.bpk`, `laptop.json`, ..).
    pub fn of(path: &Path) -> Self {
        let stem = if path.extension().is_some_and(|x| x == "bpk") {
            path.with_extension("")
        } else {
            path.to_path_buf()
        };
        let with = |suffix: &str| {
            let mut name = stem.clone().into_os_string();
            name.push(suffix);
            PathBuf::from(name)
        };
        Self {
            weights: with(".bpk"),
            config: with(".json"),
            record: with(".train.json"),
            loss_curve: with(".loss.png"),
            checkpoints: with(".checkpoints"),
        }
    }

    /// The files to load a model from: those of [`Self::of`], except that a checkpoint
    /// (`<stem>.checkpoints/epoch-NNNN.bpk`, without a `.json` of its own) takes its
    /// folder's shared configuration.
    pub fn to_load(path: &Path) -> Self {
        let mut files = Self::of(path);
        if let Some(dir) = files.weights.parent()
            && !files.config.exists()
            && dir.join(CHECKPOINT_CONFIG).exists()
        {
            files.config = dir.join(CHECKPOINT_CONFIG);
        }
        files
    }

    /// The files `cams train` writes (checkpoints aside).
    pub fn all(&self) -> [&Path; 4] {
        [&self.weights, &self.config, &self.record, &self.loss_curve]
    }
}
