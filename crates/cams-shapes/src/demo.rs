//! Scripted demonstrations: a grasp style per category, turned into a whole motion. The
//! hand approaches from its initial pose through a pre-grasp, closes on the style's
//! contacts at the end of the first stage, then moves rigidly with the part it holds.

use std::sync::Arc;

use cams_core::hand::{Finger, Hand, HandParams, Preset};
use cams_core::object::{ArticulatedObject, Category, DefaultGoal, GoalSequence, ObjectState, ObjectTrajectory, Rigid};
use cams_core::plan::{CamsPlan, ContactTarget, FingerEmbedding, FingerState, StagePlan};
use cams_core::request::default_initial_hand;
use cams_core::request::hand_orientation;
use cams_core::sequence::ride_with;
use cams_eval::{EvalConfig, Evaluator, Report};
use cams_optim::{
    BuildQuality, ContactPatch, ExtractSettings, FingerTarget, LmSettings, PartSurface, Scene, Silent, Stage1,
    Stage1Weights, SynthInput, SynthSettings, Vars, extract_plan_with, levenberg_marquardt, params_from_vars,
    synthesize_in, vars_from_params, vars_from_pose,
};
use glam::{DQuat, DVec3};

use crate::rng::Rng;

/// Where one finger goes in a grasp style: a point in the part's NPCS and the outward
/// surface normal expected there (part frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingerContact {
    /// The finger.
    pub finger: Finger,
    /// The part it touches.
    pub part: usize,
    /// NPCS point.
    pub npcs: [f64; 3],
    /// Outward normal, part frame (need not be unit).
    pub normal: [f64; 3],
}

/// A way people grasp a category's part, in the part's canonical frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GraspStyle {
    /// Short name.
    pub name: &'static str,
    /// The part the hand moves with once it holds the object (fingers on other parts
    /// follow their own contacts).
    pub ride_part: usize,
    /// The fingers in contact.
    pub contacts: &'static [FingerContact],
    /// The direction the fingers point, part frame.
    pub fingers_dir: [f64; 3],
    /// The direction the palm faces, part frame.
    pub palm_dir: [f64; 3],
}

const fn contact(finger: Finger, part: usize, npcs: [f64; 3], normal: [f64; 3]) -> FingerContact {
    FingerContact {
        finger,
        part,
        npcs,
        normal,
    }
}

use Finger::{Index, Little, Middle, Ring, Thumb};

const LAPTOP: &[GraspStyle] = &[
    GraspStyle {
        name: "fingertips under the front edge",
        ride_part: 1,
        contacts: &[
            contact(Index, 1, [0.45, 0.15, 0.99], [0.0, -0.6, 1.0]),
            contact(Middle, 1, [0.52, 0.15, 0.99], [0.0, -0.6, 1.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [0.0, -1.0, 0.0],
    },
    GraspStyle {
        name: "thumb under the front edge, index on top",
        ride_part: 1,
        contacts: &[
            contact(Thumb, 1, [0.5, 0.15, 0.99], [0.0, -0.6, 1.0]),
            contact(Index, 1, [0.5, 1.0, 0.93], [0.0, 1.0, 0.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [0.0, -1.0, 0.0],
    },
    GraspStyle {
        name: "pinch at a front corner",
        ride_part: 1,
        contacts: &[
            contact(Thumb, 1, [0.88, 0.15, 0.99], [0.0, -0.6, 1.0]),
            contact(Index, 1, [0.88, 1.0, 0.93], [0.0, 1.0, 0.0]),
            contact(Middle, 1, [0.8, 1.0, 0.92], [0.0, 1.0, 0.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [0.0, -1.0, 0.0],
    },
];

const BUCKET: &[GraspStyle] = &[
    GraspStyle {
        name: "hook on the handle's middle",
        ride_part: 1,
        contacts: &[
            contact(Index, 1, [0.47, 0.5, 0.5], [0.0, -1.0, 0.0]),
            contact(Middle, 1, [0.53, 0.5, 0.5], [0.0, -1.0, 0.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [0.0, -1.0, 0.0],
    },
    GraspStyle {
        name: "pinch on the handle's middle",
        ride_part: 1,
        contacts: &[
            contact(Thumb, 1, [0.5, 1.0, 0.5], [0.0, 1.0, 0.0]),
            contact(Index, 1, [0.5, 0.0, 0.5], [0.0, -1.0, 0.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [0.0, -1.0, 0.0],
    },
    GraspStyle {
        name: "four-finger hook",
        ride_part: 1,
        contacts: &[
            contact(Index, 1, [0.42, 0.5, 0.5], [0.0, -1.0, 0.0]),
            contact(Middle, 1, [0.48, 0.5, 0.5], [0.0, -1.0, 0.0]),
            contact(Ring, 1, [0.54, 0.5, 0.5], [0.0, -1.0, 0.0]),
            contact(Little, 1, [0.6, 0.5, 0.5], [0.0, -1.0, 0.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [0.0, -1.0, 0.0],
    },
];

/// Scissors lie flat with the upper half's loop toward +z and the lower's toward -z;
/// opening swings the upper loop further toward +z. Contacts sit on the inner walls of
/// the loops, looked up from near the holes' centres.
const SCISSORS: &[GraspStyle] = &[
    GraspStyle {
        name: "thumb and index through the loops",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 1, [0.1, 0.5, 0.65], [0.0, 0.0, -1.0]),
            contact(Index, 0, [0.1, 0.5, 0.35], [0.0, 0.0, 1.0]),
        ],
        fingers_dir: [0.0, 1.0, 0.0],
        palm_dir: [0.0, 0.0, -1.0],
    },
    GraspStyle {
        name: "thumb and middle through the loops",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 1, [0.1, 0.5, 0.65], [0.0, 0.0, -1.0]),
            contact(Middle, 0, [0.1, 0.5, 0.35], [0.0, 0.0, 1.0]),
        ],
        // Started edge-on (fingers along -z, palm toward -x), a hand kept above the table
        // seldom got its thumb into the upper loop (2 of 8 tries).
        fingers_dir: [-1.0, 0.0, 0.0],
        palm_dir: [0.0, 0.0, -1.0],
    },
    GraspStyle {
        name: "thumb in one loop, index and middle in the other",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 1, [0.1, 0.5, 0.65], [0.0, 0.0, -1.0]),
            contact(Index, 0, [0.08, 0.5, 0.35], [0.0, 0.0, 1.0]),
            contact(Middle, 0, [0.12, 0.5, 0.35], [0.0, 0.0, 1.0]),
        ],
        fingers_dir: [-1.0, 0.0, 0.0],
        palm_dir: [0.0, 0.0, -1.0],
    },
];

/// Pliers lie flat like scissors (upper handle toward +z); the fingers pinch each handle
/// from both sides, so the hand can both spread and squeeze them. The handles are a few
/// millimetres thick and lie on the table, so the fingers take them by the upper edges of
/// their sides (normals tilted up by about 27 degrees): at mid-height, with the hand
/// kept above the table, three in four demonstrations failed Art. Even so, a grasp often
/// closes on a handle with another finger than the style names (the demonstrations are
/// accepted by their physics, Pen, Mov and Art, not by which fingers touch).
const PLIERS: &[GraspStyle] = &[
    GraspStyle {
        name: "thumb and index on the upper handle, middle and ring on the lower",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 1, [0.1, 0.7, 1.0], [0.0, 0.5, 1.0]),
            contact(Index, 1, [0.1, 0.7, 0.75], [0.0, 0.5, -1.0]),
            contact(Middle, 0, [0.1, 0.7, 0.25], [0.0, 0.5, 1.0]),
            contact(Ring, 0, [0.1, 0.7, 0.0], [0.0, 0.5, -1.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [-1.0, 0.0, 0.0],
    },
    GraspStyle {
        name: "both handles pinched near the pivot",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 1, [0.25, 0.7, 1.0], [0.0, 0.5, 1.0]),
            contact(Index, 1, [0.25, 0.7, 0.75], [0.0, 0.5, -1.0]),
            contact(Middle, 0, [0.25, 0.7, 0.25], [0.0, 0.5, 1.0]),
            contact(Ring, 0, [0.25, 0.7, 0.0], [0.0, 0.5, -1.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [-1.0, 0.0, 0.0],
    },
    GraspStyle {
        name: "upper handle pinched at its end, lower one further in",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 1, [0.08, 0.7, 1.0], [0.0, 0.5, 1.0]),
            contact(Index, 1, [0.08, 0.7, 0.75], [0.0, 0.5, -1.0]),
            contact(Middle, 0, [0.2, 0.7, 0.25], [0.0, 0.5, 1.0]),
            contact(Ring, 0, [0.2, 0.7, 0.0], [0.0, 0.5, -1.0]),
        ],
        fingers_dir: [0.0, 0.0, -1.0],
        palm_dir: [-1.0, 0.0, 0.0],
    },
];

/// The handle sticks out toward -x; its outer side faces away from the body (-x), its
/// inner side toward it (+x). Fingers inside and the thumb outside squeeze it, and
/// friction carries the kettle.
const KETTLE: &[GraspStyle] = &[
    GraspStyle {
        name: "fingers through the handle, thumb outside",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 0, [0.0, 0.7, 0.5], [-1.0, 0.0, 0.0]),
            contact(Index, 0, [0.05, 0.72, 0.5], [1.0, 0.0, 0.0]),
            contact(Middle, 0, [0.05, 0.64, 0.5], [1.0, 0.0, 0.0]),
        ],
        fingers_dir: [1.0, 0.0, 0.0],
        palm_dir: [0.0, 0.0, -1.0],
    },
    GraspStyle {
        name: "pinch across the handle",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 0, [0.0, 0.7, 0.5], [-1.0, 0.0, 0.0]),
            contact(Index, 0, [0.05, 0.72, 0.5], [1.0, 0.0, 0.0]),
        ],
        fingers_dir: [1.0, 0.0, 0.0],
        palm_dir: [0.0, 1.0, 0.0],
    },
    GraspStyle {
        name: "three fingers through the handle, thumb outside",
        ride_part: 0,
        contacts: &[
            contact(Thumb, 0, [0.0, 0.66, 0.5], [-1.0, 0.0, 0.0]),
            contact(Index, 0, [0.05, 0.74, 0.5], [1.0, 0.0, 0.0]),
            contact(Middle, 0, [0.05, 0.66, 0.5], [1.0, 0.0, 0.0]),
            contact(Ring, 0, [0.05, 0.58, 0.5], [1.0, 0.0, 0.0]),
        ],
        fingers_dir: [0.0, 1.0, 0.0],
        palm_dir: [0.0, 0.0, -1.0],
    },
];

/// The grasp styles of a category.
pub fn grasp_styles(category: Category) -> &'static [GraspStyle] {
    match category {
        Category::Laptop => LAPTOP,
        Category::Bucket => BUCKET,
        Category::Scissors => SCISSORS,
        Category::Pliers => PLIERS,
        Category::Kettle => KETTLE,
    }
}

/// A scripted demonstration.
#[derive(Clone, Debug)]
pub struct Demonstration {
    /// The hand on every frame.
    pub hand_params: Vec<HandParams>,
    /// The frame at which the grasp closes (the first stage's end).
    pub grasp_frame: usize,
    /// The plan the motion was synthesized from.
    pub plan: CamsPlan,
    /// The object's part surfaces the motion was made on (one per part, in order), so
    /// that scoring it and extracting its plan build no BVH again.
    pub surfaces: Arc<[PartSurface]>,
}

/// A demonstration that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// A style's contact found no surface facing its normal.
    #[error("style `{style}`: no surface of part {part} faces the {finger}'s contact normal")]
    NoSurface {
        /// The style.
        style: &'static str,
        /// The part.
        part: usize,
        /// The finger.
        finger: &'static str,
    },
    /// The synthesizer refused the problem.
    #[error("style `{style}`: {reason}")]
    Synth {
        /// The style.
        style: &'static str,
        /// Why (in the message, not a source, so that a chain prints it once).
        reason: cams_optim::SynthError,
    },
}

/// A style's contact matched to the surface: part-frame point and normal.
#[derive(Clone, Copy)]
struct Matched {
    finger: Finger,
    part: usize,
    point: DVec3,
    normal: DVec3,
}

fn match_style(surfaces: &[PartSurface], style: &GraspStyle, jitter: &[DVec3]) -> Result<Vec<Matched>, DemoError> {
    style
        .contacts
        .iter()
        .enumerate()
        .map(|(k, c)| {
            let surface = &surfaces[c.part];
            let npcs = DVec3::from_array(c.npcs) + jitter.get(k).copied().unwrap_or(DVec3::ZERO);
            let point = surface.npcs.part_from_npcs_point(npcs);
            let patch = ContactPatch::match_target(surface, point, DVec3::from_array(c.normal), 45f64.to_radians())
                .ok_or(DemoError::NoSurface {
                    style: style.name,
                    part: c.part,
                    finger: c.finger.name(),
                })?;
            Ok(Matched {
                finger: c.finger,
                part: c.part,
                point: patch.point,
                normal: patch.normal,
            })
        })
        .collect()
}

/// A one-stage plan in which `contacts` hold throughout, with each finger's embedding
/// taken from `keypoints_world` (the hand on `state`).
fn holding_plan(
    object: &ArticulatedObject,
    state: &ObjectState,
    surfaces: &[PartSurface],
    contacts: &[Matched],
    keypoints_world: &[DVec3; cams_core::hand::NUM_KEYPOINTS],
) -> (Vec<[Option<ContactTarget>; 5]>, Vec<[FingerState; 5]>) {
    let num_parts = object.parts.len();
    let poses = object.part_poses(state);
    let mut targets = vec![[None; 5]; num_parts];
    let mut states = vec![[FingerState::default(); 5]; num_parts];
    for c in contacts {
        let to_part = poses[c.part].inverse();
        let keypoints = keypoints_world.map(|k| to_part.transform_point(k));
        targets[c.part][c.finger.index()] = Some(ContactTarget::from_part(&surfaces[c.part].npcs, c.point, c.normal));
        let embedding = FingerEmbedding::from_keypoints(c.finger, &keypoints, c.point);
        states[c.part][c.finger.index()] = FingerState {
            start: embedding,
            end: embedding,
            contact: 1.0,
            near: 1.0,
        };
    }
    (targets, states)
}

/// The hand at the grasp: fingertips on the style's contacts, no penetration.
fn solve_grasp(
    hand: &Hand,
    object: &ArticulatedObject,
    surfaces: &Arc<[PartSurface]>,
    state: &ObjectState,
    style: &GraspStyle,
    contacts: &[Matched],
) -> Result<HandParams, DemoError> {
    let frames = hand.anatomical_frames();
    let poses = object.part_poses(state);
    let ride = poses[style.ride_part];
    // A first guess: relaxed fingers, oriented by the style, tips centred on the contacts.
    let orient = hand_orientation(
        ride.transform_vector(DVec3::from_array(style.fingers_dir)),
        ride.transform_vector(DVec3::from_array(style.palm_dir)),
    );
    let pose = Preset::Relaxed.pose(orient, DVec3::ZERO);
    let keypoints = hand.pose(&frames.to_params(&pose)).keypoints();
    // Fingertips a little off their contacts along the normal; the synthesizer's stage 2
    // then settles the pads onto the surface.
    let tip_goal = |c: &Matched| poses[c.part].transform_point(c.point + c.normal * 0.008);
    let offset = contacts
        .iter()
        .map(|c| tip_goal(c) - keypoints[c.finger.tip_keypoint()])
        .sum::<DVec3>()
        / contacts.len() as f64;
    let mut guess = vars_from_pose(&pose);
    guess[3..6].copy_from_slice(&offset.to_array());
    let objective = Stage1 {
        hand,
        targets: vec![
            Vec::new(),
            contacts
                .iter()
                .map(|c| FingerTarget {
                    finger: c.finger,
                    tip: tip_goal(c),
                    directions: [DVec3::ZERO; 4],
                    tip_weight: 1.0,
                    direction_weight: 1.0,
                })
                .collect(),
        ],
        weights: Stage1Weights {
            tip: 50.0,
            direction: 0.0,
            pose_smoothness: 0.01,
            wrist_smoothness: 0.0,
        },
    };
    let mut x: Vec<Vars> = vec![guess, guess];
    levenberg_marquardt(&objective, &mut x, true, &exact_lm(LmSettings::default()));
    let tip_fit = params_from_vars(frames, &x[1]);
    // Stage 2 on a two-frame problem whose plan says "these fingers touch these patches".
    let (targets, fingers) = holding_plan(object, state, surfaces, contacts, &hand.pose(&tip_fit).keypoints());
    let plan = CamsPlan {
        num_parts: object.parts.len(),
        contacts: vec![targets],
        stages: vec![StagePlan {
            times: vec![0.0, 1.0],
            states: vec![fingers.clone(), fingers],
        }],
    };
    let states = [state.clone(), state.clone()];
    let input = SynthInput {
        hand,
        object,
        states: &states,
        stage_end_frames: &[1],
        initial_hand: &tip_fit,
        plan: &plan,
    };
    // A single frame is cheap: let every round converge.
    let settings = SynthSettings {
        smoothing: vec![0.01, 0.01, 0.01],
        round_lm: exact_lm(LmSettings {
            max_iterations: 20,
            relative_tolerance: 1e-4,
            ..LmSettings::default()
        }),
        ..demonstration_settings()
    };
    let out = Scene::with_surfaces(input, surfaces.clone())
        .and_then(|scene| synthesize_in(&scene, &settings, &mut Silent))
        .map_err(|reason| DemoError::Synth {
            style: style.name,
            reason,
        })?;
    Ok(out.hand_params[1])
}

/// `settings` with the full-width factorizations the shipped training data was made with
/// (to the bit; see [`LmSettings::split_uncoupled`]).
fn exact_lm(settings: LmSettings) -> LmSettings {
    LmSettings {
        split_uncoupled: false,
        ..settings
    }
}

/// The synthesizer settings that turn a scripted motion's plan into a demonstration. They
/// are fixed here rather than taken from [`SynthSettings::default`], so that tuning the
/// synthesizer leaves every dataset, and the planners trained on them, reproducible: a
/// `cams dataset` run gives the same files as the one the shipped weights were trained on.
fn demonstration_settings() -> SynthSettings {
    SynthSettings {
        smoothing: vec![1.0, 10.0, 500.0],
        round_steps: Vec::new(),
        lm: exact_lm(LmSettings::default()),
        round_lm: exact_lm(LmSettings {
            max_iterations: 4,
            relative_tolerance: 1e-2,
            initial_damping: 1e-3,
            ..LmSettings::default()
        }),
        contact_samples: None,
        aligned_start: false,
        start_blend: 0.0,
        handover_blend: 0.0,
        appear_blend: 0.0,
        // Demonstrations stay above the table, as synthesized motions do.
        table: true,
        ..SynthSettings::default()
    }
}

/// A demonstration of `style` on an object motion, its contacts moved by `jitter` (NPCS
/// offsets, one per contact of the style; missing entries are zero). The hand approaches through a
/// pre-grasp 4 cm back from the contacts (no lower than the table allows) with the fingers a little open, grasps at the
/// first stage's end and then moves with the style's ride part; that scripted motion's
/// plan (with fingers on other parts held at their own contacts) is then synthesized, so
/// the demonstration touches, does not penetrate and is smooth.
///
/// # Panics
/// If `stage_end_frames` is empty or its last end is not a frame of `states`.
pub fn demonstrate(
    hand: &Hand,
    object: &ArticulatedObject,
    states: &[ObjectState],
    stage_end_frames: &[usize],
    initial_hand: &HandParams,
    style: &GraspStyle,
    jitter: &[DVec3],
) -> Result<Demonstration, DemoError> {
    let frames = hand.anatomical_frames();
    // Prepared once: the grasp, the plan extraction, the synthesis and the scoring share
    // them (Balanced trees: the scoring asks the most).
    let surfaces: Arc<[PartSurface]> = object
        .parts
        .iter()
        .map(|p| PartSurface::with_quality(&p.mesh, BuildQuality::Balanced))
        .collect();
    let contacts = match_style(&surfaces, style, jitter)?;
    let grasp_frame = stage_end_frames[0];
    let grasp = solve_grasp(hand, object, &surfaces, &states[grasp_frame], style, &contacts)?;
    let grasp_vars = vars_from_params(frames, &grasp);
    let start_vars = vars_from_params(frames, initial_hand);
    // The pre-grasp: back off along the mean contact normal, fingers opened a third, but
    // no lower than the grasp's clearance above the table allows (a laptop's front edge
    // is taken from below: backing off along its normal took the scripted hand under the
    // table).
    let poses_at_grasp = object.part_poses(&states[grasp_frame]);
    let normal = contacts
        .iter()
        .map(|c| poses_at_grasp[c.part].transform_vector(c.normal))
        .sum::<DVec3>()
        .normalize_or_zero();
    let table = object.lowest_point_y(&states[0]);
    let lowest = hand
        .pose(&grasp)
        .vertices()
        .iter()
        .map(|v| v.y)
        .fold(f64::INFINITY, f64::min);
    let back_off = pre_grasp_offset(normal, lowest - table);
    let mut pre = grasp_vars;
    for (i, v) in pre.iter_mut().enumerate() {
        if (3..6).contains(&i) {
            *v += back_off[i - 3];
        } else if i >= 6 {
            *v *= 0.66;
        }
    }
    let ease = |s: f64| s * s * (3.0 - 2.0 * s);
    let lerp = |a: &Vars, b: &Vars, s: f64| -> Vars { std::array::from_fn(|i| a[i] + (b[i] - a[i]) * s) };
    let pre_frame = (grasp_frame as f64 * 0.65).round() as usize;
    let mut scripted = Vec::with_capacity(states.len());
    for f in 0..=grasp_frame {
        let v = if f <= pre_frame {
            lerp(&start_vars, &pre, ease(f as f64 / pre_frame.max(1) as f64))
        } else {
            lerp(
                &pre,
                &grasp_vars,
                ease((f - pre_frame) as f64 / (grasp_frame - pre_frame).max(1) as f64),
            )
        };
        scripted.push(if f == 0 {
            *initial_hand
        } else {
            params_from_vars(frames, &v)
        });
    }
    scripted[grasp_frame] = grasp;
    let part_from_world_at_grasp = poses_at_grasp[style.ride_part].inverse();
    for state in &states[grasp_frame + 1..] {
        scripted.push(ride_with(
            &grasp,
            &part_from_world_at_grasp,
            &object.part_poses(state)[style.ride_part],
        ));
    }
    let mut plan = extract_plan_with(
        hand,
        &surfaces,
        &scripted,
        object,
        states,
        stage_end_frames,
        &ExtractSettings::default(),
    );
    // Riding one part drags the fingers off the others: hold those at their grasp
    // contacts through the manipulation, as a person's would be.
    let (held_targets, held_states) = holding_plan(
        object,
        &states[grasp_frame],
        &surfaces,
        &contacts,
        &hand.pose(&grasp).keypoints(),
    );
    for c in contacts.iter().filter(|c| c.part != style.ride_part) {
        let (p, f) = (c.part, c.finger.index());
        for transition in &mut plan.contacts {
            transition[p][f] = held_targets[p][f];
        }
        for stage in plan.stages.iter_mut().skip(1) {
            for sample in &mut stage.states {
                sample[p][f] = held_states[p][f];
            }
        }
    }
    let input = SynthInput {
        hand,
        object,
        states,
        stage_end_frames,
        initial_hand,
        plan: &plan,
    };
    let out = Scene::with_surfaces(input, surfaces.clone())
        .and_then(|scene| synthesize_in(&scene, &demonstration_settings(), &mut Silent))
        .map_err(|reason| DemoError::Synth {
            style: style.name,
            reason,
        })?;
    Ok(Demonstration {
        hand_params: out.hand_params,
        grasp_frame,
        plan,
        surfaces,
    })
}

/// The wrist's offset from the grasp to the pre-grasp: 4 cm along the mean contact normal
/// `normal` (unit), but down by at most `clearance`, the grasped hand's height above the
/// table, metres (none when it is below).
fn pre_grasp_offset(normal: DVec3, clearance: f64) -> DVec3 {
    let mut offset = normal * 0.04;
    offset.y = offset.y.max(-clearance.max(0.0));
    offset
}

/// Frames per second of generated demonstrations.
pub const DEMO_FPS: f64 = 30.0;

/// A sampled demonstration task: an instance, its goals, an initial hand, a grasp style
/// and the jitter of its contacts. Everything follows from the two seeds.
#[derive(Clone, Debug)]
pub struct Task {
    /// The category.
    pub category: Category,
    /// The instance's seed (what the held-out split is drawn by).
    pub instance_seed: u64,
    /// The seed of everything else (goals, initial hand, style, jitter).
    pub variation_seed: u64,
    /// The instance.
    pub object: ArticulatedObject,
    /// Its goals.
    pub goals: GoalSequence,
    /// The sampled object motion at [`DEMO_FPS`].
    pub trajectory: ObjectTrajectory,
    /// The hand at frame 0.
    pub initial_hand: HandParams,
    /// Index into [`grasp_styles`].
    pub style: usize,
    /// NPCS offsets of the style's contacts.
    pub jitter: Vec<DVec3>,
}

/// Samples a task: the instance from `instance_seed`; from `variation_seed` the stage
/// durations (x0.8-1.25), the joint goal (85-100 % of the default) or the carried
/// object's offsets (x0.8-1.2), the initial hand (a relaxed or flat hand up to 5 cm and
/// 20 degrees off the default start), the style (uniform) and contact jitter (up to 0.03
/// of the part's NPCS box along the surface).
pub fn sample_task(hand: &Hand, category: Category, instance_seed: u64, variation_seed: u64) -> Task {
    let object = crate::generate(category, instance_seed, &crate::Overrides::default());
    let mut rng = Rng::new(variation_seed ^ 0x5EED_DE30_0000_0000);
    let start = object.rest_state(Rigid::IDENTITY);
    let mut goals = GoalSequence::category_default(category, start.clone());
    let limits = category.info().joint_limits;
    let joint_scale = rng.range(0.85, 1.0);
    let move_scale = rng.range(0.8, 1.2);
    let mut previous = start.clone();
    for (stage, info) in goals.stages.iter_mut().zip(category.info().stages) {
        stage.duration_secs = info.default_duration_secs * rng.range(0.8, 1.25);
        match info.default_goal {
            DefaultGoal::Stay => stage.end = previous.clone(),
            DefaultGoal::Joint(value) => {
                let [lo, hi] = limits.unwrap_or([value, value]);
                stage.end = previous.clone();
                if let Some(v) = stage.end.joint_values.first_mut() {
                    *v = (value * joint_scale).clamp(lo, hi);
                }
            }
            DefaultGoal::MoveRoot(offset) => {
                stage.end = previous.clone();
                stage.end.world_from_root.translation += DVec3::from_array(offset) * move_scale;
            }
        }
        previous = stage.end.clone();
    }
    let trajectory = ObjectTrajectory::new(&goals, DEMO_FPS).expect("sampled durations span many frames");
    let preset = if rng.chance(0.5) { Preset::Relaxed } else { Preset::Flat };
    let mut initial = default_initial_hand(&object, &start, hand.anatomical_frames(), preset);
    let yaw = rng.range(-20.0, 20.0).to_radians();
    let turn = DQuat::from_rotation_y(yaw);
    initial.set_joint(
        0,
        (turn * DQuat::from_scaled_axis(initial.global_orient())).to_scaled_axis(),
    );
    initial.wrist += DVec3::new(rng.range(-0.05, 0.05), rng.range(-0.02, 0.05), rng.range(-0.05, 0.05));
    let styles = grasp_styles(category);
    let style = (rng.next_u64() % styles.len() as u64) as usize;
    let jitter = styles[style]
        .contacts
        .iter()
        .map(|c| {
            // Along the surface only: no jitter on the normal's dominant axis.
            let n = DVec3::from_array(c.normal).abs();
            let keep = DVec3::new(
                f64::from(u8::from(n.x < n.max_element())),
                f64::from(u8::from(n.y < n.max_element())),
                f64::from(u8::from(n.z < n.max_element())),
            );
            DVec3::new(rng.range(-0.03, 0.03), rng.range(-0.03, 0.03), rng.range(-0.03, 0.03)) * keep
        })
        .collect();
    Task {
        category,
        instance_seed,
        variation_seed,
        object,
        goals,
        trajectory,
        initial_hand: initial,
        style,
        jitter,
    }
}

/// The demonstration of a sampled task.
pub fn demonstrate_task(hand: &Hand, task: &Task) -> Result<Demonstration, DemoError> {
    demonstrate(
        hand,
        &task.object,
        &task.trajectory.states,
        &task.trajectory.stage_end_frames,
        &task.initial_hand,
        &grasp_styles(task.category)[task.style],
        &task.jitter,
    )
}

/// The acceptance thresholds of a demonstration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Acceptance {
    /// Pen at most this, percent (0.5).
    pub max_penetration_percent: f64,
    /// Mov at least this (0.95).
    pub min_contact_movement: f64,
    /// Art at least this (0.95).
    pub min_articulation: f64,
    /// Hand vertices more than 5 mm under the table at most this, percent (0.5, as Pen).
    pub max_table_penetration_percent: f64,
}

impl Default for Acceptance {
    fn default() -> Self {
        Self {
            max_penetration_percent: 0.5,
            min_contact_movement: 0.95,
            min_articulation: 0.95,
            max_table_penetration_percent: 0.5,
        }
    }
}

/// A demonstration's score.
#[derive(Clone, Debug, PartialEq)]
pub struct Verdict {
    /// The paper's metrics.
    pub report: Report,
    /// Whether every frame's finger DOFs lie within their limits.
    pub within_limits: bool,
    /// Why it was rejected (`None`: accepted).
    pub rejection: Option<String>,
}

/// Scores a demonstration with the paper's metrics and the joint limits (on the parts'
/// BVHs it was made on).
pub fn score(hand: &Hand, task: &Task, demo: &Demonstration, acceptance: &Acceptance) -> Verdict {
    let vertices: Vec<Vec<DVec3>> = demo.hand_params.iter().map(|p| hand.pose(p).vertices()).collect();
    let bvhs: Vec<_> = demo.surfaces.iter().map(|s| &s.bvh).collect();
    let report = Evaluator::with_bvhs(&task.object, &bvhs).evaluate_vertices(
        &task.trajectory.states,
        task.trajectory.fps,
        &vertices,
        &EvalConfig::default(),
    );
    let frames = hand.anatomical_frames();
    let within_limits = demo
        .hand_params
        .iter()
        .all(|p| frames.to_anatomical(p).within_limits(1e-9));
    let mut reasons = Vec::new();
    if report.penetration_percent > acceptance.max_penetration_percent {
        reasons.push(format!("Pen {:.3} %", report.penetration_percent));
    }
    if report.contact_movement < acceptance.min_contact_movement {
        reasons.push(format!("Mov {:.3}", report.contact_movement));
    }
    if report.articulation < acceptance.min_articulation {
        reasons.push(format!("Art {:.3}", report.articulation));
    }
    if report.table_penetration_percent > acceptance.max_table_penetration_percent {
        reasons.push(format!("under the table {:.3} %", report.table_penetration_percent));
    }
    if !within_limits {
        reasons.push("a joint beyond its limit".to_string());
    }
    Verdict {
        report,
        within_limits,
        rejection: (!reasons.is_empty()).then(|| reasons.join(", ")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_pre_grasp_backs_off_along_the_normal_but_not_through_the_table() {
        // Taken from below and in front (a laptop's front edge), 1 cm above the table: the
        // back-off keeps its direction sideways and goes down only those 1 cm.
        let normal = DVec3::new(0.0, -0.6, 1.0).normalize();
        let offset = pre_grasp_offset(normal, 0.01);
        assert!((offset.y + 0.01).abs() < 1e-15, "{offset:?}");
        assert_eq!((offset.x, offset.z), ((normal * 0.04).x, (normal * 0.04).z));
        // High above the table (a bucket's handle, hooked from below) or backing off
        // upward: along the normal as it is.
        assert_eq!(pre_grasp_offset(DVec3::NEG_Y, 0.3), DVec3::NEG_Y * 0.04);
        assert_eq!(pre_grasp_offset(DVec3::Y, 0.0), DVec3::Y * 0.04);
        // A grasp already under the table goes no lower.
        assert_eq!(pre_grasp_offset(DVec3::NEG_Y, -0.002).y, 0.0);
    }
}
