//! The optimization variables of one frame: the hand in anatomical coordinates.

use cams_core::hand::{AnatomicalFrames, AnatomicalPose, DOF_LIMITS, HandParams, NUM_ANATOMICAL_PARAMS};
use glam::DVec3;

/// Variables per frame: global orientation (3), wrist (3), the 20 finger DOFs.
pub const NUM_VARS: usize = NUM_ANATOMICAL_PARAMS;

/// One frame's variables, in [`cams_core::hand::AnatomicalJacobian`] order.
pub type Vars = [f64; NUM_VARS];

/// Index of the first wrist variable.
pub const WRIST: usize = 3;

/// Index of the first finger DOF.
pub const FIRST_DOF: usize = 6;

/// The variables of an anatomical pose.
pub fn vars_from_pose(pose: &AnatomicalPose) -> Vars {
    let mut v = [0.0; NUM_VARS];
    v[..3].copy_from_slice(&pose.global_orient.to_array());
    v[WRIST..FIRST_DOF].copy_from_slice(&pose.wrist.to_array());
    v[FIRST_DOF..].copy_from_slice(&pose.dofs);
    v
}

/// The anatomical pose of some variables.
pub fn pose_from_vars(v: &Vars) -> AnatomicalPose {
    AnatomicalPose {
        global_orient: DVec3::new(v[0], v[1], v[2]),
        wrist: DVec3::new(v[WRIST], v[WRIST + 1], v[WRIST + 2]),
        dofs: std::array::from_fn(|i| v[FIRST_DOF + i]),
    }
}

/// MANO parameters of some variables.
pub fn params_from_vars(frames: &AnatomicalFrames, v: &Vars) -> HandParams {
    frames.to_params(&pose_from_vars(v))
}

/// The variables nearest to MANO parameters (any twist dropped).
pub fn vars_from_params(frames: &AnatomicalFrames, params: &HandParams) -> Vars {
    vars_from_pose(&frames.to_anatomical(params))
}

/// Projects the finger DOFs into their limits.
pub fn clamp_to_limits(v: &mut Vars) {
    for (x, [lo, hi]) in v[FIRST_DOF..].iter_mut().zip(DOF_LIMITS) {
        *x = x.clamp(lo, hi);
    }
}
