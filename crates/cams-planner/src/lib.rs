//! `cams-planner`: the CAMS planner (paper 4.2), a conditional VAE in burn that maps an
//! object's parts and an initial hand to a [`cams_core::plan::CamsPlan`].
//!
//! - Condition: per part a PointNet over NPCS points with normals, joined with the initial
//!   hand seen from that part (51 numbers) into a condition embedding ([`Condition`]).
//! - Motion encoder (training only): condition, every contact target and every stage's
//!   sampled finger states -> `mu`, `logvar` of the latent `z`.
//! - Decoder: per (transition, part) a head for the five fingers' contact rows
//!   `[flag, NPCS point, NPCS normal]`; per (stage, part) a head that takes the condition,
//!   `z` and the temporal encoding of a time in `[0, 1]` and gives the five fingers' two
//!   embeddings (relative to the stage's start and end contacts) and contact / near flags.
//!
//! Data is plain Rust ([`TrainingSample::from_plan`] from a plan and its task), training
//! is [`train`] (ndarray autodiff backend, AdamW, the six-term masked loss of
//! [`LossWeights`]), inference is [`Planner::sample`] from weights saved by
//! [`Planner::save`] and read by [`Planner::load`].
//!
//! ```
//! use cams_core::hand::HandParams;
//! use cams_core::object::{Category, Rigid};
//! use cams_planner::{Condition, Latent, Planner, PlannerConfig};
//!
//! let laptop = cams_shapes::generate(Category::Laptop, 7, &Default::default());
//! let start = laptop.rest_state(Rigid::IDENTITY);
//! let hand = HandParams::flat(glam::DVec3::new(0.0, 0.15, 0.1));
//! let condition = Condition::new(&laptop, &start, &hand, 256, 0);
//! // Untrained here; `Planner::load(config, path)` for trained weights.
//! let planner = Planner::new(PlannerConfig::new(2, 2), 0);
//! let plan = planner.sample(&condition, &Latent::Seed(1)).unwrap();
//! assert!(plan.check(2, 2).is_ok());
//! ```

mod data;
mod error;
mod loss;
mod model;
mod planner;
mod plot;
pub mod shipped;
mod train;

pub use data::{
    CONTROL_LEN, Condition, DECODED_TIMES_PER_STAGE, POINT_CHANNELS, STATE_LEN, StageTargets, TRAINING_TIMES_PER_STAGE,
    TrainingSample,
};
pub use error::PlannerError;
pub use loss::LossWeights;
pub use model::{MAX_SHAPE_POINTS, PlannerConfig};
pub use planner::{Latent, Planner};
pub use plot::loss_curve_png;
pub use train::{EpochReport, History, LossParts, TrainConfig, train};

/// burn's `Config` trait: `save` / `load` of [`PlannerConfig`] and [`TrainConfig`] as JSON.
pub use burn::config::Config;

#[cfg(test)]
mod tests;
