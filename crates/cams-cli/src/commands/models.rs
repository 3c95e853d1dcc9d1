//! Planner weights on disk: the files `cams train` writes for one model.

use std::path::{Path, PathBuf};

/// The configuration file in a checkpoint folder, shared by its `epoch-NNNN.bpk` files.
const CHECKPOINT_CONFIG: &str = "planner.json";
/// A run's checkpoint folder is `<stem>.checkpoints`.
const CHECKPOINTS_SUFFIX: &str = ".checkpoints";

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
    /// The files of `path`: `laptop`, or any one of its files (`laptop.bpk`,
    /// `laptop.json`, `laptop.train.json`), gives `laptop.bpk`, `laptop.json`, ..
    pub fn of(path: &Path) -> Self {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default();
        let stem = [".train.json", ".bpk", ".json"]
            .iter()
            .find_map(|suffix| name.strip_suffix(suffix).filter(|s| !s.is_empty()))
            .map_or_else(|| path.to_path_buf(), |s| path.with_file_name(s));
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
            checkpoints: with(CHECKPOINTS_SUFFIX),
        }
    }

    /// The files to load a model from: those of [`Self::of`], except that a checkpoint
    /// (`<stem>.checkpoints/epoch-NNNN.bpk`) takes its folder's shared configuration and
    /// its run's training record (`<stem>.train.json`).
    pub fn to_load(path: &Path) -> Self {
        let mut files = Self::of(path);
        let run = files.weights.parent().and_then(|dir| {
            let name = dir.file_name()?.to_str()?;
            let stem = name.strip_suffix(CHECKPOINTS_SUFFIX)?;
            Some((dir.to_path_buf(), dir.with_file_name(stem)))
        });
        if let Some((dir, stem)) = run {
            files.config = dir.join(CHECKPOINT_CONFIG);
            files.record = Self::of(&stem).record;
        }
        files
    }

    /// The files `cams train` writes (checkpoints aside).
    pub fn all(&self) -> [&Path; 4] {
        [&self.weights, &self.config, &self.record, &self.loss_curve]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checkpoints_load_with_their_run_and_models_with_their_own_files() {
        let model = ModelFiles::to_load(Path::new("models/laptop.bpk"));
        assert_eq!(model.config, Path::new("models/laptop.json"));
        // A model named `planner` beside it changes nothing.
        let planner = ModelFiles::to_load(Path::new("models/planner"));
        assert_eq!(planner.config, Path::new("models/planner.json"));
        let checkpoint = ModelFiles::to_load(Path::new("models/laptop.checkpoints/epoch-0010.bpk"));
        assert_eq!(
            checkpoint.weights,
            Path::new("models/laptop.checkpoints/epoch-0010.bpk")
        );
        assert_eq!(checkpoint.config, Path::new("models/laptop.checkpoints/planner.json"));
        assert_eq!(checkpoint.record, Path::new("models/laptop.train.json"));
        // Any of a model's files names the model.
        for name in ["models/laptop", "models/laptop.json", "models/laptop.train.json"] {
            assert_eq!(
                ModelFiles::to_load(Path::new(name)).weights,
                Path::new("models/laptop.bpk")
            );
        }
    }
}
