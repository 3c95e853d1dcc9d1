//! Anatomical (twist, spread, bend) coordinates of the finger joints and their limits.
//!
//! Each finger joint gets a local frame at the flat rest pose: twist `t` along the bone
//! (from the child joint back to the joint), bend `b = t x up` and spread `s = b x t`,
//! with `up = +y` (the dorsum) for the twelve finger joints and `(1, 1, 1)` for the
//! thumb's three. A joint's axis-angle vector is `a_t t + a_s s + a_b b`. Positive bend
//! flexes a finger toward the palm. Twist is pinned at zero, which leaves 20 degrees of
//! freedom ([`DOFS`]), each with a box limit ([`DOF_LIMITS`]).

use std::f64::consts::PI;

use glam::{DMat3, DVec3};

use super::kinematics::PointJacobian;
use super::params::HandParams;
use super::skeleton::{Finger, NUM_JOINTS, NUM_POSE};

/// Number of anatomical parameters: global orientation (3), wrist (3), finger DOFs (20).
pub const NUM_ANATOMICAL_PARAMS: usize = 6 + NUM_DOFS;

/// The derivative of one point with respect to the anatomical parameters, in the order
/// global orientation (3), wrist (3), then [`DOFS`].
pub type AnatomicalJacobian = [DVec3; NUM_ANATOMICAL_PARAMS];

/// A point's derivative with respect to the anatomical parameters, keeping only the
/// columns its kinematic chain can move (a fingertip: the global six and its finger's
/// four): entry `k < len` is column `columns()[k]`, in increasing column order. Solvers
/// accumulate `J^T J` over these alone.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SparseJacobian {
    len: usize,
    columns: [u8; NUM_ANATOMICAL_PARAMS],
    derivatives: [DVec3; NUM_ANATOMICAL_PARAMS],
}

impl Default for SparseJacobian {
    fn default() -> Self {
        Self {
            len: 0,
            columns: [0; NUM_ANATOMICAL_PARAMS],
            derivatives: [DVec3::ZERO; NUM_ANATOMICAL_PARAMS],
        }
    }
}

impl SparseJacobian {
    /// Every column of a dense Jacobian (zeros included).
    pub fn from_dense(dense: &AnatomicalJacobian) -> Self {
        Self {
            len: NUM_ANATOMICAL_PARAMS,
            columns: std::array::from_fn(|k| k as u8),
            derivatives: *dense,
        }
    }

    /// No columns.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Appends column `column`, which must come after every column already held.
    ///
    /// # Panics
    /// If `column` is out of range; in debug builds also if it is out of order.
    pub fn push(&mut self, column: usize, derivative: DVec3) {
        debug_assert!(self.len == 0 || usize::from(self.columns[self.len - 1]) < column);
        self.columns[self.len] = u8::try_from(column).expect("fewer than 256 columns");
        self.derivatives[self.len] = derivative;
        self.len += 1;
    }

    /// The columns held, increasing.
    pub fn columns(&self) -> &[u8] {
        &self.columns[..self.len]
    }

    /// The derivatives of the columns held.
    pub fn derivatives(&self) -> &[DVec3] {
        &self.derivatives[..self.len]
    }

    /// The derivatives of the columns held, to scale or project in place.
    pub fn derivatives_mut(&mut self) -> &mut [DVec3] {
        &mut self.derivatives[..self.len]
    }

    /// `(column, derivative)` pairs.
    pub fn iter(&self) -> impl Iterator<Item = (usize, DVec3)> + '_ {
        self.columns()
            .iter()
            .map(|&c| usize::from(c))
            .zip(self.derivatives().iter().copied())
    }

    /// The dense Jacobian (zeros in the columns not held).
    pub fn to_dense(&self) -> AnatomicalJacobian {
        let mut out = [DVec3::ZERO; NUM_ANATOMICAL_PARAMS];
        for (c, d) in self.iter() {
            out[c] = d;
        }
        out
    }

    /// Sets `self` to `f(a, b)` per column of the union of `a`'s and `b`'s columns (a
    /// column one of them lacks enters as zero).
    pub fn combine(&mut self, a: &Self, b: &Self, f: impl Fn(DVec3, DVec3) -> DVec3) {
        self.clear();
        let (mut i, mut j) = (0, 0);
        while i < a.len || j < b.len {
            let ca = if i < a.len { a.columns[i] } else { u8::MAX };
            let cb = if j < b.len { b.columns[j] } else { u8::MAX };
            let column = ca.min(cb);
            let da = if ca == column {
                i += 1;
                a.derivatives[i - 1]
            } else {
                DVec3::ZERO
            };
            let db = if cb == column {
                j += 1;
                b.derivatives[j - 1]
            } else {
                DVec3::ZERO
            };
            self.push(usize::from(column), f(da, db));
        }
    }
}

/// One of a joint's three anatomical axes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Rotation about the bone.
    Twist,
    /// Sideways rotation (abduction / adduction).
    Spread,
    /// Flexion (positive) and extension (negative).
    Bend,
}

impl Axis {
    fn column(self) -> usize {
        match self {
            Axis::Twist => 0,
            Axis::Spread => 1,
            Axis::Bend => 2,
        }
    }
}

/// Number of anatomical degrees of freedom of the fingers (twist pinned).
pub const NUM_DOFS: usize = 20;

/// The anatomical degrees of freedom: (MANO joint, axis).
pub const DOFS: [(usize, Axis); NUM_DOFS] = {
    use Axis::{Bend, Spread};
    [
        (1, Spread),
        (1, Bend),
        (2, Bend),
        (3, Bend),
        (4, Spread),
        (4, Bend),
        (5, Bend),
        (6, Bend),
        (7, Spread),
        (7, Bend),
        (8, Bend),
        (9, Bend),
        (10, Spread),
        (10, Bend),
        (11, Bend),
        (12, Bend),
        (13, Spread),
        (13, Bend),
        (14, Bend),
        (15, Bend),
    ]
};

/// Limits of each entry of [`DOFS`], radians: the reference implementation's bounds.
pub const DOF_LIMITS: [[f64; 2]; NUM_DOFS] = {
    const MCP_SPREAD: [f64; 2] = [-0.1 * PI, 0.1 * PI];
    const BEND: [f64; 2] = [0.0, 0.5 * PI];
    [
        MCP_SPREAD,
        BEND,
        BEND,
        BEND,
        MCP_SPREAD,
        BEND,
        BEND,
        BEND,
        MCP_SPREAD,
        BEND,
        BEND,
        BEND,
        MCP_SPREAD,
        BEND,
        BEND,
        BEND,
        [-0.25 * PI, 0.25 * PI],
        [-0.15 * PI, 0.25 * PI],
        [0.0, 0.25 * PI],
        BEND,
    ]
};

/// A hand pose in anatomical coordinates: global orientation and wrist as in MANO, the
/// fingers by their 20 degrees of freedom (radians, in [`DOFS`] order).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AnatomicalPose {
    /// Joint 0's axis-angle vector.
    pub global_orient: DVec3,
    /// The wrist position in world space, metres.
    pub wrist: DVec3,
    /// The finger degrees of freedom, radians.
    pub dofs: [f64; NUM_DOFS],
}

impl AnatomicalPose {
    /// Clamps every degree of freedom into [`DOF_LIMITS`].
    pub fn clamp_to_limits(&mut self) {
        for (v, [lo, hi]) in self.dofs.iter_mut().zip(DOF_LIMITS) {
            *v = v.clamp(lo, hi);
        }
    }

    /// Whether every degree of freedom lies within [`DOF_LIMITS`] (with `tolerance` radians).
    pub fn within_limits(&self, tolerance: f64) -> bool {
        self.dofs
            .iter()
            .zip(DOF_LIMITS)
            .all(|(v, [lo, hi])| *v >= lo - tolerance && *v <= hi + tolerance)
    }
}

/// The (twist, spread, bend) frames of the 15 finger joints of one hand at rest.
#[derive(Clone, Debug, PartialEq)]
pub struct AnatomicalFrames {
    /// Columns (twist, spread, bend) per joint; joint 0's entry is the identity.
    bases: [DMat3; NUM_JOINTS],
}

impl AnatomicalFrames {
    /// Builds the frames from a hand's rest joints and rest fingertips (in [`Finger`] order).
    pub fn from_rest(rest_joints: &[DVec3; NUM_JOINTS], rest_tips: &[DVec3; 5]) -> Self {
        let mut bases = [DMat3::IDENTITY; NUM_JOINTS];
        for finger in Finger::ALL {
            let joints = finger.joints();
            let up = if finger == Finger::Thumb {
                DVec3::ONE.normalize()
            } else {
                DVec3::Y
            };
            for (slot, &k) in joints.iter().enumerate() {
                let child = if slot + 1 < 3 {
                    rest_joints[joints[slot + 1]]
                } else {
                    rest_tips[finger.index()]
                };
                let twist = (rest_joints[k] - child).normalize();
                let bend = twist.cross(up).normalize();
                let spread = bend.cross(twist);
                bases[k] = DMat3::from_cols(twist, spread, bend);
            }
        }
        Self { bases }
    }

    /// Joint `k`'s unit axis in its parent's frame.
    pub fn axis(&self, joint: usize, axis: Axis) -> DVec3 {
        self.bases[joint].col(axis.column())
    }

    /// The unit axis of degree of freedom `dof` in its joint's parent frame: the joint's
    /// axis-angle vector changes by this per radian, which is what a Jacobian with respect
    /// to the anatomical coordinates needs.
    pub fn dof_axis(&self, dof: usize) -> (usize, DVec3) {
        let (joint, axis) = DOFS[dof];
        (joint, self.axis(joint, axis))
    }

    /// Joint `k`'s (twist, spread, bend) coordinates, radians.
    pub fn joint_coords(&self, params: &HandParams, joint: usize) -> DVec3 {
        self.bases[joint].transpose() * params.joint(joint)
    }

    /// A point's derivative with respect to the anatomical parameters, from its
    /// derivative with respect to MANO's 51 (the chain rule through [`Self::to_params`],
    /// which is linear in the degrees of freedom).
    pub fn chain_jacobian(&self, mano: &PointJacobian) -> AnatomicalJacobian {
        let mut out = [DVec3::ZERO; NUM_ANATOMICAL_PARAMS];
        out[..3].copy_from_slice(&mano[..3]);
        out[3..6].copy_from_slice(&mano[NUM_POSE..]);
        for (dof, column) in out[6..].iter_mut().enumerate() {
            let (joint, axis) = self.dof_axis(dof);
            *column = mano[3 * joint] * axis.x + mano[3 * joint + 1] * axis.y + mano[3 * joint + 2] * axis.z;
        }
        out
    }

    /// MANO parameters of an anatomical pose.
    pub fn to_params(&self, pose: &AnatomicalPose) -> HandParams {
        let mut params = HandParams::flat(pose.wrist);
        params.set_joint(0, pose.global_orient);
        for (dof, value) in pose.dofs.iter().enumerate() {
            let (joint, axis) = self.dof_axis(dof);
            params.set_joint(joint, params.joint(joint) + axis * *value);
        }
        params
    }

    /// The anatomical pose nearest to `params`: each joint's axis-angle vector projected
    /// onto its spread and bend axes (any twist is dropped). Exact for poses made by
    /// [`AnatomicalFrames::to_params`].
    pub fn to_anatomical(&self, params: &HandParams) -> AnatomicalPose {
        let mut dofs = [0.0; NUM_DOFS];
        for (dof, value) in dofs.iter_mut().enumerate() {
            let (joint, axis) = DOFS[dof];
            *value = self.joint_coords(params, joint)[axis.column()];
        }
        AnatomicalPose {
            global_orient: params.global_orient(),
            wrist: params.wrist,
            dofs,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand::skeleton::{mano_rest_joints, mano_rest_tips};

    fn frames() -> AnatomicalFrames {
        AnatomicalFrames::from_rest(&mano_rest_joints(), &mano_rest_tips())
    }

    #[test]
    fn bases_are_orthonormal_and_right_handed() {
        let f = frames();
        for k in 1..NUM_JOINTS {
            let m = f.bases[k];
            let err = (m.transpose() * m - DMat3::IDENTITY)
                .to_cols_array()
                .iter()
                .fold(0.0f64, |a, b| a.max(b.abs()));
            assert!(err < 1e-12, "joint {k}");
            assert!((m.determinant() - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn anatomical_round_trip() {
        let f = frames();
        let mut pose = AnatomicalPose {
            global_orient: DVec3::new(0.1, -0.4, 0.2),
            wrist: DVec3::new(0.3, 0.2, -0.1),
            dofs: [0.0; NUM_DOFS],
        };
        for (i, v) in pose.dofs.iter_mut().enumerate() {
            let [lo, hi] = DOF_LIMITS[i];
            *v = lo + (hi - lo) * ((i as f64 * 0.37) % 1.0);
        }
        let back = f.to_anatomical(&f.to_params(&pose));
        assert_eq!(back.global_orient, pose.global_orient);
        for (a, b) in back.dofs.iter().zip(pose.dofs) {
            assert!((a - b).abs() < 1e-12);
        }
        assert!(back.within_limits(1e-12));
    }

    #[test]
    fn clamping_keeps_poses_inside_the_box() {
        let mut pose = AnatomicalPose {
            global_orient: DVec3::ZERO,
            wrist: DVec3::ZERO,
            dofs: [3.0; NUM_DOFS],
        };
        assert!(!pose.within_limits(0.0));
        pose.clamp_to_limits();
        assert!(pose.within_limits(0.0));
        pose.dofs = [-3.0; NUM_DOFS];
        pose.clamp_to_limits();
        assert!(pose.within_limits(0.0));
    }
}
