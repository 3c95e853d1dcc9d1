//! Scripted demonstrations: a grasp style per category, turned into a whole motion. The
//! hand approaches from its initial pose through a pre-grasp, closes on the style's
//! contacts at the end of the first stage, then moves rigidly with the part it holds.

use cams_core::hand::{Finger, Hand, HandParams, Preset};
use cams_core::object::{ArticulatedObject, Category, ObjectState};
use cams_core::plan::{CamsPlan, ContactTarget, FingerEmbedding, FingerState, StagePlan};
use cams_core::request::hand_orientation;
use cams_core::sequence::ride_with;
use cams_optim::{
    ContactPatch, ExtractSettings, FingerTarget, LmSettings, PartSurface, Silent, Stage1, Stage1Weights, SynthInput,
    SynthSettings, Vars, extract_plan_with, levenberg_marquardt, params_from_vars, synthesize, vars_from_params,
    vars_from_pose,
};
use glam::DVec3;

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

use Finger::{Index, Middle, Ring, Thumb};

const LAPTOP: &[GraspStyle] = &[GraspStyle {
    name: "fingertips under the front edge",
    ride_part: 1,
    contacts: &[
        contact(Index, 1, [0.45, 0.15, 0.99], [0.0, -0.6, 1.0]),
        contact(Middle, 1, [0.52, 0.15, 0.99], [0.0, -0.6, 1.0]),
    ],
    fingers_dir: [0.0, 0.0, -1.0],
    palm_dir: [0.0, -1.0, 0.0],
}];

const BUCKET: &[GraspStyle] = &[GraspStyle {
    name: "hook on the handle's middle",
    ride_part: 1,
    contacts: &[
        contact(Index, 1, [0.47, 0.5, 0.5], [0.0, -1.0, 0.0]),
        contact(Middle, 1, [0.53, 0.5, 0.5], [0.0, -1.0, 0.0]),
    ],
    fingers_dir: [0.0, 0.0, -1.0],
    palm_dir: [0.0, -1.0, 0.0],
}];

/// Scissors lie flat with the upper half's loop toward +z and the lower's toward -z;
/// opening swings the upper loop further toward +z.
const SCISSORS: &[GraspStyle] = &[GraspStyle {
    name: "thumb and index through the loops",
    ride_part: 0,
    contacts: &[
        contact(Thumb, 1, [0.1, 0.5, 0.85], [0.0, 0.0, -1.0]),
        contact(Index, 0, [0.1, 0.5, 0.15], [0.0, 0.0, 1.0]),
    ],
    fingers_dir: [-1.0, 0.0, 0.0],
    palm_dir: [0.0, -1.0, 0.0],
}];

/// Pliers lie flat like scissors (upper handle toward +z); thumb and index pinch the
/// upper handle and middle and ring the lower one, so the hand can both spread and
/// squeeze them.
const PLIERS: &[GraspStyle] = &[GraspStyle {
    name: "each handle pinched from both sides",
    ride_part: 0,
    contacts: &[
        contact(Thumb, 1, [0.1, 0.5, 1.0], [0.0, 0.0, 1.0]),
        contact(Index, 1, [0.1, 0.5, 0.75], [0.0, 0.0, -1.0]),
        contact(Middle, 0, [0.1, 0.5, 0.25], [0.0, 0.0, 1.0]),
        contact(Ring, 0, [0.1, 0.5, 0.0], [0.0, 0.0, -1.0]),
    ],
    fingers_dir: [0.0, 0.0, -1.0],
    palm_dir: [-1.0, 0.0, 0.0],
}];

/// The handle sticks out toward -x; its outer side faces away from the body (-x), its
/// inner side toward it (+x). Thumb outside and fingers inside squeeze it, and friction
/// carries the kettle.
const KETTLE: &[GraspStyle] = &[GraspStyle {
    name: "fingers through the handle, thumb outside",
    ride_part: 0,
    contacts: &[
        contact(Thumb, 0, [0.0, 0.7, 0.5], [-1.0, 0.0, 0.0]),
        contact(Index, 0, [0.05, 0.72, 0.5], [1.0, 0.0, 0.0]),
        contact(Middle, 0, [0.05, 0.64, 0.5], [1.0, 0.0, 0.0]),
    ],
    fingers_dir: [1.0, 0.0, 0.0],
    palm_dir: [0.0, 0.0, -1.0],
}];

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
    #[error("style `{style}`: {source}")]
    Synth {
        /// The style.
        style: &'static str,
        /// Why.
        source: cams_optim::SynthError,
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

fn match_style(surfaces: &[PartSurface], style: &GraspStyle) -> Result<Vec<Matched>, DemoError> {
    style
        .contacts
        .iter()
        .map(|c| {
            let surface = &surfaces[c.part];
            let point = surface.npcs.part_from_npcs_point(DVec3::from_array(c.npcs));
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
    surfaces: &[PartSurface],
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
    levenberg_marquardt(&objective, &mut x, true, &LmSettings::default());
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
    let settings = SynthSettings {
        smoothing: vec![0.01, 0.01, 0.01],
        ..SynthSettings::default()
    };
    let out = synthesize(input, &settings, &mut Silent).map_err(|source| DemoError::Synth {
        style: style.name,
        source,
    })?;
    Ok(out.hand_params[1])
}

/// A demonstration of `style` on an object motion. The hand approaches through a
/// pre-grasp 4 cm back from the contacts with the fingers a little open, grasps at the
/// first stage's end and then moves with the style's ride part; that scripted motion's
/// plan (with fingers on other parts held at their own contacts) is then synthesized, so
/// the demonstration touches, does not penetrate and is smooth.
pub fn demonstrate(
    hand: &Hand,
    object: &ArticulatedObject,
    states: &[ObjectState],
    stage_end_frames: &[usize],
    initial_hand: &HandParams,
    style: &GraspStyle,
) -> Result<Demonstration, DemoError> {
    let frames = hand.anatomical_frames();
    let surfaces: Vec<PartSurface> = object.parts.iter().map(|p| PartSurface::new(&p.mesh)).collect();
    let contacts = match_style(&surfaces, style)?;
    let grasp_frame = stage_end_frames[0];
    let grasp = solve_grasp(hand, object, &surfaces, &states[grasp_frame], style, &contacts)?;
    let grasp_vars = vars_from_params(frames, &grasp);
    let start_vars = vars_from_params(frames, initial_hand);
    // The pre-grasp: back off along the mean contact normal, fingers opened a third.
    let poses_at_grasp = object.part_poses(&states[grasp_frame]);
    let normal = contacts
        .iter()
        .map(|c| poses_at_grasp[c.part].transform_vector(c.normal))
        .sum::<DVec3>()
        .normalize_or_zero();
    let mut pre = grasp_vars;
    for (i, v) in pre.iter_mut().enumerate() {
        if (3..6).contains(&i) {
            *v += normal[i - 3] * 0.04;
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
    let out = synthesize(input, &SynthSettings::default(), &mut Silent).map_err(|source| DemoError::Synth {
        style: style.name,
        source,
    })?;
    Ok(Demonstration {
        hand_params: out.hand_params,
        grasp_frame,
        plan,
    })
}
