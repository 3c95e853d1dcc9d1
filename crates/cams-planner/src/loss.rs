//! Training batches as tensors, and the six-term loss with the paper's masking.

use burn::prelude::*;
use burn::tensor::activation::log_sigmoid;
use cams_core::plan::{CONTACT_LEN, EMBEDDING_LEN};

use crate::PlannerError;
use crate::data::{STATE_LEN, TRAINING_TIMES_PER_STAGE, TrainingSample, shape, temporal_encoding};
use crate::model::{Decoded, PlannerConfig};

/// The weights of the six loss terms: the paper's reference values, except the tip offset's
/// and the KL divergence's (see [`LossWeights::tip`] and [`LossWeights::kl`]).
#[derive(Config, Debug, PartialEq)]
pub struct LossWeights {
    /// Binary cross-entropy of all flags.
    #[config(default = 0.1)]
    pub flags: f64,
    /// Contact position in NPCS (where the true contact flag is 1).
    #[config(default = 500.0)]
    pub position: f64,
    /// Contact normal in NPCS (where the true contact flag is 1).
    #[config(default = 100.0)]
    pub normal: f64,
    /// Tip offset (where that end's true contact flag and the near flag are 1). Offsets are
    /// in metres, so the reference's 100 leaves a 2 cm error costing 0.04, which the
    /// planner then ignores (measured: 2.5 cm held-out error, fingertips planned inside a
    /// 1 cm laptop lid); 20,000 weighs a 2 cm error like the contact position's typical
    /// error.
    #[config(default = 20000.0)]
    pub tip: f64,
    /// The four directions (same mask as the tip).
    #[config(default = 1.0)]
    pub directions: f64,
    /// KL divergence (before annealing). 1 rather than the reference's 5: at 5 the latent
    /// code carries too little for the decoder to commit to one grasp, and the averaged
    /// plans held (measured on held-out laptops) Art 0.80 against 0.97 at 1, and on
    /// kettles Mov 0.70 against 0.97.
    #[config(default = 1.0)]
    pub kl: f64,
}

/// A batch of training samples on a device.
#[derive(Clone, Debug)]
pub(crate) struct Batch {
    /// Per part `[batch, points, 6]`.
    pub points: Vec<Tensor<3>>,
    /// `[batch, parts, 51]`.
    pub control: Tensor<3>,
    /// `[batch, transitions * parts * 5, 7]`.
    pub contacts: Tensor<3>,
    /// `[batch, stages * 10, parts * 5, 32]`.
    pub states: Tensor<4>,
    /// `[batch, stages, 10, 2K]`.
    pub temporal: Tensor<4>,
    /// `[batch, stages * 10, parts * 5, 1]`: 1 where the stage's start contact exists and
    /// the finger is near (the start embedding's loss counts there only).
    pub start_mask: Tensor<4>,
    /// The same for the stage's end contact.
    pub end_mask: Tensor<4>,
}

impl Batch {
    /// The tensors of `samples`, checked against `config` (all with the same point count).
    pub fn new(samples: &[&TrainingSample], config: &PlannerConfig, device: &Device) -> Result<Self, PlannerError> {
        let (stages, parts) = (config.num_stages, config.num_parts);
        let b = samples.len();
        if b == 0 {
            return Err(PlannerError::Data("an empty batch".into()));
        }
        let n = samples[0].condition.points_per_part();
        for s in samples {
            s.check(stages, parts)?;
            shape("shape points per part", n, s.condition.points_per_part())?;
        }
        let t = TRAINING_TIMES_PER_STAGE;
        let points = (0..parts)
            .map(|p| {
                let flat: Vec<f32> = samples
                    .iter()
                    .flat_map(|s| s.condition.points[p].iter().flatten())
                    .copied()
                    .collect();
                tensor(flat, [b, n, 6], device)
            })
            .collect();
        let control: Vec<f32> = samples
            .iter()
            .flat_map(|s| s.condition.control.iter().flatten())
            .copied()
            .collect();
        let contacts: Vec<f32> = samples
            .iter()
            .flat_map(|s| s.contacts.iter().flatten().flatten().flatten())
            .copied()
            .collect();
        let states: Vec<f32> = samples
            .iter()
            .flat_map(|s| {
                s.stages
                    .iter()
                    .flat_map(|st| st.states.iter().flatten().flatten().flatten())
            })
            .copied()
            .collect();
        let temporal: Vec<f32> = samples
            .iter()
            .flat_map(|s| s.stages.iter().flat_map(|st| st.times.iter()))
            .flat_map(|time| temporal_encoding(*time, config.temporal_frequencies))
            .collect();
        let mut start_mask = Vec::with_capacity(b * stages * t * parts * 5);
        let mut end_mask = Vec::with_capacity(b * stages * t * parts * 5);
        for sample in samples {
            for (s, stage) in sample.stages.iter().enumerate() {
                for time in &stage.states {
                    for (p, fingers) in time.iter().enumerate() {
                        for (f, row) in fingers.iter().enumerate() {
                            let near = f32::from(u8::from(row[STATE_LEN - 1] > 0.5));
                            let flag =
                                |transition: usize| f32::from(u8::from(sample.contacts[transition][p][f][0] > 0.5));
                            start_mask.push(if s == 0 { 0.0 } else { flag(s - 1) * near });
                            end_mask.push(flag(s) * near);
                        }
                    }
                }
            }
        }
        Ok(Self {
            points,
            control: tensor(control, [b, parts, crate::data::CONTROL_LEN], device),
            contacts: tensor(contacts, [b, config.contact_rows(), CONTACT_LEN], device),
            states: tensor(states, [b, stages * t, parts * 5, STATE_LEN], device),
            temporal: tensor(temporal, [b, stages, t, config.temporal_len()], device),
            start_mask: tensor(start_mask, [b, stages * t, parts * 5, 1], device),
            end_mask: tensor(end_mask, [b, stages * t, parts * 5, 1], device),
        })
    }
}

/// A tensor of the given shape from row-major numbers.
pub(crate) fn tensor<const D: usize>(values: Vec<f32>, dims: [usize; D], device: &Device) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, dims), device)
}

/// The six terms, unweighted, each a scalar tensor.
pub(crate) struct LossTerms {
    /// Mean BCE of the contact-target flags plus mean BCE of the per-time contact and
    /// near flags.
    pub flags: Tensor<1>,
    /// Squared NPCS distance of the contact point, mean over true contacts.
    pub position: Tensor<1>,
    /// Squared distance of the contact normal, mean over true contacts.
    pub normal: Tensor<1>,
    /// Squared tip-offset error, mean over masked (finger, time, end) entries.
    pub tip: Tensor<1>,
    /// Squared error of the four directions, mean over the same entries.
    pub directions: Tensor<1>,
    /// KL divergence from `N(0, I)`, summed over the latent, mean over the batch.
    pub kl: Tensor<1>,
}

impl LossTerms {
    /// The terms of a decoded batch against its targets.
    pub fn new(decoded: &Decoded, batch: &Batch, mu: Tensor<2>, logvar: Tensor<2>) -> Self {
        let predicted = decoded.contacts.clone();
        let truth = batch.contacts.clone();
        let contact_flag = truth.clone().narrow(2, 0, 1);
        let state_flags = 2 * EMBEDDING_LEN;
        let flags = bce_with_logits(predicted.clone().narrow(2, 0, 1), contact_flag.clone())
            + bce_with_logits(
                decoded.states.clone().narrow(3, state_flags, 2),
                batch.states.clone().narrow(3, state_flags, 2),
            );
        let squared = |a: Tensor<3>, b: Tensor<3>, from: usize| (a.narrow(2, from, 3) - b.narrow(2, from, 3)).square();
        let position = masked_mean(squared(predicted.clone(), truth.clone(), 1), contact_flag.clone());
        let normal = masked_mean(squared(predicted, truth, 4), contact_flag);
        let embedding_error = |from: usize, len: usize| {
            let part = |x: &Tensor<4>, end: usize| x.clone().narrow(3, end * EMBEDDING_LEN + from, len);
            let start = (part(&decoded.states, 0) - part(&batch.states, 0)).square() * batch.start_mask.clone();
            let end = (part(&decoded.states, 1) - part(&batch.states, 1)).square() * batch.end_mask.clone();
            let count = (batch.start_mask.clone().sum() + batch.end_mask.clone().sum()).clamp_min(1.0);
            (start.sum() + end.sum()) / count
        };
        let kl = (logvar.clone().exp() + mu.square() - logvar - 1.0).sum_dim(1).mean() * 0.5;
        Self {
            flags,
            position,
            normal,
            tip: embedding_error(0, 3),
            directions: embedding_error(3, EMBEDDING_LEN - 3),
            kl,
        }
    }

    /// The weighted sum, with the KL weight scaled by `kl_scale` (annealing).
    pub fn total(&self, w: &LossWeights, kl_scale: f64) -> Tensor<1> {
        self.flags.clone() * w.flags
            + self.position.clone() * w.position
            + self.normal.clone() * w.normal
            + self.tip.clone() * w.tip
            + self.directions.clone() * w.directions
            + self.kl.clone() * (w.kl * kl_scale)
    }
}

/// Mean binary cross-entropy of logits against probabilities, stable for large logits.
fn bce_with_logits<const D: usize>(logits: Tensor<D>, targets: Tensor<D>) -> Tensor<1> {
    let positive = log_sigmoid(logits.clone()) * targets.clone();
    let negative = log_sigmoid(logits.neg()) * (targets.neg() + 1.0);
    (positive + negative).mean().neg()
}

/// Squared errors summed over their last axis, averaged over the rows where `mask` is 1;
/// exactly zero when no row is.
fn masked_mean(squared: Tensor<3>, mask: Tensor<3>) -> Tensor<1> {
    let count = mask.clone().sum().clamp_min(1.0);
    (squared * mask).sum() / count
}
