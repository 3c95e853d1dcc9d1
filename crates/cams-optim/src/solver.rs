//! Minimizers over an [`Objective`]: Levenberg-Marquardt on the block-banded normal
//! equations, and the reference implementation's Adam for comparison.

use std::time::Instant;

use cams_core::hand::DOF_LIMITS;

use crate::banded::BandedCholesky;
use crate::objective::{NormalSink, Objective, Term};
use crate::vars::{FIRST_DOF, NUM_VARS, Vars, clamp_to_limits};

/// Settings of the Levenberg-Marquardt solver.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LmSettings {
    /// At most this many accepted or rejected steps.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction.
    pub relative_tolerance: f64,
    /// Initial damping, relative to the matrix diagonal.
    pub initial_damping: f64,
    /// Solve variables that no residual couples with another (a finger nothing touches:
    /// only its smoothness terms) as scalar chains, and the dense block kernels over the
    /// rest ([`BandedCholesky::set_split_uncoupled`]): the same steps up to rounding.
    /// Off: the full-width arithmetic of the demonstrations the shipped planners were
    /// trained on, which keeps `cams dataset` reproducing them to the bit.
    pub split_uncoupled: bool,
}

impl Default for LmSettings {
    fn default() -> Self {
        Self {
            max_iterations: 30,
            relative_tolerance: 1e-3,
            initial_damping: 1e-3,
            split_uncoupled: true,
        }
    }
}

/// Settings of the first-order reference mode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdamSettings {
    /// Steps.
    pub steps: usize,
    /// Learning rate.
    pub learning_rate: f64,
}

/// What a solve did.
#[derive(Clone, Debug, PartialEq)]
pub struct SolveStats {
    /// Steps taken (accepted and rejected).
    pub iterations: usize,
    /// Objective evaluations.
    pub evaluations: usize,
    /// The cost before.
    pub initial_cost: f64,
    /// The final cost per term.
    pub costs: [f64; Term::COUNT],
    /// Whether it stopped by its convergence test (not by the iteration cap).
    pub converged: bool,
    /// Of the solve's time, factoring and solving the normal equations, seconds (zero for
    /// a first-order method).
    pub linear_seconds: f64,
}

impl SolveStats {
    /// The final total cost.
    pub fn cost(&self) -> f64 {
        self.costs.iter().sum()
    }
}

fn evaluate<O: Objective>(objective: &O, x: &[Vars], with_hessian: bool) -> NormalSink {
    let mut sink = NormalSink::new(x.len(), with_hessian);
    objective.residuals(x, &mut sink);
    sink
}

/// Whether variable `v` sits on a limit that the descent direction `-g` pushes past.
fn blocked(x: &Vars, g: &Vars, v: usize) -> bool {
    if v < FIRST_DOF {
        return false;
    }
    let [lo, hi] = DOF_LIMITS[v - FIRST_DOF];
    (x[v] <= lo && g[v] > 0.0) || (x[v] >= hi && g[v] < 0.0)
}

/// The buffers of [`levenberg_marquardt_in`], kept between solves of one size (the
/// rounds of stage 2): two evaluations, the factorization, the step and the trial.
pub struct LmWorkspace {
    current: NormalSink,
    candidate: NormalSink,
    factor: BandedCholesky,
    pinned: Vec<[bool; NUM_VARS]>,
    step: Vec<Vars>,
    trial: Vec<Vars>,
}

impl LmWorkspace {
    /// Buffers for motions of `frames` frames.
    pub fn new(frames: usize) -> Self {
        Self {
            current: NormalSink::new(frames, true),
            candidate: NormalSink::new(frames, true),
            factor: BandedCholesky::new(frames),
            pinned: vec![[false; NUM_VARS]; frames],
            step: vec![[0.0; NUM_VARS]; frames],
            trial: vec![[0.0; NUM_VARS]; frames],
        }
    }

    /// The frame count this workspace is for.
    pub fn frames(&self) -> usize {
        self.step.len()
    }
}

/// Minimizes `objective` from `x` (updated in place) by Levenberg-Marquardt. Frame 0 stays
/// fixed when `fix_first`; finger DOFs stay within their limits (projected steps, with
/// variables held at a limit they are pushed against).
pub fn levenberg_marquardt<O: Objective>(
    objective: &O,
    x: &mut [Vars],
    fix_first: bool,
    settings: &LmSettings,
) -> SolveStats {
    levenberg_marquardt_in(objective, x, fix_first, settings, &mut LmWorkspace::new(x.len()))
}

/// [`levenberg_marquardt`] in a workspace of `x`'s frame count.
///
/// # Panics
/// If the workspace is for another frame count.
pub fn levenberg_marquardt_in<O: Objective>(
    objective: &O,
    x: &mut [Vars],
    fix_first: bool,
    settings: &LmSettings,
    workspace: &mut LmWorkspace,
) -> SolveStats {
    let n = x.len();
    assert_eq!(workspace.frames(), n, "a workspace for {n} frames");
    let LmWorkspace {
        current,
        candidate,
        factor,
        pinned,
        step,
        trial,
    } = workspace;
    factor.set_split_uncoupled(settings.split_uncoupled);
    for v in x.iter_mut() {
        clamp_to_limits(v);
    }
    current.reset();
    objective.residuals(x, current);
    let initial_cost = current.cost();
    let mut lambda = settings.initial_damping;
    let mut stats = SolveStats {
        iterations: 0,
        evaluations: 1,
        initial_cost,
        costs: current.costs,
        converged: false,
        linear_seconds: 0.0,
    };
    while stats.iterations < settings.max_iterations {
        stats.iterations += 1;
        for f in 0..n {
            step[f] = current.grad[f].map(|v| -v);
            let frozen = fix_first && f == 0;
            for (v, s) in step[f].iter_mut().enumerate() {
                pinned[f][v] = frozen || blocked(&x[f], &current.grad[f], v);
                if pinned[f][v] {
                    *s = 0.0;
                }
            }
        }
        let hess = current.hess.as_ref().expect("the workspace keeps the matrix");
        let linear = Instant::now();
        let factored = factor.factor_damped(hess, lambda, pinned);
        if factored.is_ok() {
            factor.solve_in_place(step);
        }
        stats.linear_seconds += linear.elapsed().as_secs_f64();
        if factored.is_err() {
            lambda *= 10.0;
            continue;
        }
        for ((t, xf), df) in trial.iter_mut().zip(x.iter()).zip(step.iter()) {
            *t = std::array::from_fn(|k| xf[k] + df[k]);
            clamp_to_limits(t);
        }
        // The last step allowed only needs the trial's cost (nothing uses its
        // derivatives after the loop); so does a step that the Gauss-Newton model expects
        // to end the solve by the tolerance (it is evaluated again, with derivatives, if
        // it is accepted and does not). Either way the steps taken are the same.
        let final_step = stats.iterations == settings.max_iterations;
        let likely_final =
            !final_step && predicted_decrease(current, step, lambda) <= settings.relative_tolerance * current.cost();
        if final_step || likely_final {
            candidate.reset_costs_only();
        } else {
            candidate.reset();
        }
        // A trial whose cost reaches the current one is rejected whatever the rest of
        // its residuals add: the evaluation may stop there.
        candidate.settle_at(current.cost());
        objective.residuals(trial, candidate);
        stats.evaluations += 1;
        let (old, new) = (current.cost(), candidate.cost());
        if new < old {
            let converged = old - new <= settings.relative_tolerance * old;
            if likely_final && !converged {
                candidate.reset();
                objective.residuals(trial, candidate);
                stats.evaluations += 1;
            }
            x.copy_from_slice(trial);
            std::mem::swap(current, candidate);
            lambda = (lambda * 0.3).max(1e-9);
            if converged {
                stats.converged = true;
                break;
            }
        } else {
            lambda *= 8.0;
            if lambda > 1e8 {
                // No descent left at any damping: a (constrained) minimum.
                stats.converged = true;
                break;
            }
        }
    }
    stats.costs = current.costs;
    stats
}

/// The decrease of the cost that the Gauss-Newton model at `sink` predicts for `step`, a
/// solution of `(H + lambda D) step = -g`: `cost(0) - cost(step) = -2 g.step - step.H.step`,
/// which is `-g.step + lambda step.D.step` (`D` the damped diagonal, as
/// [`BandedCholesky::factor_damped`] makes it).
fn predicted_decrease(sink: &NormalSink, step: &[Vars], lambda: f64) -> f64 {
    let hess = sink.hess.as_ref().expect("the workspace keeps the matrix");
    step.iter()
        .zip(&sink.grad)
        .zip(&hess.diag)
        .map(|((s, g), d)| {
            (0..NUM_VARS)
                .map(|v| -g[v] * s[v] + lambda * d[(v, v)].max(1e-6) * s[v] * s[v])
                .sum::<f64>()
        })
        .sum()
}

/// Minimizes `objective` from `x` by Adam (the reference implementation's first-order
/// method), with the same frame-0 and limit handling as [`levenberg_marquardt`].
pub fn adam<O: Objective>(objective: &O, x: &mut [Vars], fix_first: bool, settings: &AdamSettings) -> SolveStats {
    const BETA1: f64 = 0.9;
    const BETA2: f64 = 0.999;
    const EPS: f64 = 1e-8;
    let n = x.len();
    let mut m = vec![[0.0; NUM_VARS]; n];
    let mut s = vec![[0.0; NUM_VARS]; n];
    let first = evaluate(objective, x, false);
    let initial_cost = first.cost();
    let mut costs = first.costs;
    let mut grad = first.grad;
    for step in 1..=settings.steps {
        let (c1, c2) = (1.0 - BETA1.powi(step as i32), 1.0 - BETA2.powi(step as i32));
        for f in usize::from(fix_first)..n {
            for v in 0..NUM_VARS {
                // The gradient of the sum of squares is 2 J^T r.
                let g = 2.0 * grad[f][v];
                m[f][v] = BETA1 * m[f][v] + (1.0 - BETA1) * g;
                s[f][v] = BETA2 * s[f][v] + (1.0 - BETA2) * g * g;
                x[f][v] -= settings.learning_rate * (m[f][v] / c1) / ((s[f][v] / c2).sqrt() + EPS);
            }
            clamp_to_limits(&mut x[f]);
        }
        let next = evaluate(objective, x, false);
        costs = next.costs;
        grad = next.grad;
    }
    SolveStats {
        iterations: settings.steps,
        evaluations: settings.steps + 1,
        initial_cost,
        costs,
        converged: false,
        linear_seconds: 0.0,
    }
}

#[cfg(test)]
mod tests {
    use std::cell::Cell;

    use cams_core::hand::SparseJacobian;
    use glam::DVec3;

    use super::*;
    use crate::objective::{Sink, difference_terms};

    /// Rosenbrock's valley in the first two variables of every frame, the frames tied by a
    /// light velocity term; counts the frames it emits.
    struct Valley {
        frames: usize,
        emitted: Cell<usize>,
    }

    impl Objective for Valley {
        fn num_frames(&self) -> usize {
            self.frames
        }

        fn residuals<S: Sink>(&self, x: &[Vars], sink: &mut S) {
            for (f, v) in x.iter().enumerate() {
                if sink.settled() {
                    return;
                }
                self.emitted.set(self.emitted.get() + 1);
                let mut jac = [0.0; NUM_VARS];
                (jac[0], jac[1]) = (-20.0 * v[0], 10.0);
                sink.scalar(Term::Tip, f, 10.0 * (v[1] - v[0] * v[0]), &jac);
                jac = [0.0; NUM_VARS];
                jac[0] = -1.0;
                sink.scalar(Term::Tip, f, 1.0 - v[0], &jac);
            }
            let mut weights = [0.0; NUM_VARS];
            (weights[0], weights[1]) = (0.1, 0.1);
            difference_terms(Term::Velocity, 1, x, &weights, sink);
        }
    }

    /// Passes everything on but never reports the evaluation settled.
    struct Unsettled<'s, S>(&'s mut S);

    impl<S: Sink> Sink for Unsettled<'_, S> {
        fn point(&mut self, term: Term, frame: usize, r: DVec3, jac: &SparseJacobian, huber_delta: f64) {
            self.0.point(term, frame, r, jac, huber_delta);
        }

        fn scalar(&mut self, term: Term, frame: usize, r: f64, jac: &Vars) {
            self.0.scalar(term, frame, r, jac);
        }

        fn temporal(&mut self, term: Term, first: usize, var: usize, coeffs: &[f64], r: f64) {
            self.0.temporal(term, first, var, coeffs, r);
        }

        fn wants_derivatives(&self) -> bool {
            self.0.wants_derivatives()
        }
    }

    /// The same objective, every evaluation emitted whole.
    struct Whole<'o>(&'o Valley);

    impl Objective for Whole<'_> {
        fn num_frames(&self) -> usize {
            self.0.num_frames()
        }

        fn residuals<S: Sink>(&self, x: &[Vars], sink: &mut S) {
            self.0.residuals(x, &mut Unsettled(sink));
        }
    }

    #[test]
    fn trials_cut_short_take_the_very_same_steps() {
        let frames = 12;
        let start: Vec<Vars> = (0..frames)
            .map(|f| {
                let mut v = [0.0; NUM_VARS];
                (v[0], v[1]) = (-1.2 - 0.05 * f as f64, 1.0 + 0.1 * f as f64);
                v
            })
            .collect();
        let settings = LmSettings {
            max_iterations: 200,
            relative_tolerance: 1e-12,
            initial_damping: 1e-6,
            ..LmSettings::default()
        };
        let valley = Valley {
            frames,
            emitted: Cell::new(0),
        };
        let mut cut = start.clone();
        let cut_stats = levenberg_marquardt(&valley, &mut cut, false, &settings);
        let cut_emitted = valley.emitted.replace(0);
        let mut whole = start;
        let whole_stats = levenberg_marquardt(&Whole(&valley), &mut whole, false, &settings);
        let whole_emitted = valley.emitted.get();
        let bits = |x: &[Vars]| x.iter().flatten().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&cut), bits(&whole), "the same motion to the bit");
        let verdict = |s: &SolveStats| (s.iterations, s.evaluations, s.converged, s.costs.map(f64::to_bits));
        assert_eq!(verdict(&cut_stats), verdict(&whole_stats));
        // Rejected trials happened and were cut short.
        assert!(
            cut_emitted < whole_emitted,
            "{cut_emitted} frames emitted, {whole_emitted} whole"
        );
        assert!(
            cut[0][0] > 0.9,
            "the solve reached the valley's floor: {:?}",
            &cut[0][..2]
        );
    }
}
