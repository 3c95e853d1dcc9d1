//! Training on burn's ndarray autodiff backend: AdamW with gradient clipping, KL
//! annealing, held-out validation per epoch, checkpoints and a loss-curve picture.

use std::path::PathBuf;
use std::time::Instant;

use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamWConfig, GradientsParams};
use burn::prelude::*;
use cams_core::rng::Rng;

use crate::loss::{Batch, LossTerms, LossWeights, tensor};
use crate::model::{Cvae, PlannerConfig};
use crate::planner::cpu;
use crate::{Planner, PlannerError, TrainingSample};

/// How to train.
#[derive(Config, Debug)]
pub struct TrainConfig {
    /// The network.
    pub model: PlannerConfig,
    /// The loss terms' weights.
    #[config(default = "LossWeights::new()")]
    pub loss: LossWeights,
    /// Passes over the training samples.
    #[config(default = 100)]
    pub epochs: usize,
    /// Samples per optimizer step.
    #[config(default = 32)]
    pub batch_size: usize,
    /// AdamW's learning rate.
    #[config(default = 1e-4)]
    pub learning_rate: f64,
    /// AdamW's decoupled weight decay.
    #[config(default = 1e-4)]
    pub weight_decay: f32,
    /// The gradient's largest L2 norm (the reference's 5).
    #[config(default = 5.0)]
    pub grad_clip_norm: f32,
    /// Epochs over which the KL weight ramps linearly from `1 / n` of its value to all of
    /// it (0: no annealing). Lets the decoder learn to use `z` before the prior pulls.
    #[config(default = 10)]
    pub kl_warmup_epochs: usize,
    /// Save the weights every this many epochs (0: never) into `checkpoint_dir`.
    #[config(default = 0)]
    pub checkpoint_every: usize,
    /// Where checkpoints go: `epoch-NNNN.bpk` and the configuration as `planner.json`.
    pub checkpoint_dir: Option<PathBuf>,
    /// Where the loss-curve PNG goes at the end, if anywhere.
    pub loss_plot: Option<PathBuf>,
}

/// The six loss terms (unweighted) and the weighted total, averaged over samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct LossParts {
    /// The weighted sum (KL at the epoch's annealed weight).
    pub total: f64,
    /// Flags' binary cross-entropy.
    pub flags: f64,
    /// Contact position.
    pub position: f64,
    /// Contact normal.
    pub normal: f64,
    /// Tip offset.
    pub tip: f64,
    /// Directions.
    pub directions: f64,
    /// KL divergence.
    pub kl: f64,
}

impl LossParts {
    fn of(terms: &LossTerms, total: &Tensor<1>) -> Self {
        let v = |t: &Tensor<1>| f64::from(t.clone().into_scalar::<f32>());
        Self {
            total: v(total),
            flags: v(&terms.flags),
            position: v(&terms.position),
            normal: v(&terms.normal),
            tip: v(&terms.tip),
            directions: v(&terms.directions),
            kl: v(&terms.kl),
        }
    }

    /// `self + other * w`, for weighted means.
    fn add_scaled(&mut self, other: &Self, w: f64) {
        self.total += other.total * w;
        self.flags += other.flags * w;
        self.position += other.position * w;
        self.normal += other.normal * w;
        self.tip += other.tip * w;
        self.directions += other.directions * w;
        self.kl += other.kl * w;
    }
}

/// One epoch's account.
#[derive(Clone, Debug, PartialEq)]
pub struct EpochReport {
    /// Epoch number, from 0.
    pub epoch: usize,
    /// Training loss (as optimized: with sampled `z`).
    pub train: LossParts,
    /// Held-out loss with `z` at the posterior mean; `None` without validation samples.
    pub validation: Option<LossParts>,
    /// The KL weight's annealing factor in `[0, 1]`.
    pub kl_scale: f64,
    /// Optimizer steps taken.
    pub steps: usize,
    /// Wall time of the epoch's steps (not validation), seconds.
    pub train_secs: f64,
}

/// Every epoch's report.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct History {
    /// In order.
    pub epochs: Vec<EpochReport>,
}

/// Trains a planner from `seed` (weights, shuffling and noise all follow from it: the same
/// inputs give bit-identical weights). Calls `progress` after each epoch.
pub fn train(
    config: &TrainConfig,
    samples: &[TrainingSample],
    validation: &[TrainingSample],
    seed: u64,
    mut progress: impl FnMut(&EpochReport),
) -> Result<(Planner, History), PlannerError> {
    if samples.is_empty() || config.batch_size == 0 {
        return Err(PlannerError::Data(
            "training needs samples and a batch size above 0".into(),
        ));
    }
    let mc = &config.model;
    for s in samples.iter().chain(validation) {
        s.check(mc.num_stages, mc.num_parts)?;
    }
    let device = cpu().autodiff();
    let mut model = mc.init(&device, seed);
    let mut optimizer = AdamWConfig::new()
        .with_weight_decay(config.weight_decay)
        .with_grad_clipping(Some(GradientClippingConfig::Norm(config.grad_clip_norm)))
        .init();
    if let Some(dir) = config.checkpoint_dir.as_ref().filter(|_| config.checkpoint_every > 0) {
        let file = |e: std::io::Error| PlannerError::File {
            path: dir.clone(),
            message: e.to_string(),
        };
        std::fs::create_dir_all(dir).map_err(file)?;
        mc.save(dir.join("planner.json")).map_err(file)?;
    }
    let mut rng = Rng::new(seed ^ 0x7EA1_0000_0000_0001);
    let mut order: Vec<usize> = (0..samples.len()).collect();
    let mut history = History::default();
    for epoch in 0..config.epochs {
        let kl_scale = match config.kl_warmup_epochs {
            0 => 1.0,
            n => ((epoch + 1) as f64 / n as f64).min(1.0),
        };
        rng.shuffle(&mut order);
        let started = Instant::now();
        let mut train = LossParts::default();
        let mut steps = 0;
        for chunk in order.chunks(config.batch_size) {
            let picked: Vec<&TrainingSample> = chunk.iter().map(|i| &samples[*i]).collect();
            let batch = Batch::new(&picked, mc, &device)?;
            let noise = (0..picked.len() * mc.latent).map(|_| rng.normal() as f32).collect();
            let terms = loss_terms(&model, &batch, Some(tensor(noise, [picked.len(), mc.latent], &device)));
            let loss = terms.total(&config.loss, kl_scale);
            train.add_scaled(
                &LossParts::of(&terms, &loss),
                picked.len() as f64 / samples.len() as f64,
            );
            let grads = GradientsParams::from_grads(loss.backward(), &model);
            model = optimizer.step(config.learning_rate, model, grads);
            steps += 1;
        }
        let train_secs = started.elapsed().as_secs_f64();
        let valid = model.valid();
        let validation = (!validation.is_empty())
            .then(|| evaluate(&valid, mc, &config.loss, kl_scale, validation))
            .transpose()?;
        let report = EpochReport {
            epoch,
            train,
            validation,
            kl_scale,
            steps,
            train_secs,
        };
        progress(&report);
        history.epochs.push(report);
        if let Some(dir) = &config.checkpoint_dir
            && config.checkpoint_every > 0
            && (epoch + 1) % config.checkpoint_every == 0
        {
            Planner::from_model(mc.clone(), valid).save(&dir.join(format!("epoch-{:04}.bpk", epoch + 1)))?;
        }
    }
    if let Some(path) = &config.loss_plot {
        crate::plot::write_loss_curve(path, &history)?;
    }
    Ok((Planner::from_model(mc.clone(), model.valid()), history))
}

/// The loss of `samples` with `z` at the posterior mean (no noise: comparable across
/// epochs), in batches of 32, averaged over samples.
pub(crate) fn evaluate(
    model: &Cvae,
    config: &PlannerConfig,
    weights: &LossWeights,
    kl_scale: f64,
    samples: &[TrainingSample],
) -> Result<LossParts, PlannerError> {
    let device = cpu();
    let mut out = LossParts::default();
    for chunk in samples.chunks(32) {
        let picked: Vec<&TrainingSample> = chunk.iter().collect();
        let batch = Batch::new(&picked, config, &device)?;
        let terms = loss_terms(model, &batch, None);
        out.add_scaled(
            &LossParts::of(&terms, &terms.total(weights, kl_scale)),
            chunk.len() as f64 / samples.len() as f64,
        );
    }
    Ok(out)
}

/// The loss terms of a batch, with `z = mu + sigma * noise` (or `mu` without noise).
pub(crate) fn loss_terms(model: &Cvae, batch: &Batch, noise: Option<Tensor<2>>) -> LossTerms {
    let condition = model.condition(&batch.points, batch.control.clone());
    let (mu, logvar) = model.encode(condition.clone(), batch.contacts.clone(), batch.states.clone());
    let z = match noise {
        Some(eps) => mu.clone() + (logvar.clone() * 0.5).exp() * eps,
        None => mu.clone(),
    };
    let decoded = model.decode(condition, z, batch.temporal.clone());
    LossTerms::new(&decoded, batch, mu, logvar)
}
