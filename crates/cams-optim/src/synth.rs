//! The two-stage synthesizer: contact matching, stage 1 (fit the plan's finger
//! embeddings), stage 2 (contact and penetration, in rounds of rising smoothing).

use std::cell::Cell;
use std::sync::Arc;
use std::time::Instant;

use cams_core::hand::{Finger, Hand, HandParams, PosedHand};
use cams_core::object::{ArticulatedObject, ObjectError, ObjectState, Rigid, check_stage_ends, stage_of_frame};
use cams_core::plan::{CamsPlan, FingerState, PlanError};
use cams_core::so3;
use cams_geom::{MeshBvh, QueryScratch, Seed};
use glam::{DAffine3, DQuat, DVec3};

use crate::contact::{ContactPatch, HandRegions, PartSurface, PatchTrees};
use crate::objective::Term;
use crate::solver::{AdamSettings, LmSettings, LmWorkspace, SolveStats, adam, levenberg_marquardt_in};
use crate::terms::{
    FingerTarget, PlaneKind, PlaneTarget, Stage1, Stage1Weights, Stage2, Stage2Weights, direction_joints,
};
use crate::vars::{FIRST_DOF, Vars, WRIST, params_from_vars, vars_from_params};

/// How the stages are minimized.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Method {
    /// Levenberg-Marquardt on the block-banded normal equations, stopping on convergence.
    LevenbergMarquardt,
    /// The reference implementation's schedule: Adam, 2,000 steps at 0.05 for stage 1,
    /// 500 steps at 0.01 per stage-2 round.
    ReferenceAdam,
}

/// Everything the synthesizer can be told.
#[derive(Clone, Debug, PartialEq)]
pub struct SynthSettings {
    /// The minimizer.
    pub method: Method,
    /// Stage 1's weights.
    pub stage1: Stage1Weights,
    /// Stage 2's weights.
    pub stage2: Stage2Weights,
    /// Stage 2's rounds with Levenberg-Marquardt: the smoothing multiplier of each (targets
    /// are recomputed per round). A light round (1) seats the fingers and a heavy one
    /// (100) irons out what it added, but on its own that lets a grip go slack where the
    /// plan is off by a few millimetres (a kettle's handle: held-out Mov 0.92); a last
    /// light round (10) re-seats the fingers on their patches from the smooth motion.
    /// Three rounds of three steps kept every held-out mean of the earlier four rounds of
    /// four steps (1, 10, 500, 10) within 0.03 points of Pen % and 0.006 of Mov and Art, at
    /// 40 % less stage-2 time (the reference's six rounds, 1, 1, 10, 10, 500, 500, had given
    /// no better metrics than those four). The heavy round was 500 until a lighter one
    /// pushed a sunken hand out in fewer steps (see `round_steps`). [`Method::ReferenceAdam`]
    /// always runs the reference's six.
    pub smoothing: Vec<f64>,
    /// Levenberg-Marquardt steps of each stage-2 round, by position (a round without an
    /// entry takes `round_lm.max_iterations`). With the heavy round at 500, two steps in
    /// every round left a hand sunk 1 cm into the laptop's lid 2.2 mm deep (over the 2 mm
    /// allowed), so that round took three; at 100 two suffice (1.2 mm, as 500 with three),
    /// 6 steps instead of 7. Against 500 with 2, 3, 2, the held-out means over latent seeds
    /// 0-3 (the README's test sets) keep Pen % and Mov at or better (bucket Pen 0.0672 ->
    /// 0.0659, kettle 0.1131 -> 0.1122, kettle Mov 0.9673 -> 0.9685), Art the same or
    /// better but for the bucket's (0.9961 -> 0.9952; scissors 0.9934 -> 0.9964); 200
    /// leaves the sunken hand 1.98 mm deep, 300 2.03 mm.
    pub round_steps: Vec<usize>,
    /// Run stage 2 at all (`false`: the plan's fit only, "without contact optimization").
    pub contact_stage: bool,
    /// Levenberg-Marquardt settings of stage 1.
    pub lm: LmSettings,
    /// Levenberg-Marquardt settings of each stage-2 round (their step caps: see
    /// `round_steps`): a few steps suffice, since the next round recomputes the targets
    /// anyway (an ICP). They start more damped than
    /// stage 1 (1e-2): new targets make the first full Gauss-Newton step overshoot, and a
    /// rejected step costs a whole evaluation.
    pub round_lm: LmSettings,
    /// The contact patch's normal cone, radians (45 degrees).
    pub patch_angle_rad: f64,
    /// Falloff of contact weights with the offset along the normal, metres (2 mm).
    pub contact_falloff_m: f64,
    /// Relative weight of a contact's in-surface offset.
    pub contact_tangential: f64,
    /// Hand vertices outside a part but within this of it get a one-sided guard, metres.
    pub guard_m: f64,
    /// Keep the hand above the table: stage 2 guards the plane through the object's lowest
    /// point at frame 0 (the table `cams-eval` scores against) as it guards a part's
    /// surface, every hand vertex under it or within `guard_m` above it getting a
    /// one-sided target on it with the penetration term's weight. Without it a plan that
    /// reaches under the object took the hand through the table (the shipped scissors and
    /// pliers examples: 13-51 % of the hand's vertices, up to 12 cm deep).
    pub table: bool,
    /// Contact vertices per in-contact finger: this many of its distal segment's vertices,
    /// spread evenly over it (the first of their farthest-point order from the tip), each
    /// weighted by the share of the segment it stands for, so the term keeps its weight;
    /// `None`: every distal vertex. The open hand's distal segments have 137 vertices,
    /// about 3.4 times MANO's density; 34 of them (every vertex within 5.7 mm of one) keep
    /// every held-out mean over latent seeds 0-3 within 0.004 of all 137 (the kettle's Mov
    /// 0.965 vs 0.962) at a third less synthesis time. Unweighted, the kettle's grip goes
    /// slack (Mov 0.942). The reference mode uses the same samples (the same residuals).
    pub contact_samples: Option<usize>,
    /// Start stage 1 from the initial hand moved rigidly onto each frame's targets (see
    /// `aligned_start`), not from the initial hand on every frame: the same costs in half
    /// the steps or fewer. Levenberg-Marquardt only; the reference mode starts as the
    /// reference implementation does, from the initial hand.
    pub aligned_start: bool,
    /// Until where in the first stage (a share of it, clamped to 0..1) stage 1's targets
    /// are shifted toward the initial hand. A sampled plan's first targets are seldom
    /// where the initial hand is (the planner sees it only through its condition, a plan
    /// extracted from another motion not at all), and followed as they are, they pulled
    /// frame 1 onto the plan at once: the wrist's first step was 1.7 to 4.9 cm on the
    /// shipped examples. So each finger's targets are shifted by the initial hand's
    /// offset from the plan's start, the shift fading out (smoothstep) by this point: the
    /// plan's own approach is kept, only started where the hand is, and a plan that
    /// starts there is followed as it is. Where a plan's first frames wander back, the
    /// shifted targets would too (the wrist went back before it reached, by 2-26 mm in 19
    /// of the examples' first 20 samples). So over this share a tip's target never falls back along
    /// its way in (from the initial tip toward the plan's at this point) from the farthest
    /// it has come, and the finger's directions are weighed in as the shift fades (from 0:
    /// the plan's early directions, followed with the tips held, reshaped the hand and
    /// took the wrist back). Every target stays continuous while it lasts (one held whole
    /// and let go again jerked single finger joints by 5-9 degrees in a frame); one whose
    /// finger is no longer near goes at once within a stage, and over the handover where
    /// a stage ends (see `handover_blend`). 0: no shift. The
    /// reference mode uses the same targets (the same residuals), as it does those of
    /// `handover_blend` and `appear_blend`.
    pub start_blend: f64,
    /// The last share of a stage (clamped to 0..1) over which stage 1's targets blend
    /// (smoothstep) into the next stage's first ones: a plan's stages are predicted
    /// apart, and one's last targets are not quite where the next one's first are, so
    /// the hand jumped for a frame where the object starts to move (2 to 12 times its
    /// neighbouring steps, on every shipped example). Blending before the stage's end, not
    /// after it, sets the grip while the object is still: shifting the next stage's start
    /// instead held held-out laptops' fingers back from the lid as it began to open (Art
    /// 0.995 to 0.774). A finger near a part only from the next stage on takes that
    /// stage's first target over the same share, its weight rising from 0 to 1 (by the
    /// same smoothstep): appearing at once, it pulled the hand along by about 1 cm in a
    /// frame (6 to 7 times the neighbouring steps, two of the scissors example's first
    /// four samples). Likewise a finger no longer near a part at the next stage's start
    /// is let go over the share, its weight falling from 1 to 0: dropped at once where the
    /// stage ends, it left fingers held by another part's target too (the laptop's lid's
    /// after its base's) to jerk onto that one (fingertips sliding 6-7 mm and the hand
    /// turning 5-10 times its neighbouring steps in a frame). 0: no blend.
    pub handover_blend: f64,
    /// The share of a stage (clamped to 0..1) over which stage 1's target for a finger
    /// that comes near a part within the stage (its near flag turning on) is weighed in,
    /// from 0 to 1 (smoothstep): at once, it pulled the finger over in a frame (the
    /// kettle example's second sample's thumb, 7 times its neighbouring steps). 0: at once.
    pub appear_blend: f64,
}

impl Default for SynthSettings {
    fn default() -> Self {
        Self {
            method: Method::LevenbergMarquardt,
            stage1: Stage1Weights::default(),
            stage2: Stage2Weights::default(),
            smoothing: vec![1.0, 100.0, 10.0],
            round_steps: vec![2, 2, 2],
            contact_stage: true,
            lm: LmSettings::default(),
            round_lm: LmSettings {
                max_iterations: 3,
                relative_tolerance: 1e-2,
                initial_damping: 1e-2,
                split_uncoupled: true,
            },
            patch_angle_rad: 45f64.to_radians(),
            contact_falloff_m: 0.002,
            contact_tangential: 0.3,
            guard_m: 0.002,
            table: true,
            contact_samples: Some(34),
            aligned_start: true,
            start_blend: 0.65,
            handover_blend: 0.35,
            appear_blend: 0.15,
        }
    }
}

/// What the synthesizer works from.
#[derive(Clone, Copy, Debug)]
pub struct SynthInput<'a> {
    /// The hand (shape fixed).
    pub hand: &'a Hand,
    /// The object.
    pub object: &'a ArticulatedObject,
    /// The object's state on every frame: one more than the last stage's end frame.
    pub states: &'a [ObjectState],
    /// The frame at which each stage ends (increasing, the first above 0).
    pub stage_end_frames: &'a [usize],
    /// The hand on frame 0 (kept fixed), finite.
    pub initial_hand: &'a HandParams,
    /// The plan to realize.
    pub plan: &'a CamsPlan,
}

/// One stage's account.
#[derive(Clone, Debug, PartialEq)]
pub struct StageReport {
    /// Solver steps (over all rounds).
    pub iterations: usize,
    /// Objective evaluations.
    pub evaluations: usize,
    /// Rounds (stage 1: 1).
    pub rounds: usize,
    /// Wall time, seconds.
    pub seconds: f64,
    /// Of which recomputing targets (closest points, inside tests), seconds.
    pub target_seconds: f64,
    /// Of which factoring and solving the normal equations, seconds (zero for the
    /// reference mode).
    pub linear_seconds: f64,
    /// Cost per term at the end ([`Term::ALL`] order; terms the stage lacks are zero).
    pub costs: [f64; Term::COUNT],
    /// Whether every solve stopped by its convergence test. Stage 2's rounds are capped by
    /// design ([`SynthSettings::round_steps`]: the next round recomputes the targets), so
    /// there it is usually false and not a warning.
    pub converged: bool,
}

impl StageReport {
    fn add(&mut self, stats: &SolveStats) {
        self.iterations += stats.iterations;
        self.evaluations += stats.evaluations;
        self.rounds += 1;
        self.linear_seconds += stats.linear_seconds;
        self.costs = stats.costs;
        self.converged &= stats.converged;
    }

    fn new() -> Self {
        Self {
            iterations: 0,
            evaluations: 0,
            rounds: 0,
            seconds: 0.0,
            target_seconds: 0.0,
            linear_seconds: 0.0,
            costs: [0.0; Term::COUNT],
            converged: true,
        }
    }

    /// The final total cost.
    pub fn cost(&self) -> f64 {
        self.costs.iter().sum()
    }
}

/// The synthesized motion and how it was made.
#[derive(Clone, Debug)]
pub struct Synthesis {
    /// The hand on every frame.
    pub hand_params: Vec<HandParams>,
    /// Stage 1's motion, the plan's fit alone (equal to `hand_params` without stage 2):
    /// what "without contact optimization" scores.
    pub stage1_hand_params: Vec<HandParams>,
    /// Per frame, which fingers the plan puts in contact (and stage 2 pulled to a patch).
    pub contacts: Vec<[bool; 5]>,
    /// Stage 1.
    pub stage1: StageReport,
    /// Stage 2 (absent when switched off).
    pub stage2: Option<StageReport>,
}

/// Receives the synthesizer's warnings (it never prints).
pub trait Reporter {
    /// Something the user should know about; the synthesis goes on.
    fn warn(&mut self, message: &str);
}

/// A reporter that keeps nothing.
pub struct Silent;

impl Reporter for Silent {
    fn warn(&mut self, _message: &str) {}
}

/// Input the synthesizer cannot work with.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// The plan does not fit the task or the object.
    #[error("the plan does not fit: {0}")]
    Plan(PlanError),
    /// Frame counts disagree.
    #[error("the object has {states} frames but the stages end at frame {last}")]
    Frames {
        /// Object states given.
        states: usize,
        /// The last stage's end frame.
        last: usize,
    },
    /// The stage ends are not increasing from above 0.
    #[error("stages: {0}")]
    Stages(String),
    /// The object, or one of its states, is unusable.
    #[error("the object: {0}")]
    Object(ObjectError),
    /// The initial hand has a non-finite number.
    #[error("the initial hand is not finite")]
    InitialHand,
}

// By hand, not `#[from]`: that would also make the inner error the source, and reporters
// that print an error's chain would print its message twice.
impl From<PlanError> for SynthError {
    fn from(e: PlanError) -> Self {
        SynthError::Plan(e)
    }
}

impl From<ObjectError> for SynthError {
    fn from(e: ObjectError) -> Self {
        SynthError::Object(e)
    }
}

/// The matched contacts of a plan: per transition, part and finger.
pub struct MatchedContacts {
    /// `patches[transition][part][finger]`.
    pub patches: Vec<Vec<[Option<ContactPatch>; 5]>>,
}

impl MatchedContacts {
    /// Matches every contact target of `plan` to the parts' surfaces.
    pub fn new(plan: &CamsPlan, surfaces: &[PartSurface], max_angle: f64, reporter: &mut dyn Reporter) -> Self {
        let mut trees: Vec<PatchTrees> = surfaces.iter().map(|_| PatchTrees::default()).collect();
        let patches = plan
            .contacts
            .iter()
            .enumerate()
            .map(|(t, parts)| {
                parts
                    .iter()
                    .zip(surfaces)
                    .zip(&mut trees)
                    .enumerate()
                    .map(|(p, ((fingers, surface), trees))| {
                        std::array::from_fn(|fi| {
                            let c = fingers[fi]?;
                            let patch = ContactPatch::match_target_in(
                                surface,
                                c.point_in_part(&surface.npcs),
                                c.normal_in_part(&surface.npcs),
                                max_angle,
                                trees,
                            );
                            if patch.is_none() {
                                reporter.warn(&format!(
                                    "transition {t}: no surface of part {p} faces the {}'s predicted contact normal; \
                                     the contact is dropped",
                                    Finger::ALL[fi].name()
                                ));
                            }
                            patch
                        })
                    })
                    .collect()
            })
            .collect();
        Self { patches }
    }

    /// The patch a finger uses on a frame of `stage`: the stage's end contact, else its start's.
    fn for_stage(&self, stage: usize, part: usize, finger: usize) -> Option<&ContactPatch> {
        self.patches[stage][part][finger].as_ref().or_else(|| {
            stage
                .checked_sub(1)
                .and_then(|s| self.patches[s][part][finger].as_ref())
        })
    }
}

/// Prepared once per task: the part surfaces (shared by every plan of the task, see
/// [`Scene::for_plan`]), the parts' poses and the hand regions.
#[derive(Clone)]
pub struct Scene<'a> {
    input: SynthInput<'a>,
    surfaces: Arc<[PartSurface]>,
    /// The hand's finger segments (contact samples are drawn from the distal ones).
    regions: HandRegions,
    world_from_part: Vec<Vec<Rigid>>,
    /// The inverses, as matrices (the hot loops transform many points).
    part_from_world: Vec<Vec<DAffine3>>,
    /// Each part's world bounding box per frame.
    world_bounds: Vec<Vec<(DVec3, DVec3)>>,
    /// The table's height: the object's lowest point at frame 0 (world y).
    table_height: f64,
}

/// The reference implementation's stage-1 schedule.
const REFERENCE_STAGE1: AdamSettings = AdamSettings {
    steps: 2000,
    learning_rate: 0.05,
};

/// The reference implementation's schedule of one stage-2 round.
const REFERENCE_ROUND: AdamSettings = AdamSettings {
    steps: 500,
    learning_rate: 0.01,
};

/// Minimizes with the chosen method; frame 0 stays fixed. `workspace` holds the
/// Levenberg-Marquardt buffers (made on first use, kept for the next call).
fn minimize<O: crate::objective::Objective>(
    objective: &O,
    x: &mut [Vars],
    method: Method,
    lm: &LmSettings,
    reference: AdamSettings,
    workspace: &mut Option<LmWorkspace>,
) -> SolveStats {
    match method {
        Method::LevenbergMarquardt => {
            let workspace = workspace.get_or_insert_with(|| LmWorkspace::new(x.len()));
            levenberg_marquardt_in(objective, x, true, lm, workspace)
        }
        Method::ReferenceAdam => adam(objective, x, true, &reference),
    }
}

/// The reference implementation's stage-2 rounds.
const REFERENCE_SMOOTHING: [f64; 6] = [1.0, 1.0, 10.0, 10.0, 500.0, 500.0];

/// Contact vertices are first looked for within this of their patch, metres.
const CONTACT_SEARCH_M: f64 = 0.015;

impl<'a> Scene<'a> {
    /// Checks the input and prepares the parts.
    pub fn new(input: SynthInput<'a>) -> Result<Self, SynthError> {
        // Before the surfaces, which index the meshes' vertices.
        input.object.validate()?;
        let surfaces = input.object.parts.iter().map(|p| PartSurface::new(&p.mesh)).collect();
        Self::prepared(input, surfaces)
    }

    /// [`Scene::new`] with the parts' surfaces already prepared (one per part, in order,
    /// each [`PartSurface::new`] of that part's mesh), to share them with other work.
    ///
    /// # Panics
    /// If there is not one surface per part.
    pub fn with_surfaces(input: SynthInput<'a>, surfaces: Arc<[PartSurface]>) -> Result<Self, SynthError> {
        assert_eq!(surfaces.len(), input.object.parts.len(), "one surface per part");
        input.object.validate()?;
        Self::prepared(input, surfaces)
    }

    /// [`Scene::with_surfaces`] for a validated object.
    fn prepared(input: SynthInput<'a>, surfaces: Arc<[PartSurface]>) -> Result<Self, SynthError> {
        input
            .plan
            .check(input.stage_end_frames.len(), input.object.parts.len())?;
        let last = *input.stage_end_frames.last().unwrap_or(&0);
        if input.states.len() != last + 1 {
            return Err(SynthError::Frames {
                states: input.states.len(),
                last,
            });
        }
        check_stage_ends(input.stage_end_frames, input.states.len()).map_err(SynthError::Stages)?;
        input.object.check_states(input.states)?;
        if !input.initial_hand.is_finite() {
            return Err(SynthError::InitialHand);
        }
        let world_from_part: Vec<Vec<Rigid>> = input.states.iter().map(|s| input.object.part_poses(s)).collect();
        let part_from_world = world_from_part
            .iter()
            .map(|poses| {
                poses
                    .iter()
                    .map(|p| DAffine3::from_rotation_translation(p.rotation, p.translation).inverse())
                    .collect()
            })
            .collect();
        let world_bounds = world_from_part
            .iter()
            .map(|poses| {
                poses
                    .iter()
                    .zip(surfaces.iter())
                    .map(|(pose, surface)| {
                        let (lo, hi) = surface.bounds;
                        (0..8).fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(a, b), corner| {
                            let c = DVec3::new(
                                if corner & 1 == 0 { lo.x } else { hi.x },
                                if corner & 2 == 0 { lo.y } else { hi.y },
                                if corner & 4 == 0 { lo.z } else { hi.z },
                            );
                            let w = pose.transform_point(c);
                            (a.min(w), b.max(w))
                        })
                    })
                    .collect()
            })
            .collect();
        let table_height = input.object.lowest_point_y(&input.states[0]);
        Ok(Self {
            surfaces,
            regions: HandRegions::new(input.hand),
            world_from_part,
            part_from_world,
            world_bounds,
            table_height,
            input,
        })
    }

    /// The same task with another plan, sharing this scene's part surfaces (their BVHs
    /// are built once for all the plans of a task).
    pub fn for_plan<'b>(&self, plan: &'b CamsPlan) -> Result<Scene<'b>, SynthError>
    where
        'a: 'b,
    {
        plan.check(self.input.stage_end_frames.len(), self.input.object.parts.len())?;
        let mut scene: Scene<'b> = self.clone();
        scene.input.plan = plan;
        Ok(scene)
    }

    /// The prepared part surfaces.
    pub fn surfaces(&self) -> &[PartSurface] {
        &self.surfaces
    }

    fn num_frames(&self) -> usize {
        self.input.states.len()
    }

    /// Stage 1's targets: per frame, each near finger's tip and directions from the plan,
    /// relative to the matched contacts, blended between the stage's two ends; early in
    /// the first stage shifted to start at the initial hand, late in a stage blended into
    /// the next one's first, and weighed in where a finger comes near (see
    /// [`SynthSettings::start_blend`], [`SynthSettings::handover_blend`] and
    /// [`SynthSettings::appear_blend`]; the weights are [`FingerTarget`]'s).
    pub fn stage1_targets(&self, matched: &MatchedContacts, settings: &SynthSettings) -> Vec<Vec<FingerTarget>> {
        let plan = self.input.plan;
        let hand = self.input.hand;
        let ends = self.input.stage_end_frames;
        let initial = hand.pose(self.input.initial_hand);
        let tips = hand.model().tip_vertices();
        // Outside [0, 1] (or NaN) a blend would run past its stage, or mean nothing.
        let share = |x: f64| if x > 0.0 { x.min(1.0) } else { 0.0 };
        let (start_blend, handover) = (share(settings.start_blend), share(settings.handover_blend));
        let appear_share = share(settings.appear_blend);
        let smoothstep = |s: f64| s * s * (3.0 - 2.0 * s);
        // A finger's target in its part's frame: (tip, unit directions).
        type Target = (DVec3, [DVec3; 4]);
        // The plan's target for part `p`, finger `fi` at (stage, t) from its `state` there,
        // whether near or not.
        let plan_target = |stage: usize, t: f64, p: usize, fi: usize, state: &FingerState| -> Option<Target> {
            let start = stage
                .checked_sub(1)
                .and_then(|s| matched.patches[s][p][fi].as_ref())
                .map(|c| (c.point, state.start));
            let end = matched.patches[stage][p][fi].as_ref().map(|c| (c.point, state.end));
            let weighted: Vec<(f64, DVec3, [DVec3; 4])> = match (start, end) {
                (Some(a), Some(b)) => vec![
                    (1.0 - t, a.0 + a.1.tip_offset, a.1.directions),
                    (t, b.0 + b.1.tip_offset, b.1.directions),
                ],
                (Some((c, e)), None) | (None, Some((c, e))) => vec![(1.0, c + e.tip_offset, e.directions)],
                (None, None) => return None,
            };
            let tip = weighted.iter().map(|(w, p, _)| *p * *w).sum();
            let directions = std::array::from_fn(|k| {
                let d: DVec3 = weighted.iter().map(|(w, _, d)| d[k] * *w).sum();
                d.normalize_or_zero()
            });
            Some((tip, directions))
        };
        // `target` moved by `weight` times the difference `to - from`, directions kept unit.
        let shift = |target: &mut Target, to: &Target, from: &Target, weight: f64| {
            target.0 += (to.0 - from.0) * weight;
            for k in 0..4 {
                target.1[k] = (target.1[k] + (to.1[k] - from.1[k]) * weight).normalize_or_zero();
            }
        };
        // The initial hand's tip and directions for finger `fi`, in part `p`'s frame.
        let initial_target = |p: usize, fi: usize| -> Target {
            let to_part = &self.part_from_world[0][p];
            let finger = Finger::ALL[fi];
            let tip = initial.vertex(tips[finger.index()] as usize);
            let directions = direction_joints(finger)
                .map(|j| to_part.transform_vector3(initial.joints()[j] - tip).normalize_or_zero());
            (to_part.transform_point3(tip), directions)
        };
        // Each stage's first and last samples, for the blends (sampled once).
        let firsts: Vec<_> = (0..ends.len()).map(|k| plan.sample(k, 0.0)).collect();
        let lasts: Vec<_> = (0..ends.len()).map(|k| plan.sample(k, 1.0)).collect();
        // Per part and finger over the start blend, the tip's way in: from the initial
        // hand's tip toward the plan's at the blend's end. A plan that wanders back over
        // its first frames would take the hand back with it; instead the tip's target
        // never falls back along the way from the farthest it has come, up to the way's
        // end (sideways it moves as the plan does, and where the blend ends the plan is at
        // the way's end: the target stays continuous), which leaves a plan that heads
        // straight in as it is.
        struct Way {
            start: DVec3,
            unit: DVec3,
            length: f64,
            farthest: f64,
        }
        let at_blend_end = (!ends.is_empty() && start_blend > 0.0).then(|| plan.sample(0, start_blend));
        let mut ways: Vec<[Option<Way>; 5]> = (0..self.surfaces.len())
            .map(|p| {
                std::array::from_fn(|fi| {
                    let sample = at_blend_end.as_ref()?;
                    let end = plan_target(0, start_blend, p, fi, &sample[p][fi])?.0;
                    let start = initial_target(p, fi).0;
                    Some(Way {
                        start,
                        unit: (end - start).try_normalize()?,
                        length: end.distance(start),
                        farthest: 0.0,
                    })
                })
            })
            .collect();
        // Per part and finger, the run of frames its targets have had without a break: a
        // target that appears within a stage (its near flag turning on) is weighed in over
        // `appear_blend`'s share of that stage, counted in frames so that a fade carries on
        // into the next stage; one that comes from the handover stays the next stage's
        // first target to the stage's end, weighed in by the handover.
        #[derive(Clone, Copy)]
        enum Run {
            /// From the plan's own targets since frame `first`, faded in over `frames`.
            Plan { first: usize, frames: f64 },
            /// The next stage's first target, over the handover.
            Handover,
        }
        let mut runs: Vec<[Option<Run>; 5]> = vec![[None; 5]; self.surfaces.len()];
        (0..self.num_frames())
            .map(|f| {
                let (stage, t) = stage_of_frame(ends, f);
                let sample = plan.sample(stage, t);
                let mut targets = Vec::new();
                let mut present = vec![[false; 5]; self.surfaces.len()];
                for (p, fingers) in sample.iter().enumerate() {
                    for (fi, state) in fingers.iter().enumerate() {
                        let handing_over = stage + 1 < ends.len() && t > 1.0 - handover;
                        let run = runs[p][fi];
                        let here = if state.near > 0.5 && !matches!(run, Some(Run::Handover)) {
                            plan_target(stage, t, p, fi, state)
                        } else {
                            None
                        };
                        let (target, tip_weight, direction_weight) = match here {
                            Some(mut target) => {
                                let mut direction_weight = 1.0;
                                if stage == 0 && t < start_blend {
                                    let at_start = plan_target(0, 0.0, p, fi, &firsts[0][p][fi]).unwrap_or(target);
                                    let keep = 1.0 - smoothstep(t / start_blend);
                                    shift(&mut target, &initial_target(p, fi), &at_start, keep);
                                    direction_weight = 1.0 - keep;
                                    if let Some(way) = &mut ways[p][fi] {
                                        let along = (target.0 - way.start).dot(way.unit);
                                        way.farthest = way.farthest.max(along.min(way.length));
                                        target.0 += (way.farthest - along).max(0.0) * way.unit;
                                    }
                                }
                                if handing_over
                                    && let (Some(next), Some(here)) = (
                                        plan_target(stage + 1, 0.0, p, fi, &firsts[stage + 1][p][fi]),
                                        plan_target(stage, 1.0, p, fi, &lasts[stage][p][fi]),
                                    )
                                {
                                    shift(&mut target, &next, &here, smoothstep((t - (1.0 - handover)) / handover));
                                }
                                let run = *runs[p][fi].get_or_insert(Run::Plan {
                                    first: f,
                                    // (From frame 0 a target is the initial hand's own.)
                                    frames: if f == 0 {
                                        0.0
                                    } else {
                                        appear_share * stage_frames(ends, stage) as f64
                                    },
                                });
                                let mut fade = match run {
                                    Run::Plan { first, frames } if ((f - first) as f64) < frames => {
                                        smoothstep((f - first) as f64 / frames)
                                    }
                                    _ => 1.0,
                                };
                                // A finger no longer near at the next stage's start is let go
                                // over the handover: where it is held by another target too
                                // (the next part's), dropping this one at once would jerk it
                                // from their compromise onto the other.
                                if handing_over && firsts[stage + 1][p][fi].near <= 0.5 {
                                    fade *= 1.0 - smoothstep((t - (1.0 - handover)) / handover);
                                }
                                (target, fade, direction_weight * fade)
                            }
                            // A finger near only from the next stage on takes that stage's
                            // first target over the handover, its weight rising from 0 to
                            // 1, instead of all at once where the stage starts (one whose
                            // own target goes within the handover goes: it pulls nothing).
                            None if handing_over && !matches!(run, Some(Run::Plan { .. })) => {
                                let first = &firsts[stage + 1][p][fi];
                                let next = (first.near > 0.5)
                                    .then(|| plan_target(stage + 1, 0.0, p, fi, first))
                                    .flatten();
                                let weight = smoothstep((t - (1.0 - handover)) / handover);
                                match next {
                                    Some(next) if weight > 0.0 => {
                                        runs[p][fi] = Some(Run::Handover);
                                        (next, weight, weight)
                                    }
                                    _ => continue,
                                }
                            }
                            None => continue,
                        };
                        present[p][fi] = true;
                        let pose = &self.world_from_part[f][p];
                        targets.push(FingerTarget {
                            finger: Finger::ALL[fi],
                            tip: pose.transform_point(target.0),
                            directions: target.1.map(|d| pose.transform_vector(d)),
                            tip_weight,
                            direction_weight,
                        });
                    }
                }
                for (runs, present) in runs.iter_mut().zip(&present) {
                    for (run, &here) in runs.iter_mut().zip(present) {
                        match run {
                            // A handover run ends with its stage: the finger's own target
                            // (the same, by then fully weighed) takes over.
                            Some(Run::Handover) if t >= 1.0 => *run = Some(Run::Plan { first: f, frames: 0.0 }),
                            _ if !here => *run = None,
                            _ => {}
                        }
                    }
                }
                targets
            })
            .collect()
    }

    /// Which fingers the plan puts in contact with which part on each frame, with the
    /// patch: sampled once per synthesis (every round's targets read it).
    fn contact_schedule<'m>(&self, matched: &'m MatchedContacts) -> ContactSchedule<'m> {
        (0..self.num_frames())
            .map(|f| {
                let (stage, t) = stage_of_frame(self.input.stage_end_frames, f);
                let sample = self.input.plan.sample(stage, t);
                let mut out = Vec::new();
                for (p, fingers) in sample.iter().enumerate() {
                    for (fi, state) in fingers.iter().enumerate() {
                        if state.contact > 0.5
                            && let Some(patch) = matched.for_stage(stage, p, fi)
                        {
                            out.push((p, fi, patch));
                        }
                    }
                }
                out
            })
            .collect()
    }

    /// Stage 2's targets at the current hand: contact vertices to their patches (the
    /// reference's falloff by the offset along the normal), and every hand vertex inside a
    /// part, or outside within the guard distance, to the part's surface (one-sided).
    pub fn stage2_targets(
        &self,
        matched: &MatchedContacts,
        x: &[Vars],
        settings: &SynthSettings,
    ) -> Vec<Vec<PlaneTarget>> {
        let samples = self.contact_samples(settings);
        let mut targets = Vec::new();
        self.stage2_targets_in(
            &self.contact_schedule(matched),
            &samples,
            x,
            settings,
            &mut Vec::new(),
            &mut targets,
        );
        targets
    }

    /// Each finger's contact vertices in index order (neighbours in it, for the batch's
    /// seeds): the first `settings.contact_samples` of its distal segment's farthest-point
    /// order, with the share of the segment each stands for.
    fn contact_samples(&self, settings: &SynthSettings) -> ContactSamples {
        std::array::from_fn(|fi| {
            let finger = Finger::ALL[fi];
            let all = self.regions.distal(finger).len();
            let n = settings.contact_samples.map_or(all, |n| n.max(1)).min(all);
            let mut ids = self.regions.distal_by_spread(self.input.hand, finger, n);
            ids.sort_unstable();
            (ids, all as f64 / n.max(1) as f64)
        })
    }

    /// [`Self::stage2_targets`] with the plan's contacts already sampled; `posed_hands` gets,
    /// per frame but the first, the hand posed at `x` (for [`Stage2::posed`]).
    fn stage2_targets_in(
        &self,
        schedule: &ContactSchedule<'_>,
        contact_vertices: &ContactSamples,
        x: &[Vars],
        settings: &SynthSettings,
        posed_hands: &mut Vec<Option<PosedHand<'a>>>,
        targets_by_frame: &mut Vec<Vec<PlaneTarget>>,
    ) {
        let hand = self.input.hand;
        let sqrt_contact = settings.stage2.contact.sqrt();
        let sqrt_penetration = settings.stage2.penetration.sqrt();
        let mut group_boxes = Vec::new();
        let mut scratch = QueryScratch::default();
        let mut found = Vec::new();
        let (mut local, mut hits, mut guard_ids) = (Vec::new(), Vec::new(), Vec::new());
        let mut skinned = vec![(usize::MAX, DVec3::ZERO); hand.num_vertices()];
        // Per part and finger, the patch its contact vertices were last searched on and
        // their seeds there.
        let mut contact_seeds: Vec<[PatchSeeds; 5]> = (0..self.surfaces.len())
            .map(|_| std::array::from_fn(|_| (None, Vec::new())))
            .collect();
        let mut part_targets: Vec<Vec<PlaneTarget>> = vec![Vec::new(); self.surfaces.len()];
        let mut near_cluster = vec![false; self.surfaces.len()];
        // Without skin groups the guard takes the whole hand as one cluster.
        let all_vertices: Vec<u32> = match hand.skin_groups() {
            Some(_) => Vec::new(),
            None => (0..hand.num_vertices() as u32).collect(),
        };
        // Each frame's hand is reposed in place where an earlier round left one (kilobytes
        // of joint frames neither built nor moved again); a kept hand is only read at the
        // very parameters it was posed at (see `Stage2::posed_at`).
        posed_hands.resize_with(self.num_frames(), || None);
        targets_by_frame.resize_with(self.num_frames(), Vec::new);
        for (f, targets) in targets_by_frame.iter_mut().enumerate() {
            targets.clear();
            if f == 0 {
                continue;
            }
            let params = params_from_vars(hand.anatomical_frames(), &x[f]);
            let posed: &PosedHand<'a> = match &mut posed_hands[f] {
                Some(posed) => {
                    posed.repose(&params);
                    posed
                }
                slot @ None => slot.insert(hand.pose(&params)),
            };
            // Most of the hand is nowhere near a part: skin a vertex only when a
            // contact finger owns it or its group's box meets a part. The cache is
            // shared by all frames, each entry stamped with the frame that skinned it
            // (clearing a whole hand's entries per frame cost more than the lookups).
            let mut vertex = |i: usize| {
                let (stamp, v) = &mut skinned[i];
                if *stamp != f {
                    *stamp = f;
                    *v = posed.vertex(i);
                }
                *v
            };
            for &(p, fi, patch) in &schedule[f] {
                let pose = &self.world_from_part[f][p];
                let to_part = self.part_from_world[f][p];
                let (distal, share) = &contact_vertices[fi];
                local.clear();
                local.extend(distal.iter().map(|&i| to_part.transform_point3(vertex(i as usize))));
                // Vertices far beyond the nearest one get no weight: search within a
                // cap first, and everywhere only when the whole finger is farther.
                // One batch per finger, in vertex order, each search starting from
                // the vertex's answer on the frame before (on the same patch), else
                // from the previous vertex's (the segment's vertices are neighbours
                // in that order; a Morton sort made searches 7 % dearer).
                found.clear();
                found.resize(distal.len(), None);
                let (on, seeds) = &mut contact_seeds[p][fi];
                if !on.as_ref().is_some_and(|on| Arc::ptr_eq(on, &patch.bvh)) {
                    *on = Some(Arc::clone(&patch.bvh));
                    seeds.clear();
                    seeds.resize(distal.len(), Seed::NONE);
                }
                patch
                    .bvh
                    .closest_points_tracked(&local, CONTACT_SEARCH_M, &mut scratch, seeds, &mut found);
                if found.iter().all(Option::is_none) {
                    patch
                        .bvh
                        .closest_points_in_order(&local, f64::INFINITY, &mut scratch, &mut found);
                }
                hits.clear();
                hits.extend(
                    distal
                        .iter()
                        .zip(&local)
                        .zip(&found)
                        .filter_map(|((&i, l), c)| c.map(|c| (i, c.point, c.normal, c.normal.dot(*l - c.point)))),
                );
                let d_min = hits.iter().map(|h| h.3).fold(f64::INFINITY, f64::min);
                for &(i, q, n, d) in &hits {
                    let z2 = ((d - d_min) / settings.contact_falloff_m).powi(2);
                    // exp(-z2) > 0.01 needs z2 < ln 100 = 4.60517...: beyond a hair
                    // more, the weight is surely below it (no exp needed).
                    if z2 > 4.6052 {
                        continue;
                    }
                    let w = (-z2).exp();
                    if w > 0.01 {
                        targets.push(PlaneTarget {
                            vertex: i,
                            point: pose.transform_point(q),
                            normal: pose.transform_vector(n),
                            sqrt_weight: sqrt_contact * (w * share).sqrt(),
                            kind: PlaneKind::Contact {
                                tangential: settings.contact_tangential,
                            },
                        });
                    }
                }
            }
            if let Some(groups) = hand.skin_groups() {
                posed.group_boxes(groups, &mut group_boxes);
            }
            // Each part's guarded world box and the vertex groups that meet it; one pass
            // over the hand for all parts.
            let boxes: Vec<(DVec3, DVec3)> = self.world_bounds[f]
                .iter()
                .map(|(lo, hi)| (*lo - settings.guard_m, *hi + settings.guard_m))
                .collect();
            let near: Vec<Vec<bool>> = boxes
                .iter()
                .map(|(lo, hi)| {
                    group_boxes
                        .iter()
                        .map(|(a, b)| a.cmple(*hi).all() && b.cmpge(*lo).all())
                        .collect()
                })
                .collect();
            part_targets.iter_mut().for_each(Vec::clear);
            // `near_part[p]`: whether the `members` may be near part `p` by their
            // cluster. Each part's vertices are searched as one batch in member order
            // (neighbours on the hand), each search starting from the previous one's
            // answer; the answers are those of single searches.
            let mut guard = |members: &[u32], near_part: &[bool]| {
                for (p, surface) in self.surfaces.iter().enumerate() {
                    if !near_part[p] {
                        continue;
                    }
                    // The cluster's box, then the vertex's own world box.
                    let (lo, hi) = boxes[p];
                    guard_ids.clear();
                    local.clear();
                    for &i in members {
                        let v = vertex(i as usize);
                        if !(v.cmpge(lo).all() && v.cmple(hi).all()) {
                            continue;
                        }
                        let l = self.part_from_world[f][p].transform_point3(v);
                        if surface.near_bounds(l, settings.guard_m) {
                            guard_ids.push(i);
                            local.push(l);
                        }
                    }
                    if guard_ids.is_empty() {
                        continue;
                    }
                    found.clear();
                    found.resize(local.len(), None);
                    surface
                        .bvh
                        .closest_points_in_order(&local, settings.guard_m, &mut scratch, &mut found);
                    for ((&i, &l), near) in guard_ids.iter().zip(&local).zip(&found) {
                        // Near the surface (inside or out) the nearest point is the
                        // target; farther in, only a vertex inside needs one.
                        let hit = near.or_else(|| {
                            if surface.bvh.contains_point(l) {
                                surface.bvh.closest_point(l)
                            } else {
                                None
                            }
                        });
                        if let Some(c) = hit {
                            let pose = &self.world_from_part[f][p];
                            part_targets[p].push(PlaneTarget {
                                vertex: i,
                                point: pose.transform_point(c.point),
                                normal: pose.transform_vector(c.normal),
                                sqrt_weight: sqrt_penetration,
                                kind: PlaneKind::Penetration,
                            });
                        }
                    }
                }
            };
            match hand.skin_groups() {
                // Only the groups whose box meets some part's, in them only the
                // clusters whose box does (and whose sphere meets the part's own box
                // in its frame), then each part's targets back in vertex order.
                Some(groups) => {
                    for g in (0..groups.len()).filter(|&g| near.iter().any(|n| n[g])) {
                        for c in groups.clusters(g) {
                            let (a, b) = posed.cluster_box(groups, c);
                            for (p, surface) in self.surfaces.iter().enumerate() {
                                let (lo, hi) = boxes[p];
                                near_cluster[p] = near[p][g]
                                    && a.cmple(hi).all()
                                    && b.cmpge(lo).all()
                                    && box_may_reach(
                                        &self.part_from_world[f][p],
                                        (a, b),
                                        surface.bounds,
                                        settings.guard_m,
                                    );
                            }
                            if near_cluster.iter().any(|&n| n) {
                                guard(groups.cluster_members(c), &near_cluster);
                            }
                        }
                    }
                    for part in &mut part_targets {
                        part.sort_unstable_by_key(|t| t.vertex);
                    }
                }
                None => {
                    near_cluster.fill(true);
                    guard(&all_vertices, &near_cluster);
                }
            }
            for part in &part_targets {
                targets.extend_from_slice(part);
            }
            if settings.table && self.table_height.is_finite() {
                // Only the clusters whose box comes within the guard of the table.
                let level = self.table_height + settings.guard_m;
                let first = targets.len();
                let mut table = |members: &[u32]| {
                    for &i in members {
                        let v = vertex(i as usize);
                        if v.y < level {
                            targets.push(PlaneTarget {
                                vertex: i,
                                point: DVec3::new(v.x, self.table_height, v.z),
                                normal: DVec3::Y,
                                sqrt_weight: sqrt_penetration,
                                kind: PlaneKind::Penetration,
                            });
                        }
                    }
                };
                match hand.skin_groups() {
                    Some(groups) => {
                        for g in (0..groups.len()).filter(|&g| group_boxes[g].0.y < level) {
                            for c in groups.clusters(g) {
                                if posed.cluster_box(groups, c).0.y < level {
                                    table(groups.cluster_members(c));
                                }
                            }
                        }
                        targets[first..].sort_unstable_by_key(|t| t.vertex);
                    }
                    None => table(&all_vertices),
                }
            }
        }
    }
}

/// The patch a finger's contact vertices were last searched on, and their seeds there.
type PatchSeeds = (Option<Arc<MeshBvh>>, Vec<Seed>);

/// Per finger, its contact vertices and the share of its distal segment each stands for.
type ContactSamples = [(Vec<u32>, f64); 5];

/// Per frame, the (part, finger, patch) of every finger the plan puts in contact.
type ContactSchedule<'m> = Vec<Vec<(usize, usize, &'m ContactPatch)>>;

/// Frames in stage `stage` (from the last one's end frame to its own).
fn stage_frames(stage_end_frames: &[usize], stage: usize) -> usize {
    let start = stage.checked_sub(1).map_or(0, |s| stage_end_frames[s]);
    stage_end_frames[stage] - start
}

/// Whether some point of the world box `(lo, hi)` may lie within `margin` of the
/// part-frame box `bounds`: the box's bounding sphere, moved into the part's frame (rigid
/// motions keep it a sphere), meets the grown box. Tighter than world boxes where the part
/// is turned.
fn box_may_reach(part_from_world: &DAffine3, (lo, hi): (DVec3, DVec3), bounds: (DVec3, DVec3), margin: f64) -> bool {
    let centre = part_from_world.transform_point3(0.5 * (lo + hi));
    let gap = (bounds.0 - margin - centre)
        .max(centre - bounds.1 - margin)
        .max(DVec3::ZERO);
    gap.length_squared() <= 0.25 * (hi - lo).length_squared()
}

/// Synthesizes the motion a plan describes: stage 1, then (when enabled) stage 2. The
/// solver's buffers (about 18 kB a frame) stay with the thread for its next synthesis of
/// as many frames (see [`KEPT_WORKSPACE_FRAMES`]).
pub fn synthesize(
    input: SynthInput<'_>,
    settings: &SynthSettings,
    reporter: &mut dyn Reporter,
) -> Result<Synthesis, SynthError> {
    synthesize_in(&Scene::new(input)?, settings, reporter)
}

/// [`synthesize`] on a prepared scene (its plan): for several plans of one task, prepare
/// the scene once and give each plan [`Scene::for_plan`].
pub fn synthesize_in(
    scene: &Scene<'_>,
    settings: &SynthSettings,
    reporter: &mut dyn Reporter,
) -> Result<Synthesis, SynthError> {
    let matched = MatchedContacts::new(scene.input.plan, &scene.surfaces, settings.patch_angle_rad, reporter);
    let mut workspace = kept_workspace(scene.num_frames());
    let (stage1_params, stage1) = fit_plan_in(scene, &matched, settings, &mut workspace);
    if !stage1.converged {
        reporter.warn("stage 1 stopped at its iteration cap before converging");
    }
    let schedule = scene.contact_schedule(&matched);
    let contacts = (0..scene.num_frames())
        .map(|f| {
            let mut fingers = [false; 5];
            for &(_, fi, _) in &schedule[f] {
                fingers[fi] = f > 0;
            }
            fingers
        })
        .collect();
    if !settings.contact_stage {
        keep_workspace(workspace);
        return Ok(Synthesis {
            hand_params: stage1_params.clone(),
            stage1_hand_params: stage1_params,
            contacts,
            stage1,
            stage2: None,
        });
    }
    // Stage 2 reaching its round caps is its schedule (see `StageReport::converged`).
    let (hand_params, stage2) = contact_stage_in(scene, &schedule, &stage1_params, settings, &mut workspace);
    keep_workspace(workspace);
    Ok(Synthesis {
        hand_params,
        stage1_hand_params: stage1_params,
        contacts,
        stage1,
        stage2: Some(stage2),
    })
}

/// Syntheses of up to this many frames leave their solver buffers (about 18 kB a frame) to
/// the thread's next synthesis ([`synthesize`], [`synthesize_in`]); longer ones free them.
pub const KEPT_WORKSPACE_FRAMES: usize = 1024;

thread_local! {
    /// The last synthesis's solver workspace on this thread, for the next one of as many
    /// frames. Made anew for each, its 2 MB (at the bench's 120 frames) came back from
    /// the allocator as fresh pages to fault in: the bench took 735 page faults and 1.0
    /// ms of system time a synthesis, and takes 347 and 0.57 ms with it kept. A reused
    /// workspace gives the same bits, as stage 2 already reuses stage 1's.
    static WORKSPACE: Cell<Option<LmWorkspace>> = const { Cell::new(None) };
}

/// This thread's kept workspace, if it is for `frames` frames.
fn kept_workspace(frames: usize) -> Option<LmWorkspace> {
    WORKSPACE.take().filter(|w| w.frames() == frames)
}

/// Keeps a synthesis's workspace for the thread's next one (see [`KEPT_WORKSPACE_FRAMES`]).
fn keep_workspace(workspace: Option<LmWorkspace>) {
    if let Some(w) = workspace.filter(|w| w.frames() <= KEPT_WORKSPACE_FRAMES) {
        WORKSPACE.set(Some(w));
    }
}

/// Stage 1 alone: fits the plan's finger embeddings from the initial hand.
pub fn fit_plan(
    scene: &Scene<'_>,
    matched: &MatchedContacts,
    settings: &SynthSettings,
) -> (Vec<HandParams>, StageReport) {
    fit_plan_in(scene, matched, settings, &mut None)
}

/// [`fit_plan`] with a solver workspace to reuse (the contact stage takes it next: its
/// buffers are megabytes, allocated and faulted in once).
fn fit_plan_in(
    scene: &Scene<'_>,
    matched: &MatchedContacts,
    settings: &SynthSettings,
    workspace: &mut Option<LmWorkspace>,
) -> (Vec<HandParams>, StageReport) {
    let start = Instant::now();
    let hand = scene.input.hand;
    let objective = Stage1 {
        hand,
        targets: scene.stage1_targets(matched, settings),
        weights: settings.stage1,
    };
    let initial = vars_from_params(hand.anatomical_frames(), scene.input.initial_hand);
    let mut x = match settings.method {
        Method::LevenbergMarquardt if settings.aligned_start => aligned_start(hand, &initial, &objective.targets),
        // The reference implementation starts from the initial hand on every frame.
        _ => vec![initial; scene.num_frames()],
    };
    let stats = minimize(
        &objective,
        &mut x,
        settings.method,
        &settings.lm,
        REFERENCE_STAGE1,
        workspace,
    );
    let mut report = StageReport::new();
    report.add(&stats);
    report.seconds = start.elapsed().as_secs_f64();
    (to_params(hand, &x, scene.input.initial_hand), report)
}

/// Stage 1's starting motion for Levenberg-Marquardt: on every frame with targets, the
/// initial hand moved rigidly onto them (its tips, and the joints its directions aim at
/// placed along the target directions at the hand's own distances); in between, the
/// variables interpolated from the frames on either side, and after the last such frame
/// kept. The plan's motion is mostly the hand's as a whole, which the targets see through
/// rotations (the solve's nonlinearity): from this start, stage 1 takes 3 to 6 steps where
/// it took 5 to 16 from the initial hand on every frame, to the same costs.
fn aligned_start(hand: &Hand, initial: &Vars, targets: &[Vec<FingerTarget>]) -> Vec<Vars> {
    // Per finger, the initial hand's tip and the joints its directions aim at, with their
    // distances from the tip: the same on every frame.
    let posed = hand.pose(&params_from_vars(hand.anatomical_frames(), initial));
    let tips = hand.model().tip_vertices();
    let keypoints: [(DVec3, [(DVec3, f64); 4]); 5] = std::array::from_fn(|fi| {
        let finger = Finger::ALL[fi];
        let tip = posed.vertex(tips[fi] as usize);
        let joints = direction_joints(finger).map(|joint| {
            let p = posed.joints()[joint];
            (p, (p - tip).length())
        });
        (tip, joints)
    });
    let global = DVec3::from_slice(&initial[..WRIST]);
    let wrist = DVec3::from_slice(&initial[WRIST..FIRST_DOF]);
    let (mut from, mut to, mut weights) = (Vec::new(), Vec::new(), Vec::new());
    let mut out = vec![*initial; targets.len()];
    // The last fitted frame and its rotation, which is a weak prior for the next fit: it
    // settles a spin that the points leave open (one straight finger) as the smoothness
    // terms would.
    let (mut last_frame, mut last_rotation) = (0, DQuat::IDENTITY);
    for (f, targets) in targets.iter().enumerate().skip(1) {
        from.clear();
        to.clear();
        weights.clear();
        for t in targets {
            let (tip, joints) = &keypoints[t.finger.index()];
            from.push(*tip);
            to.push(t.tip);
            weights.push(t.tip_weight.max(0.0));
            for ((p, length), direction) in joints.iter().zip(t.directions) {
                from.push(*p);
                to.push(t.tip + direction * *length);
            }
            weights.resize(from.len(), t.direction_weight.max(0.0));
        }
        // The prior's strength from the points as the fit weighs them (targets fading in
        // count for less); none at all when every weight is zero.
        let total: f64 = weights.iter().sum();
        let fit = (total > 0.0)
            .then(|| {
                let mean = from.iter().zip(&weights).map(|(p, w)| *p * *w).sum::<DVec3>() / total;
                let spread: f64 = from
                    .iter()
                    .zip(&weights)
                    .map(|(p, w)| (*p - mean).length_squared() * w)
                    .sum();
                Rigid::fit_points(&from, &to, &weights, Some((last_rotation, 1e-2 * spread)))
            })
            .flatten();
        let Some(fit) = fit else {
            out[f] = out[last_frame];
            continue;
        };
        let previous = out[last_frame];
        let mut v = *initial;
        // Of the axis-angle vectors of the rotation, the one nearest the last frame's
        // (the smoothness terms compare the numbers, not the rotations).
        let g = so3::log(fit.rotation_matrix() * so3::exp(global));
        let wrapped = g - g.normalize_or_zero() * std::f64::consts::TAU;
        let last_g = DVec3::from_slice(&previous[..WRIST]);
        let g = if (wrapped - last_g).length() < (g - last_g).length() {
            wrapped
        } else {
            g
        };
        v[..WRIST].copy_from_slice(&g.to_array());
        v[WRIST..FIRST_DOF].copy_from_slice(&fit.transform_point(wrist).to_array());
        for (k, between) in out[last_frame + 1..f].iter_mut().enumerate() {
            let s = (k + 1) as f64 / (f - last_frame) as f64;
            *between = std::array::from_fn(|i| previous[i] + (v[i] - previous[i]) * s);
        }
        out[f] = v;
        (last_frame, last_rotation) = (f, fit.rotation);
    }
    for f in last_frame + 1..out.len() {
        out[f] = out[last_frame];
    }
    out
}

/// Stage 2 alone: contact and penetration from a starting motion (normally stage 1's),
/// whose wrist path it stays near.
pub fn contact_stage(
    scene: &Scene<'_>,
    matched: &MatchedContacts,
    start_params: &[HandParams],
    settings: &SynthSettings,
) -> (Vec<HandParams>, StageReport) {
    contact_stage_in(
        scene,
        &scene.contact_schedule(matched),
        start_params,
        settings,
        &mut None,
    )
}

/// [`contact_stage`] with a solver workspace to reuse (kept across its rounds).
fn contact_stage_in(
    scene: &Scene<'_>,
    schedule: &ContactSchedule<'_>,
    start_params: &[HandParams],
    settings: &SynthSettings,
    workspace: &mut Option<LmWorkspace>,
) -> (Vec<HandParams>, StageReport) {
    let clock = Instant::now();
    let hand = scene.input.hand;
    let frames = hand.anatomical_frames();
    let mut x: Vec<Vars> = start_params.iter().map(|p| vars_from_params(frames, p)).collect();
    let mut objective = Stage2 {
        hand,
        targets: Vec::new(),
        reference: x.clone(),
        weights: settings.stage2,
        smooth: 1.0,
        posed: Vec::new(),
    };
    let mut report = StageReport::new();
    let rounds: &[f64] = match settings.method {
        Method::LevenbergMarquardt => &settings.smoothing,
        Method::ReferenceAdam => &REFERENCE_SMOOTHING,
    };
    let samples = scene.contact_samples(settings);
    // Where the targets were last found: a round that rejected every step leaves the
    // motion as it was, and its targets with it.
    let mut targets_at: Option<Vec<Vars>> = None;
    for (round, &smooth) in rounds.iter().enumerate() {
        let round_lm = LmSettings {
            max_iterations: settings
                .round_steps
                .get(round)
                .copied()
                .unwrap_or(settings.round_lm.max_iterations),
            ..settings.round_lm
        };
        if !targets_at.as_ref().is_some_and(|at| same_bits(at, &x)) {
            let targets_clock = Instant::now();
            scene.stage2_targets_in(
                schedule,
                &samples,
                &x,
                settings,
                &mut objective.posed,
                &mut objective.targets,
            );
            report.target_seconds += targets_clock.elapsed().as_secs_f64();
            targets_at = Some(x.clone());
        }
        objective.smooth = smooth;
        let stats = minimize(
            &objective,
            &mut x,
            settings.method,
            &round_lm,
            REFERENCE_ROUND,
            workspace,
        );
        report.add(&stats);
    }
    report.seconds = clock.elapsed().as_secs_f64();
    (to_params(hand, &x, &start_params[0]), report)
}

/// Whether two motions' variables are the same to the bit.
fn same_bits(a: &[Vars], b: &[Vars]) -> bool {
    a.len() == b.len()
        && a.iter()
            .zip(b)
            .all(|(u, v)| u.iter().zip(v).all(|(p, q)| p.to_bits() == q.to_bits()))
}

/// MANO parameters of every frame; frame 0 is the given hand exactly (the variables drop
/// any twist it has).
fn to_params(hand: &Hand, x: &[Vars], first: &HandParams) -> Vec<HandParams> {
    let mut out: Vec<HandParams> = x
        .iter()
        .map(|v| params_from_vars(hand.anatomical_frames(), v))
        .collect();
    out[0] = *first;
    out
}

#[cfg(test)]
mod tests {
    use glam::{DQuat, DVec3};

    use super::*;

    /// A small xorshift generator: the test's boxes and points, reproducible.
    struct Rng(u64);

    impl Rng {
        fn unit(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            (self.0 >> 11) as f64 / (1u64 << 53) as f64
        }

        fn vec(&mut self, scale: f64) -> DVec3 {
            DVec3::new(self.unit() - 0.5, self.unit() - 0.5, self.unit() - 0.5) * scale
        }
    }

    #[test]
    fn a_box_that_reaches_the_grown_part_box_is_never_culled() {
        let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
        let bounds = (DVec3::new(-0.15, -0.005, -0.1), DVec3::new(0.15, 0.005, 0.1));
        let margin = 0.005;
        let (mut reaching, mut culled) = (0, 0);
        for _ in 0..2000 {
            let rotation = DQuat::from_scaled_axis(rng.vec(4.0));
            let part_from_world = DAffine3::from_rotation_translation(rotation, rng.vec(0.1));
            let lo = rng.vec(0.4);
            let hi = lo + (rng.vec(0.04) + DVec3::splat(0.02)).abs();
            let may = box_may_reach(&part_from_world, (lo, hi), bounds, margin);
            // Points of the box (corners included) within the margin of the part's box.
            let reaches = (0..400).any(|k| {
                let t = if k < 8 {
                    DVec3::new((k & 1) as f64, ((k >> 1) & 1) as f64, ((k >> 2) & 1) as f64)
                } else {
                    DVec3::new(rng.unit(), rng.unit(), rng.unit())
                };
                let local = part_from_world.transform_point3(lo + t * (hi - lo));
                let gap = (bounds.0 - local).max(local - bounds.1).max(DVec3::ZERO);
                gap.length() <= margin
            });
            assert!(may || !reaches, "a reaching box {lo:?}..{hi:?} was culled");
            reaching += usize::from(reaches);
            culled += usize::from(!may);
        }
        // Both kinds occur, so the test sees the bound's two sides.
        assert!(reaching > 50 && culled > 500, "{reaching} reaching, {culled} culled");
    }
}
