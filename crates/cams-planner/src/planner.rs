//! Inference: a trained CVAE that samples CAMS plans.

use std::path::{Path, PathBuf};

use burn::module::{ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::prelude::*;
use burn::store::{ModuleRecord, RecordError};
use burn::tensor::Bytes;
use cams_core::plan::{CONTACT_LEN, CamsPlan};
use cams_core::rng::Rng;

use crate::PlannerError;
use crate::data::{
    Condition, DECODED_TIMES_PER_STAGE, POINT_CHANNELS, STATE_LEN, plan_from_rows, shape, temporal_encoding,
};
use crate::loss::tensor;
use crate::model::{Cvae, PlannerConfig};

/// The latent code a plan is decoded from.
#[derive(Clone, Debug, PartialEq)]
pub enum Latent {
    /// `z ~ N(0, I)` drawn from this seed.
    Seed(u64),
    /// This `z` (of the configuration's latent size).
    Given(Vec<f32>),
}

/// A CVAE ready for inference, on burn's ndarray CPU backend.
#[derive(Debug)]
pub struct Planner {
    config: PlannerConfig,
    model: Cvae,
}

/// The CPU device the planner runs on.
#[allow(deprecated)] // burn 0.22 deprecates ndarray in favour of flex; the project pins ndarray (faster here)
pub(crate) fn cpu() -> Device {
    Device::ndarray()
}

impl Planner {
    /// An untrained planner with weights drawn from `seed`.
    pub fn new(config: PlannerConfig, seed: u64) -> Self {
        let model = config.init(&cpu(), seed);
        Self { config, model }
    }

    /// A trained model (from [`crate::train`]).
    pub(crate) fn from_model(config: PlannerConfig, model: Cvae) -> Self {
        Self { config, model }
    }

    /// Its configuration.
    pub fn config(&self) -> &PlannerConfig {
        &self.config
    }

    /// Number of trainable numbers.
    pub fn num_params(&self) -> usize {
        self.model.num_params()
    }

    /// The weights as burnpack bytes (what [`Planner::save`] writes), for callers that
    /// write files their own way (atomically, into an archive).
    /// The same weights give the same bytes: burn's parameter ids (random per run, and
    /// written into the file) are renumbered in module order first.
    pub fn to_bytes(&self) -> Result<Vec<u8>, PlannerError> {
        let numbered = self.model.clone().map(&mut NumberedIds(0));
        let bytes = numbered.into_record().into_bytes().map_err(|e| PlannerError::File {
            path: PathBuf::from("<memory>"),
            message: e.to_string(),
        })?;
        Ok(bytes.to_vec())
    }

    /// Writes the weights as burnpack. The configuration is not in the file: save it
    /// beside with burn's `Config::save`.
    pub fn save(&self, path: &Path) -> Result<(), PlannerError> {
        let bytes = self.to_bytes()?;
        std::fs::write(path, bytes).map_err(|e| PlannerError::File {
            path: path.to_path_buf(),
            message: e.to_string(),
        })
    }

    /// The planner of `config` with the weights in `path`; weights saved from another
    /// configuration (part or stage count, widths) are refused with what did not fit.
    pub fn load(config: PlannerConfig, path: &Path) -> Result<Self, PlannerError> {
        let bytes = std::fs::read(path).map_err(|e| PlannerError::File {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        Self::from_bytes(config, &bytes, path)
    }

    /// The planner of `config` with burnpack weights `bytes` (as [`Planner::to_bytes`]
    /// gives); `origin` names them in errors.
    pub fn from_bytes(config: PlannerConfig, bytes: &[u8], origin: &Path) -> Result<Self, PlannerError> {
        if let Some(problem) = config.problem() {
            return Err(PlannerError::Data(format!(
                "the configuration for `{}`: {problem}",
                origin.display()
            )));
        }
        let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes.to_vec()));
        let model = record
            .and_then(|record| config.lazy(&cpu()).try_load_record(record))
            .map_err(|e| match e {
                RecordError::Validation(message) => PlannerError::Weights {
                    path: origin.to_path_buf(),
                    config: format!(
                        "{} parts, {} stages, points {:?}, condition {}, encoder {:?}, decoder {:?}, latent {}, K {}",
                        config.num_parts,
                        config.num_stages,
                        config.point_widths,
                        config.condition_width,
                        config.encoder_widths,
                        config.decoder_widths,
                        config.latent,
                        config.temporal_frequencies
                    ),
                    message,
                },
                RecordError::Io(message) => PlannerError::File {
                    path: origin.to_path_buf(),
                    message,
                },
            })?;
        let planner = Self { config, model };
        match planner.non_finite_weights() {
            0 => Ok(planner),
            n => Err(PlannerError::File {
                path: origin.to_path_buf(),
                message: format!("{n} weights are not finite numbers (a training that diverged)"),
            }),
        }
    }

    /// How many weights are NaN or infinite: none for a usable planner.
    pub fn non_finite_weights(&self) -> usize {
        let mut count = NonFinite(0);
        self.model.visit(&mut count);
        count.0
    }

    /// Samples a plan for `condition` from `latent`: contact targets per transition
    /// (flag above 0.5) and [`DECODED_TIMES_PER_STAGE`] evenly spaced samples per stage.
    pub fn sample(&self, condition: &Condition, latent: &Latent) -> Result<CamsPlan, PlannerError> {
        let c = &self.config;
        condition.check(c.num_parts)?;
        let device = cpu();
        let z = match latent {
            Latent::Seed(seed) => {
                let mut rng = Rng::new(*seed);
                (0..c.latent).map(|_| rng.normal() as f32).collect()
            }
            Latent::Given(z) => {
                shape("latent size", c.latent, z.len())?;
                z.clone()
            }
        };
        let n = condition.points_per_part();
        let points: Vec<Tensor<3>> = condition
            .points
            .iter()
            .map(|p| tensor(p.iter().flatten().copied().collect(), [1, n, POINT_CHANNELS], &device))
            .collect();
        let control = tensor(
            condition.control.iter().flatten().copied().collect(),
            [1, c.num_parts, crate::data::CONTROL_LEN],
            &device,
        );
        let times: Vec<f64> = (0..DECODED_TIMES_PER_STAGE)
            .map(|i| i as f64 / (DECODED_TIMES_PER_STAGE - 1) as f64)
            .collect();
        let encoding: Vec<f32> = (0..c.num_stages)
            .flat_map(|_| {
                times
                    .iter()
                    .flat_map(|t| temporal_encoding(*t as f32, c.temporal_frequencies))
            })
            .collect();
        let temporal = tensor(
            encoding,
            [1, c.num_stages, DECODED_TIMES_PER_STAGE, c.temporal_len()],
            &device,
        );
        let cond = self.model.condition(&points, control);
        let decoded = self.model.decode(cond, tensor(z, [1, c.latent], &device), temporal);
        Ok(self.plan_of(decoded, times))
    }

    /// The plan of decoded numbers (flags through the sigmoid).
    fn plan_of(&self, decoded: crate::model::Decoded, times: Vec<f64>) -> CamsPlan {
        let c = &self.config;
        let probabilities = |x: Tensor<3>| {
            let flag = burn::tensor::activation::sigmoid(x.clone().narrow(2, 0, 1));
            Tensor::cat(vec![flag, x.narrow(2, 1, CONTACT_LEN - 1)], 2)
        };
        let contacts = values(probabilities(decoded.contacts));
        let flags = 2 * cams_core::plan::EMBEDDING_LEN;
        let states = decoded.states;
        let states = Tensor::cat(
            vec![
                states.clone().narrow(3, 0, flags),
                burn::tensor::activation::sigmoid(states.narrow(3, flags, 2)),
            ],
            3,
        );
        let states = values(states);
        let contact_rows: Vec<Vec<[[f32; CONTACT_LEN]; 5]>> = contacts
            .chunks(c.num_parts * 5 * CONTACT_LEN)
            .map(|t| t.chunks(5 * CONTACT_LEN).map(rows::<CONTACT_LEN>).collect())
            .collect();
        let per_time = c.num_parts * 5 * STATE_LEN;
        let stages = states
            .chunks(DECODED_TIMES_PER_STAGE * per_time)
            .map(|stage| {
                let samples = stage
                    .chunks(per_time)
                    .map(|time| time.chunks(5 * STATE_LEN).map(rows::<STATE_LEN>).collect())
                    .collect();
                (times.clone(), samples)
            })
            .collect::<Vec<_>>();
        plan_from_rows(c.num_parts, &contact_rows, &stages)
    }
}

/// Gives parameters the ids 0, 1, 2, .. in visiting order.
struct NumberedIds(u64);

impl ModuleMapper for NumberedIds {
    fn map_float<const D: usize>(&mut self, param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        let (_, tensor, _) = param.consume();
        self.0 += 1;
        Param::initialized(ParamId::from(self.0 - 1), tensor)
    }
}

/// Counts the weights that are not finite.
struct NonFinite(usize);

impl ModuleVisitor for NonFinite {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        // Counted by tensor ops: reading millions of weights out one by one (`values`)
        // took a third of a `cams synth` run.
        let count = param.val().is_finite().bool_not().int().sum().into_scalar::<i64>();
        self.0 += usize::try_from(count).expect("a count is not negative");
    }
}

/// A tensor's numbers, row-major.
fn values<const D: usize>(x: Tensor<D>) -> Vec<f32> {
    x.into_data()
        .try_into_vec::<f32>()
        .expect("the planner computes in f32")
}

/// Five fingers' rows of `N` numbers.
fn rows<const N: usize>(numbers: &[f32]) -> [[f32; N]; 5] {
    std::array::from_fn(|f| std::array::from_fn(|i| numbers[f * N + i]))
}
