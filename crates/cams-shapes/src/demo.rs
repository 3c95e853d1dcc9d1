//! Scripted demonstrations: a grasp style per category, turned into a whole motion. The
//! hand approaches from its initial pose through a pre-grasp, closes on the style's
//! contacts at the end of the first stage, then moves rigidly with the part it holds.

use cams_core::hand::{Finger, Hand, HandParams, Preset};
use cams_core::object::{ArticulatedObject, Category, ObjectState};
use cams_core::plan::{CamsPlan, ContactTarget, FingerEmbedding, FingerState, StagePlan};
use cams_core::request::hand_orientation;
use cams_core::sequence::ride_with;
use cams_optim::{
    ContactPatch, FingerTarget, LmSettings, PartSurface, Silent, Stage1, Stage1Weights, SynthInput, SynthSettings,
    Vars, levenberg_marquardt, params_from_vars, synthesize, vars_from_params, vars_from_pose,
};
use glam::DVec3;

/// Where one finger goes in a grasp style: a point in the part's NPCS and the outward
/// surface normal expected there (part frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FingerContact {
    /// The finger.
    pub finger: Finger,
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
    /// The part touched.
    pub part: usize,
    /// The fingers in contact.
    pub contacts: &'static [FingerContact],
    /// The direction the fingers point, part frame.
    pub fingers_dir: [f64; 3],
    /// The direction the palm faces, part frame.
    pub palm_dir: [f64; 3],
}

const fn contact(finger: Finger, npcs: [f64; 3], normal: [f64; 3]) -> FingerContact {
    FingerContact { finger, npcs, normal }
}

use Finger::{Index, Middle, Ring, Thumb};

const LAPTOP: &[GraspStyle] = &[GraspStyle {
    name: "fingertips under the front edge",
    part: 1,
    contacts: &[
        contact(Index, [0.45, 0.15, 0.99], [0.0, -0.6, 1.0]),
        contact(Middle, [0.52, 0.15, 0.99], [0.0, -0.6, 1.0]),
    ],
    fingers_dir: [0.0, 0.0, -1.0],
    palm_dir: [0.0, -1.0, 0.0],
}];

const BUCKET: &[GraspStyle] = &[GraspStyle {
    name: "hook on the handle's middle",
    part: 1,
    contacts: &[
        contact(Index, [0.47, 0.5, 0.5], [0.0, -1.0, 0.0]),
        contact(Middle, [0.53, 0.5, 0.5], [0.0, -1.0, 0.0]),
    ],
    fingers_dir: [0.0, 0.0, -1.0],
    palm_dir: [0.0, -1.0, 0.0],
}];

const HANDLES: &[GraspStyle] = &[GraspStyle {
    name: "pinch on the upper handle",
    part: 1,
    contacts: &[
        contact(Thumb, [0.1, 1.0, 0.5], [0.0, 1.0, 0.0]),
        contact(Index, [0.1, 0.0, 0.5], [0.0, -1.0, 0.0]),
    ],
    fingers_dir: [1.0, 0.0, 0.0],
    palm_dir: [0.0, 0.0, -1.0],
}];

const KETTLE: &[GraspStyle] = &[GraspStyle {
    name: "power grasp on the handle",
    part: 0,
    contacts: &[
        contact(Thumb, [0.05, 0.75, 0.5], [0.0, 1.0, 0.0]),
        contact(Index, [0.05, 0.7, 0.5], [-1.0, 0.0, 0.0]),
        contact(Middle, [0.05, 0.62, 0.5], [-1.0, 0.0, 0.0]),
        contact(Ring, [0.05, 0.55, 0.5], [-1.0, 0.0, 0.0]),
    ],
    fingers_dir: [0.0, 0.0, 1.0],
    palm_dir: [1.0, 0.0, 0.0],
}];

/// The grasp styles of a category.
pub fn grasp_styles(category: Category) -> &'static [GraspStyle] {
    match category {
        Category::Laptop => LAPTOP,
        Category::Bucket => BUCKET,
        Category::Scissors | Category::Pliers => HANDLES,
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
    /// The part the hand holds and moves with.
    pub part: usize,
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
    /// The synthesizer refused the grasp problem.
    #[error("style `{style}`: {source}")]
    Synth {
        /// The style.
        style: &'static str,
        /// Why.
        source: cams_optim::SynthError,
    },
}

/// The hand at the grasp: fingertips on the style's contacts, no penetration.
fn solve_grasp(
    hand: &Hand,
    object: &ArticulatedObject,
    state: &ObjectState,
    style: &GraspStyle,
) -> Result<HandParams, DemoError> {
    let frames = hand.anatomical_frames();
    let surface = PartSurface::new(&object.parts[style.part].mesh);
    let world_from_part = object.part_poses(state)[style.part];
    let mut targets = Vec::new();
    for c in style.contacts {
        let point = surface.npcs.part_from_npcs_point(DVec3::from_array(c.npcs));
        let patch = ContactPatch::match_target(&surface, point, DVec3::from_array(c.normal), 45f64.to_radians())
            .ok_or(DemoError::NoSurface {
                style: style.name,
                part: style.part,
                finger: c.finger.name(),
            })?;
        targets.push((c.finger, patch.point, patch.normal));
    }
    // A first guess: relaxed fingers, oriented by the style, tips centred on the contacts.
    let orient = hand_orientation(
        world_from_part.transform_vector(DVec3::from_array(style.fingers_dir)),
        world_from_part.transform_vector(DVec3::from_array(style.palm_dir)),
    );
    let pose = Preset::Relaxed.pose(orient, DVec3::ZERO);
    let posed = hand.pose(&frames.to_params(&pose));
    let keypoints = posed.keypoints();
    let world = |p: DVec3, n: DVec3| world_from_part.transform_point(p + n * 0.008);
    let (tips, goals): (DVec3, DVec3) = targets.iter().fold((DVec3::ZERO, DVec3::ZERO), |(a, b), (f, p, n)| {
        (a + keypoints[f.tip_keypoint()], b + world(*p, *n))
    });
    let k = targets.len() as f64;
    let mut guess = vars_from_pose(&pose);
    let wrist = (goals - tips) / k;
    guess[3..6].copy_from_slice(&wrist.to_array());
    // Fingertips a little off their contacts along the normal; stage 2 of the synthesizer
    // then settles the pads onto the surface.
    let objective = Stage1 {
        hand,
        targets: vec![
            Vec::new(),
            targets
                .iter()
                .map(|(f, p, n)| FingerTarget {
                    finger: *f,
                    tip: world(*p, *n),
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
    let to_part = world_from_part.inverse();
    let fitted = hand.pose(&tip_fit).keypoints().map(|p| to_part.transform_point(p));
    let mut contacts = [None; 5];
    let mut states = [FingerState::default(); 5];
    for (f, p, n) in &targets {
        contacts[f.index()] = Some(ContactTarget::from_part(&surface.npcs, *p, *n));
        states[f.index()] = FingerState {
            start: FingerEmbedding::default(),
            end: FingerEmbedding::from_keypoints(*f, &fitted, *p),
            contact: 1.0,
            near: 1.0,
        };
    }
    let num_parts = object.parts.len();
    let mut per_part = vec![[FingerState::default(); 5]; num_parts];
    per_part[style.part] = states;
    let mut part_contacts = vec![[None; 5]; num_parts];
    part_contacts[style.part] = contacts;
    let plan = CamsPlan {
        num_parts,
        contacts: vec![part_contacts],
        stages: vec![StagePlan {
            times: vec![0.0, 1.0],
            states: vec![per_part.clone(), per_part],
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

/// A scripted demonstration of `style` on an object motion: the approach through a
/// pre-grasp 4 cm back from the contacts with the fingers a little open, the grasp at the
/// first stage's end, then the hand riding on the held part.
pub fn demonstrate(
    hand: &Hand,
    object: &ArticulatedObject,
    states: &[ObjectState],
    stage_end_frames: &[usize],
    initial_hand: &HandParams,
    style: &GraspStyle,
) -> Result<Demonstration, DemoError> {
    let frames = hand.anatomical_frames();
    let grasp_frame = stage_end_frames[0];
    let grasp = solve_grasp(hand, object, &states[grasp_frame], style)?;
    let grasp_vars = vars_from_params(frames, &grasp);
    let start_vars = vars_from_params(frames, initial_hand);
    // The pre-grasp: back off along the mean contact normal, fingers opened a third.
    let world_from_part = object.part_poses(&states[grasp_frame])[style.part];
    let normal: DVec3 = style
        .contacts
        .iter()
        .map(|c| world_from_part.transform_vector(DVec3::from_array(c.normal).normalize()))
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
    let mut hand_params = Vec::with_capacity(states.len());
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
        hand_params.push(if f == 0 {
            *initial_hand
        } else {
            params_from_vars(frames, &v)
        });
    }
    hand_params[grasp_frame] = grasp;
    let part_from_world_at_grasp = world_from_part.inverse();
    for state in &states[grasp_frame + 1..] {
        hand_params.push(ride_with(
            &grasp,
            &part_from_world_at_grasp,
            &object.part_poses(state)[style.part],
        ));
    }
    Ok(Demonstration {
        hand_params,
        grasp_frame,
        part: style.part,
    })
}
