//! The two stages' objectives (paper 4.3, settings from the reference implementation).

use cams_core::hand::{Finger, Hand, PosedHand, SparseJacobian};
use glam::DVec3;

use crate::objective::{Objective, PosedFrame, Sink, Term, difference_terms, unit_direction};
use crate::vars::{FIRST_DOF, NUM_VARS, Vars, WRIST, params_from_vars};

/// Where one finger should be on one frame (stage 1), world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingerTarget {
    /// The finger.
    pub finger: Finger,
    /// The tip's target position, metres.
    pub tip: DVec3,
    /// Target unit directions tip -> DIP, PIP, MCP, wrist.
    pub directions: [DVec3; 4],
    /// Scales the finger's tip cost (`0..=1`; below 0 counts as 0): 1 for a plan's own
    /// target, less for one being weighed in.
    pub tip_weight: f64,
    /// Scales the finger's direction costs likewise (also below 1 over the start blend,
    /// as the shift toward the initial hand fades).
    pub direction_weight: f64,
}

/// Stage 1's cost weights (the reference's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage1Weights {
    /// Squared tip error (50).
    pub tip: f64,
    /// Squared direction error (1).
    pub direction: f64,
    /// First differences of the joint rotations (0.05).
    pub pose_smoothness: f64,
    /// First differences of the wrist position (the reference: 1000; cams: 100, because at
    /// 30 fps the reference's weight makes the hand lag a moving lid by 1.5 cm).
    pub wrist_smoothness: f64,
}

impl Default for Stage1Weights {
    fn default() -> Self {
        Self {
            tip: 50.0,
            direction: 1.0,
            pose_smoothness: 0.05,
            wrist_smoothness: 100.0,
        }
    }
}

/// Stage 1: fit the fingers to the plan's embeddings.
pub struct Stage1<'a> {
    /// The hand.
    pub hand: &'a Hand,
    /// Per frame, the fingers that have targets (frame 0 is fixed and ignored).
    pub targets: Vec<Vec<FingerTarget>>,
    /// The weights.
    pub weights: Stage1Weights,
}

/// The three joints a finger's directions aim at, distal first, then the wrist (joint 0).
pub(crate) fn direction_joints(finger: Finger) -> [usize; 4] {
    let [mcp, pip, dip] = finger.joints();
    [dip, pip, mcp, 0]
}

impl Objective for Stage1<'_> {
    fn num_frames(&self) -> usize {
        self.targets.len()
    }

    fn residuals<S: Sink>(&self, x: &[Vars], sink: &mut S) {
        let tips = self.hand.model().tip_vertices();
        let (w_tip, w_dir) = (self.weights.tip.sqrt(), self.weights.direction.sqrt());
        let (mut j_tip, mut j_joint, mut scaled) = (
            SparseJacobian::default(),
            SparseJacobian::default(),
            SparseJacobian::default(),
        );
        let mut posed: Option<PosedFrame> = None;
        for (f, targets) in self.targets.iter().enumerate().skip(1) {
            if sink.settled() {
                return;
            }
            if targets.is_empty() {
                continue;
            }
            // One pose reposed frame after frame: kilobytes of joint frames not rebuilt.
            let frame = match &mut posed {
                Some(frame) => {
                    frame.repose(&x[f]);
                    frame
                }
                None => posed.insert(PosedFrame::new(self.hand, &x[f])),
            };
            for t in targets {
                // (A weight of 1 leaves the factors as they are, to the bit; below 0, or
                // NaN, counts as 0.)
                let (w_tip, w_dir) = (
                    w_tip * t.tip_weight.max(0.0).sqrt(),
                    w_dir * t.direction_weight.max(0.0).sqrt(),
                );
                let tip = frame.vertex(tips[t.finger.index()] as usize, &mut j_tip);
                scaled.clone_from(&j_tip);
                scaled.derivatives_mut().iter_mut().for_each(|d| *d *= w_tip);
                sink.point(Term::Tip, f, (tip - t.tip) * w_tip, &scaled, f64::INFINITY);
                for (joint, target) in direction_joints(t.finger).into_iter().zip(t.directions) {
                    let p = frame.joint(joint, &mut j_joint);
                    let u = unit_direction(p, &j_joint, tip, &j_tip, &mut scaled);
                    scaled.derivatives_mut().iter_mut().for_each(|d| *d *= w_dir);
                    sink.point(Term::Direction, f, (u - target) * w_dir, &scaled, f64::INFINITY);
                }
            }
        }
        let pose: Vars = std::array::from_fn(|v| {
            if (WRIST..FIRST_DOF).contains(&v) {
                0.0
            } else {
                self.weights.pose_smoothness.sqrt()
            }
        });
        let wrist: Vars = std::array::from_fn(|v| {
            if (WRIST..FIRST_DOF).contains(&v) {
                self.weights.wrist_smoothness.sqrt()
            } else {
                0.0
            }
        });
        difference_terms(Term::PoseSmoothness, 1, x, &pose, sink);
        difference_terms(Term::WristSmoothness, 1, x, &wrist, sink);
    }
}

/// What a plane target does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PlaneKind {
    /// Pull the vertex onto the target: full weight along the normal, `tangential` times
    /// that weight along the surface (so a finger does not slide off its patch).
    Contact {
        /// Relative weight of the in-surface offset.
        tangential: f64,
    },
    /// Keep the vertex on the outer side of the target's plane (one-sided).
    Penetration,
}

/// A hand vertex and a surface point with its outward normal, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlaneTarget {
    /// The hand vertex.
    pub vertex: u32,
    /// The surface point, metres.
    pub point: DVec3,
    /// The outward unit normal there.
    pub normal: DVec3,
    /// The square root of this target's weight (term weight times its falloff).
    pub sqrt_weight: f64,
    /// Contact or penetration.
    pub kind: PlaneKind,
}

/// Stage 2's cost weights (the reference's where it has one).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stage2Weights {
    /// Contact (80).
    pub contact: f64,
    /// Penetration (the reference folds it into contact's 80; cams keeps it separate).
    pub penetration: f64,
    /// Wrist near stage 1 (1).
    pub wrist_anchor: f64,
    /// Velocity (5, times the round's smoothing).
    pub velocity: f64,
    /// Acceleration (20, times the round's smoothing).
    pub acceleration: f64,
    /// The wrist's metres count as this many radians in the smoothness terms.
    pub wrist_per_metre: f64,
    /// Huber delta of a contact residual, metres.
    pub contact_huber_m: f64,
}

impl Default for Stage2Weights {
    fn default() -> Self {
        Self {
            contact: 80.0,
            penetration: 10000.0,
            wrist_anchor: 1.0,
            velocity: 5.0,
            acceleration: 20.0,
            wrist_per_metre: 10.0,
            contact_huber_m: 0.01,
        }
    }
}

/// Stage 2: contact, penetration, the wrist anchor and smoothness.
pub struct Stage2<'a> {
    /// The hand.
    pub hand: &'a Hand,
    /// Per frame, the plane targets (frame 0 is fixed and ignored).
    pub targets: Vec<Vec<PlaneTarget>>,
    /// Per frame, the motion stage 2 corrects (stage 1's): its wrist is the anchor, and
    /// the smoothness terms act on the correction `x - reference`, so the planned motion
    /// itself is not damped, only what stage 2 adds to it.
    pub reference: Vec<Vars>,
    /// The weights.
    pub weights: Stage2Weights,
    /// This round's smoothing multiplier.
    pub smooth: f64,
    /// Per frame, the hand posed where the targets were found (or nothing): an evaluation
    /// at the very same variables (a round's first) reads it instead of posing again.
    pub posed: Vec<Option<PosedHand<'a>>>,
}

impl<'a> Stage2<'a> {
    /// The hand at frame `f`'s variables `vars`: the kept pose where it was made at the
    /// same parameters (to the bit), else `fresh` posed now (in place when it holds a
    /// pose from an earlier frame).
    fn posed_at<'s>(&'s self, f: usize, vars: &Vars, fresh: &'s mut Option<PosedHand<'a>>) -> &'s PosedHand<'a> {
        let params = params_from_vars(self.hand.anatomical_frames(), vars);
        match self.posed.get(f).and_then(Option::as_ref) {
            Some(kept) if kept.params().to_array().map(f64::to_bits) == params.to_array().map(f64::to_bits) => kept,
            _ => match fresh {
                Some(posed) => {
                    posed.repose(&params);
                    posed
                }
                None => fresh.insert(self.hand.pose(&params)),
            },
        }
    }
}

impl Objective for Stage2<'_> {
    fn num_frames(&self) -> usize {
        self.targets.len()
    }

    fn residuals<S: Sink>(&self, x: &[Vars], sink: &mut S) {
        let w_anchor = self.weights.wrist_anchor.sqrt();
        let mut jac = SparseJacobian::default();
        let mut fresh = None;
        for (f, targets) in self.targets.iter().enumerate().skip(1) {
            if sink.settled() {
                return;
            }
            for axis in 0..3 {
                let mut jac = [0.0; NUM_VARS];
                jac[WRIST + axis] = w_anchor;
                let r = (x[f][WRIST + axis] - self.reference[f][WRIST + axis]) * w_anchor;
                sink.scalar(Term::WristAnchor, f, r, &jac);
            }
            if targets.is_empty() {
                continue;
            }
            let posed = self.posed_at(f, &x[f], &mut fresh);
            for t in targets {
                let n = t.normal;
                match t.kind {
                    PlaneKind::Contact { tangential } => {
                        let v = if sink.wants_derivatives() {
                            posed.vertex_and_anatomical_jacobian(t.vertex as usize, &mut jac)
                        } else {
                            // The same position, bit for bit, without its derivative.
                            jac.clear();
                            posed.vertex(t.vertex as usize)
                        };
                        let map = |d: DVec3| {
                            let along = n * n.dot(d);
                            (along + (d - along) * tangential) * t.sqrt_weight
                        };
                        jac.derivatives_mut().iter_mut().for_each(|d| *d = map(*d));
                        // The Huber delta is in metres of offset; the residual carries the weight.
                        let delta = self.weights.contact_huber_m * t.sqrt_weight;
                        sink.point(Term::Contact, f, map(v - t.point), &jac, delta);
                    }
                    PlaneKind::Penetration => {
                        // Most guarded vertices are outside: their derivative is not needed.
                        let s = n.dot(posed.vertex(t.vertex as usize) - t.point);
                        if s < 0.0 {
                            let mut row = [0.0; NUM_VARS];
                            if sink.wants_derivatives() {
                                posed.vertex_and_anatomical_jacobian(t.vertex as usize, &mut jac);
                                for (c, d) in jac.iter() {
                                    row[c] = n.dot(d) * t.sqrt_weight;
                                }
                            }
                            sink.scalar(Term::Penetration, f, s * t.sqrt_weight, &row);
                        }
                    }
                }
            }
        }
        let scale = |w: f64| -> Vars {
            std::array::from_fn(|v| {
                let unit = if (WRIST..FIRST_DOF).contains(&v) {
                    self.weights.wrist_per_metre
                } else {
                    1.0
                };
                (w * self.smooth).sqrt() * unit
            })
        };
        let correction: Vec<Vars> = x
            .iter()
            .zip(&self.reference)
            .map(|(a, b)| std::array::from_fn(|k| a[k] - b[k]))
            .collect();
        difference_terms(Term::Velocity, 1, &correction, &scale(self.weights.velocity), sink);
        difference_terms(
            Term::Acceleration,
            2,
            &correction,
            &scale(self.weights.acceleration),
            sink,
        );
    }
}
