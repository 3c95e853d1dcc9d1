//! The CVAE of paper 4.2 as burn modules.

use std::sync::Mutex;

use burn::module::{ModuleVisitor, Param};
use burn::nn::{Elu, EluConfig, LayerNorm, LayerNormConfig, Linear, LinearConfig};
use burn::prelude::*;
use cams_core::plan::CONTACT_LEN;

use crate::data::{CONTROL_LEN, POINT_CHANNELS, STATE_LEN, TRAINING_TIMES_PER_STAGE};

/// The network's sizes. Every width is configuration; the defaults are sized to train in
/// minutes on one CPU core (the reference's 1024-2048 wide decoders are far too slow
/// there) while leaving each head several times wider than its output.
#[derive(Config, Debug, PartialEq)]
pub struct PlannerConfig {
    /// Object parts (kettle 1; laptop, scissors, pliers, bucket 2).
    pub num_parts: usize,
    /// Manipulation stages (pliers and kettle 3; the others 2).
    pub num_stages: usize,
    /// The PointNet's per-point widths; the last is the part feature (max-pooled).
    #[config(default = "vec![32, 64, 32]")]
    pub point_widths: Vec<usize>,
    /// Width of each part's condition embedding.
    #[config(default = 32)]
    pub condition_width: usize,
    /// Hidden widths of the motion encoder.
    #[config(default = "vec![256, 256]")]
    pub encoder_widths: Vec<usize>,
    /// Hidden widths of every decoder head.
    #[config(default = "vec![256, 256]")]
    pub decoder_widths: Vec<usize>,
    /// Shape points per part the model is trained and sampled with (the PointNet's max
    /// pool takes any count; this keeps inference on the training distribution).
    #[config(default = 256)]
    pub points_per_part: usize,
    /// Size of the latent code `z`.
    #[config(default = 64)]
    pub latent: usize,
    /// Frequencies `K` of the temporal encoding (`sin`/`cos` of `2^k pi (t - 0.5)`, `k < K`).
    #[config(default = 3)]
    pub temporal_frequencies: usize,
}

/// Linear, layer norm, ELU. Layer norm rather than the reference's batch norm: it behaves
/// the same at batch size 1 (inference) as in training.
#[derive(Module, Debug)]
struct Block {
    linear: Linear,
    norm: LayerNorm,
    activation: Elu,
}

impl Block {
    fn new(input: usize, output: usize, device: &Device) -> Self {
        Self {
            linear: LinearConfig::new(input, output).init(device),
            norm: LayerNormConfig::new(output).init(device),
            activation: EluConfig::new().init(),
        }
    }

    /// # Shapes
    /// `[.., input]` -> `[.., output]`.
    fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.activation.forward(self.norm.forward(self.linear.forward(x)))
    }
}

/// Blocks of the given widths.
fn blocks(input: usize, widths: &[usize], device: &Device) -> Vec<Block> {
    let mut width = input;
    widths
        .iter()
        .map(|&w| Block::new(std::mem::replace(&mut width, w), w, device))
        .collect()
}

/// Blocks, then a plain linear output layer.
#[derive(Module, Debug)]
struct Mlp {
    hidden: Vec<Block>,
    output: Linear,
}

impl Mlp {
    fn new(input: usize, widths: &[usize], output: usize, device: &Device) -> Self {
        Self {
            hidden: blocks(input, widths, device),
            output: LinearConfig::new(widths.last().copied().unwrap_or(input), output).init(device),
        }
    }

    /// # Shapes
    /// `[.., input]` -> `[.., output]`.
    fn forward<const D: usize>(&self, x: Tensor<D>) -> Tensor<D> {
        self.output.forward(self.hidden.iter().fold(x, |x, b| b.forward(x)))
    }
}

/// A PointNet: shared per-point layers (as `Linear` on `[batch, points, channels]`: burn's
/// Conv1d is very slow on CPU backends), then a max over the points.
#[derive(Module, Debug)]
struct PointNet {
    layers: Vec<Block>,
}

impl PointNet {
    /// # Shapes
    /// `[batch, points, 6]` -> `[batch, feature]`.
    fn forward(&self, points: Tensor<3>) -> Tensor<2> {
        self.layers
            .iter()
            .fold(points, |x, b| b.forward(x))
            .max_dim(1)
            .squeeze_dim(1)
    }
}

/// The CVAE: per part a PointNet and a condition layer; a motion encoder to `(mu, logvar)`;
/// one discrete head per (transition, part) and one continuous-time head per (stage, part).
#[derive(Module, Debug)]
pub(crate) struct Cvae {
    point_nets: Vec<PointNet>,
    conditions: Vec<Block>,
    encoder: Vec<Block>,
    mu: Linear,
    logvar: Linear,
    discrete: Vec<Mlp>,
    continuous: Vec<Mlp>,
}

/// Burn's CPU random source is one global stream: seeding it and drawing the initial
/// weights happen under this lock so that parallel callers cannot interleave.
static INIT_LOCK: Mutex<()> = Mutex::new(());

/// Forces lazily initialized parameters to draw their values now.
struct Materialize;

impl ModuleVisitor for Materialize {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        let _ = param.val();
    }
}

/// Most shape points per part a planner samples (the shipped planners use 256): more
/// only costs time and memory.
pub const MAX_SHAPE_POINTS: usize = 16_384;
/// Most parts, stages, layers of a width list or temporal frequencies a configuration
/// may give (the categories have at most 2 parts and 3 stages).
const MAX_NETWORK_COUNT: usize = 16;
/// Widest layer, condition embedding or latent code a configuration may give.
const MAX_WIDTH: usize = 4096;

impl PlannerConfig {
    /// What makes this configuration unusable, if anything. The widths must also fit the
    /// weights loaded into them (burn checks that), but a hand-edited file could ask for
    /// zero or a hundred million shape points, or a part or stage count that builds that
    /// many network heads before any weight is read: every count is held to a range.
    pub fn problem(&self) -> Option<String> {
        let counts = [
            ("points_per_part", self.points_per_part, 1, MAX_SHAPE_POINTS),
            ("num_parts", self.num_parts, 1, MAX_NETWORK_COUNT),
            ("num_stages", self.num_stages, 1, MAX_NETWORK_COUNT),
            ("condition_width", self.condition_width, 1, MAX_WIDTH),
            ("latent", self.latent, 1, MAX_WIDTH),
            ("temporal_frequencies", self.temporal_frequencies, 0, MAX_NETWORK_COUNT),
        ];
        let lists = [
            ("point_widths", &self.point_widths),
            ("encoder_widths", &self.encoder_widths),
            ("decoder_widths", &self.decoder_widths),
        ];
        counts
            .into_iter()
            .find(|(_, n, min, max)| !(*min..=*max).contains(n))
            .map(|(key, n, min, max)| format!("`{key}` is {n}, expected {min} to {max}"))
            .or_else(|| {
                lists.into_iter().find_map(|(key, widths)| {
                    (widths.len() > MAX_NETWORK_COUNT || widths.iter().any(|w| !(1..=MAX_WIDTH).contains(w))).then(
                        || {
                            format!(
                                "`{key}` is {widths:?}, expected at most {MAX_NETWORK_COUNT} widths of 1 to {MAX_WIDTH}"
                            )
                        },
                    )
                })
            })
    }

    /// Numbers of the condition embedding (all parts).
    pub(crate) fn condition_len(&self) -> usize {
        self.num_parts * self.condition_width
    }

    /// Numbers of the temporal encoding.
    pub(crate) fn temporal_len(&self) -> usize {
        2 * self.temporal_frequencies
    }

    /// Contact rows of one sample: transitions x parts x fingers.
    pub(crate) fn contact_rows(&self) -> usize {
        self.num_stages * self.num_parts * 5
    }

    /// The model with weights drawn from `seed` (the same seed gives the same weights).
    pub(crate) fn init(&self, device: &Device, seed: u64) -> Cvae {
        let _guard = INIT_LOCK.lock().unwrap_or_else(|e| e.into_inner());
        device.seed(seed);
        let model = self.lazy(device);
        model.visit(&mut Materialize);
        model
    }

    /// The model with its parameters not drawn yet: the shape to load weights into,
    /// which replace them without a single random draw.
    pub(crate) fn lazy(&self, device: &Device) -> Cvae {
        let feature = self.point_widths.last().copied().unwrap_or(POINT_CHANNELS);
        let cond = self.condition_len();
        let heads = self.num_stages * self.num_parts;
        let states = self.num_stages * TRAINING_TIMES_PER_STAGE * self.num_parts * 5 * STATE_LEN;
        let encoder_in = cond + self.contact_rows() * CONTACT_LEN + states;
        let encoder_out = self.encoder_widths.last().copied().unwrap_or(encoder_in);
        Cvae {
            point_nets: (0..self.num_parts)
                .map(|_| PointNet {
                    layers: blocks(POINT_CHANNELS, &self.point_widths, device),
                })
                .collect(),
            conditions: (0..self.num_parts)
                .map(|_| Block::new(feature + CONTROL_LEN, self.condition_width, device))
                .collect(),
            encoder: blocks(encoder_in, &self.encoder_widths, device),
            mu: LinearConfig::new(encoder_out, self.latent).init(device),
            logvar: LinearConfig::new(encoder_out, self.latent).init(device),
            discrete: (0..heads)
                .map(|_| Mlp::new(cond + self.latent, &self.decoder_widths, 5 * CONTACT_LEN, device))
                .collect(),
            continuous: (0..heads)
                .map(|_| {
                    let input = cond + self.latent + self.temporal_len();
                    Mlp::new(input, &self.decoder_widths, 5 * STATE_LEN, device)
                })
                .collect(),
        }
    }
}

/// What the decoder produces for a batch.
pub(crate) struct Decoded {
    /// `[batch, transitions * parts * 5, 7]`; column 0 is the flag's logit.
    pub contacts: Tensor<3>,
    /// `[batch, stages * times, parts * 5, 32]`; columns 30 and 31 are the contact and
    /// near flags' logits.
    pub states: Tensor<4>,
}

impl Cvae {
    /// The condition embedding.
    ///
    /// # Shapes
    /// `points`: per part `[batch, points, 6]`; `control`: `[batch, parts, 51]`
    /// -> `[batch, parts * condition_width]`.
    pub fn condition(&self, points: &[Tensor<3>], control: Tensor<3>) -> Tensor<2> {
        let [batch, parts, _] = control.dims();
        let per_part = self
            .point_nets
            .iter()
            .zip(&self.conditions)
            .zip(points)
            .enumerate()
            .map(|(p, ((net, layer), x))| {
                let control = control.clone().narrow(1, p, 1).reshape([batch, CONTROL_LEN]);
                layer.forward(Tensor::cat(vec![net.forward(x.clone()), control], 1))
            })
            .collect();
        debug_assert_eq!(parts, self.point_nets.len());
        Tensor::cat(per_part, 1)
    }

    /// The posterior's mean and log-variance.
    ///
    /// # Shapes
    /// `condition`: `[batch, parts * condition_width]`; `contacts`:
    /// `[batch, transitions * parts * 5, 7]`; `states`: `[batch, stages * 10, parts * 5, 32]`
    /// -> (`[batch, latent]`, `[batch, latent]`).
    pub fn encode(&self, condition: Tensor<2>, contacts: Tensor<3>, states: Tensor<4>) -> (Tensor<2>, Tensor<2>) {
        let [batch, ..] = contacts.dims();
        let x = Tensor::cat(
            vec![
                condition,
                contacts.reshape([batch as i64, -1]),
                states.reshape([batch as i64, -1]),
            ],
            1,
        );
        let h = self.encoder.iter().fold(x, |x, b| b.forward(x));
        (self.mu.forward(h.clone()), self.logvar.forward(h))
    }

    /// The plan's numbers for a latent code, at the given times of every stage.
    ///
    /// # Shapes
    /// `condition`: `[batch, parts * condition_width]`; `z`: `[batch, latent]`;
    /// `temporal`: `[batch, stages, times, 2K]` -> [`Decoded`].
    pub fn decode(&self, condition: Tensor<2>, z: Tensor<2>, temporal: Tensor<4>) -> Decoded {
        let [batch, stages, times, encoding] = temporal.dims();
        let parts = self.point_nets.len();
        let cz = Tensor::cat(vec![condition, z], 1);
        let width = cz.dims()[1];
        let contacts = self
            .discrete
            .iter()
            .map(|head| head.forward(cz.clone()).reshape([batch, 5, CONTACT_LEN]))
            .collect();
        let cz_over_time = cz.unsqueeze_dim::<3>(1).expand([batch, times, width]);
        let states = (0..stages)
            .map(|s| {
                let t = temporal.clone().narrow(1, s, 1).reshape([batch, times, encoding]);
                let input = Tensor::cat(vec![cz_over_time.clone(), t], 2);
                let per_part = (0..parts)
                    .map(|p| {
                        self.continuous[s * parts + p]
                            .forward(input.clone())
                            .reshape([batch, times, 5, STATE_LEN])
                    })
                    .collect();
                Tensor::cat(per_part, 2)
            })
            .collect();
        Decoded {
            contacts: Tensor::cat(contacts, 1),
            states: Tensor::cat(states, 1),
        }
    }
}
