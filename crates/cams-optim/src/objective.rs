//! Residuals and their analytic Jacobians, and the sinks that consume them.
//!
//! An [`Objective`] emits its residuals into a [`Sink`]: the solver's sink accumulates the
//! cost, the gradient `J^T r` and the Gauss-Newton matrix `J^T J` (block-banded, see
//! [`crate::banded`]); the tests' sink keeps the rows to compare with finite differences.

use cams_core::hand::{Hand, PosedHand, SparseJacobian};
use glam::DVec3;

use crate::banded::BlockBanded;
use crate::vars::{NUM_VARS, Vars, params_from_vars};

/// The named terms of the cost, for reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Term {
    /// Stage 1: fingertips to the plan's tip targets.
    Tip,
    /// Stage 1: finger directions to the plan's directions.
    Direction,
    /// Stage 1: first differences of the joint rotations.
    PoseSmoothness,
    /// Stage 1: first differences of the wrist position.
    WristSmoothness,
    /// Stage 2: in-contact fingers' distal vertices to their contact patches.
    Contact,
    /// Stage 2: hand vertices inside a part pushed out to its surface.
    Penetration,
    /// Stage 2: the wrist near its stage-1 path.
    WristAnchor,
    /// Stage 2: velocity of stage 2's correction to the motion.
    Velocity,
    /// Stage 2: acceleration of stage 2's correction to the motion.
    Acceleration,
}

impl Term {
    /// Number of terms.
    pub const COUNT: usize = 9;

    /// All terms, in report order.
    pub const ALL: [Term; Term::COUNT] = [
        Term::Tip,
        Term::Direction,
        Term::PoseSmoothness,
        Term::WristSmoothness,
        Term::Contact,
        Term::Penetration,
        Term::WristAnchor,
        Term::Velocity,
        Term::Acceleration,
    ];

    /// Lower-case name for reports.
    pub fn name(self) -> &'static str {
        match self {
            Term::Tip => "tip",
            Term::Direction => "direction",
            Term::PoseSmoothness => "pose_smoothness",
            Term::WristSmoothness => "wrist_smoothness",
            Term::Contact => "contact",
            Term::Penetration => "penetration",
            Term::WristAnchor => "wrist_anchor",
            Term::Velocity => "velocity",
            Term::Acceleration => "acceleration",
        }
    }
}

/// Where residuals go. Residuals already carry the square roots of their weights, so the
/// cost is the plain sum of squares (Huber-robustified where a delta is given).
pub trait Sink {
    /// A 3-row residual of one frame's variables; `huber_delta` (metres, or infinity)
    /// switches to a Huber loss beyond that residual length.
    fn point(&mut self, term: Term, frame: usize, r: DVec3, jac: &SparseJacobian, huber_delta: f64);
    /// A 1-row residual of one frame's variables.
    fn scalar(&mut self, term: Term, frame: usize, r: f64, jac: &Vars);
    /// A 1-row residual of variable `var` over frames `first..first + coeffs.len()`, with
    /// `d r / d x[first + k][var] = coeffs[k]`.
    fn temporal(&mut self, term: Term, first: usize, var: usize, coeffs: &[f64], r: f64);
    /// Whether the Jacobians given are read; when not, an objective may pass zeros and
    /// skip computing them (the residuals must be the same either way).
    fn wants_derivatives(&self) -> bool {
        true
    }
    /// Whether the cost emitted so far already decides what the caller asks (a trial
    /// step's cost has reached the cost it must beat): an objective may then stop
    /// emitting. Every residual only adds to the cost, so the rest cannot change that.
    fn settled(&self) -> bool {
        false
    }
}

/// A least-squares problem over the variables of every frame.
pub trait Objective {
    /// Number of frames.
    fn num_frames(&self) -> usize;
    /// Emits every residual at `x` (one entry per frame).
    fn residuals<S: Sink>(&self, x: &[Vars], sink: &mut S);
}

/// The solver's sink: cost per term, gradient and (optionally) the Gauss-Newton matrix.
pub struct NormalSink {
    /// Cost per [`Term`] (sums of squares).
    pub costs: [f64; Term::COUNT],
    /// `J^T r` per frame.
    pub grad: Vec<Vars>,
    /// `J^T J`, when asked for.
    pub hess: Option<BlockBanded>,
    /// Whether the gradient and the matrix are accumulated (false: the costs alone).
    derivatives: bool,
    /// The evaluation is settled once the cost reaches this.
    cap: f64,
    /// A point residual's derivatives by column, zero-padded: all zeros between residuals
    /// (each sets its columns and clears them after), where a fresh copy per residual
    /// cleared 1.2 kB every time.
    padded: [[f64; NUM_VARS]; 3],
}

impl NormalSink {
    /// An empty sink for `frames` frames.
    pub fn new(frames: usize, with_hessian: bool) -> Self {
        Self {
            costs: [0.0; Term::COUNT],
            grad: vec![[0.0; NUM_VARS]; frames],
            hess: with_hessian.then(|| BlockBanded::zeros(frames)),
            derivatives: true,
            cap: f64::INFINITY,
            padded: [[0.0; NUM_VARS]; 3],
        }
    }

    /// Empties the sink for another evaluation, keeping its buffers.
    pub fn reset(&mut self) {
        self.costs = [0.0; Term::COUNT];
        self.derivatives = true;
        self.cap = f64::INFINITY;
        for g in &mut self.grad {
            *g = [0.0; NUM_VARS];
        }
        if let Some(h) = &mut self.hess {
            h.clear();
        }
    }

    /// Empties the costs for an evaluation of the costs alone: the gradient and the
    /// matrix are left as they are (stale) until the next [`reset`](Self::reset).
    pub fn reset_costs_only(&mut self) {
        self.costs = [0.0; Term::COUNT];
        self.derivatives = false;
        self.cap = f64::INFINITY;
    }

    /// Settles the evaluation (see [`Sink::settled`]) once its cost reaches `cap`: an
    /// objective may then stop early, leaving the costs at or above `cap` and the
    /// gradient and the matrix incomplete. For a trial that only has to beat `cap`.
    pub fn settle_at(&mut self, cap: f64) {
        self.cap = cap;
    }

    /// The total cost.
    pub fn cost(&self) -> f64 {
        self.costs.iter().sum()
    }
}

impl Sink for NormalSink {
    fn point(&mut self, term: Term, frame: usize, r: DVec3, jac: &SparseJacobian, huber_delta: f64) {
        let norm = r.length();
        // Huber: cost 2 delta |r| - delta^2 beyond delta; the Gauss-Newton system then uses
        // the IRLS weight delta / |r| on J^T J and J^T r.
        let (cost, weight) = if norm <= huber_delta {
            (norm * norm, 1.0)
        } else {
            (2.0 * huber_delta * norm - huber_delta * huber_delta, huber_delta / norm)
        };
        self.costs[term as usize] += cost;
        if !self.derivatives {
            return;
        }
        let g = &mut self.grad[frame];
        for (c, d) in jac.iter() {
            g[c] += weight * d.dot(r);
        }
        if let Some(h) = &mut self.hess {
            // Only the rows of the columns that move the point (a fingertip: 6 global and
            // its finger's 4), but each row whole up to the diagonal against a zero-padded
            // copy of the derivatives, which vectorizes. The padding's zero products change
            // no entry's bits: entries start at +0.0, and x + (+-0.0) is x for x != 0 and
            // +0.0 for x = +0.0. Each product is the dot's own `(x x' + y y') + z z'`.
            let (columns, derivatives) = (jac.columns(), jac.derivatives());
            let padded = &mut self.padded;
            for (&c, d) in columns.iter().zip(derivatives) {
                let c = usize::from(c);
                (padded[0][c], padded[1][c], padded[2][c]) = (d.x, d.y, d.z);
            }
            let block = &mut h.diag[frame];
            for (&a, d) in columns.iter().zip(derivatives) {
                let a = usize::from(a);
                let ja = *d * weight;
                let row = block.row_mut(a);
                let [xs, ys, zs] = padded.each_ref().map(|p| &p[..=a]);
                for (((entry, x), y), z) in row.iter_mut().zip(xs).zip(ys).zip(zs) {
                    *entry += ja.x * x + ja.y * y + ja.z * z;
                }
            }
            for &c in columns {
                let c = usize::from(c);
                (padded[0][c], padded[1][c], padded[2][c]) = (0.0, 0.0, 0.0);
            }
        }
    }

    fn scalar(&mut self, term: Term, frame: usize, r: f64, jac: &Vars) {
        self.costs[term as usize] += r * r;
        if !self.derivatives {
            return;
        }
        for (gi, ji) in self.grad[frame].iter_mut().zip(jac) {
            *gi += ji * r;
        }
        if let Some(h) = &mut self.hess {
            let block = &mut h.diag[frame];
            for a in 0..NUM_VARS {
                if jac[a] == 0.0 {
                    continue;
                }
                for (b, entry) in block.row_mut(a).iter_mut().enumerate() {
                    *entry += jac[a] * jac[b];
                }
            }
        }
    }

    fn temporal(&mut self, term: Term, first: usize, var: usize, coeffs: &[f64], r: f64) {
        self.costs[term as usize] += r * r;
        if !self.derivatives {
            return;
        }
        for (k, c) in coeffs.iter().enumerate() {
            self.grad[first + k][var] += c * r;
        }
        if let Some(h) = &mut self.hess {
            for (i, ci) in coeffs.iter().enumerate() {
                for (j, cj) in coeffs.iter().enumerate().take(i + 1) {
                    h.add(first + i, var, first + j, var, ci * cj);
                }
            }
        }
    }

    fn wants_derivatives(&self) -> bool {
        self.derivatives
    }

    fn settled(&self) -> bool {
        self.cost() >= self.cap
    }
}

/// A posed frame: the hand at one frame's variables, with helpers for residual Jacobians.
pub struct PosedFrame<'a> {
    /// The posed hand.
    pub posed: PosedHand<'a>,
}

impl<'a> PosedFrame<'a> {
    /// Poses `hand` at `vars`.
    pub fn new(hand: &'a Hand, vars: &Vars) -> Self {
        Self {
            posed: hand.pose(&params_from_vars(hand.anatomical_frames(), vars)),
        }
    }

    /// Poses the same hand again at `vars`, in place (as [`PosedHand::repose`]).
    pub fn repose(&mut self, vars: &Vars) {
        let frames = self.posed.hand().anatomical_frames();
        self.posed.repose(&params_from_vars(frames, vars));
    }

    /// Vertex `i`'s world position; its derivative by the frame's variables into `jac`.
    pub fn vertex(&self, i: usize, jac: &mut SparseJacobian) -> DVec3 {
        self.posed.vertex_and_anatomical_jacobian(i, jac)
    }

    /// Joint `k`'s world position; its derivative by the frame's variables into `jac`.
    pub fn joint(&self, k: usize, jac: &mut SparseJacobian) -> DVec3 {
        self.posed.joint_anatomical_jacobian(k, jac);
        self.posed.joints()[k]
    }
}

/// `d/dx (a - b) / |a - b|` for points `a`, `b` with Jacobians `ja`, `jb`: the unit
/// direction, its Jacobian into `out`.
pub fn unit_direction(a: DVec3, ja: &SparseJacobian, b: DVec3, jb: &SparseJacobian, out: &mut SparseJacobian) -> DVec3 {
    let d = a - b;
    let len = d.length().max(1e-12);
    let u = d / len;
    out.combine(ja, jb, |da, db| {
        let dd = da - db;
        (dd - u * u.dot(dd)) / len
    });
    u
}

/// First (velocity) and second (acceleration) differences of every variable in `vars`
/// over all frames, each row weighted by `weights[var]` (square roots of cost weights).
pub fn difference_terms<S: Sink>(term: Term, order: usize, x: &[Vars], weights: &Vars, sink: &mut S) {
    let coeffs: &[f64] = match order {
        1 => &[-1.0, 1.0],
        2 => &[1.0, -2.0, 1.0],
        _ => unreachable!("orders 1 and 2 only"),
    };
    for first in 0..x.len().saturating_sub(order) {
        for (var, w) in weights.iter().enumerate() {
            if *w == 0.0 {
                continue;
            }
            let r: f64 = coeffs
                .iter()
                .enumerate()
                .map(|(k, c)| c * x[first + k][var])
                .sum::<f64>()
                * w;
            let scaled: [f64; 3] = std::array::from_fn(|k| coeffs.get(k).map_or(0.0, |c| c * w));
            sink.temporal(term, first, var, &scaled[..coeffs.len()], r);
        }
    }
}
