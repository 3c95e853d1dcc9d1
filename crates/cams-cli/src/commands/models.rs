//! Planner weights on disk: the files `cams train` writes for one model.

use std::path::{Path, PathBuf};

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

    /// The files `cams train` writes (checkpoints aside).
    pub fn all(&self) -> [&Path; 4] {
        [&self.weights, &self.config, &self.record, &self.loss_curve]
    }
}
