//! MANO's hand parameters: 48 axis-angle numbers plus the wrist position.

use glam::DVec3;

use super::skeleton::{NUM_JOINTS, NUM_PARAMS, NUM_POSE};

/// A hand pose exactly as MANO takes it (with `flat_hand_mean`, so all zeros is the flat
/// open hand).
///
/// `pose[3k..3k+3]` is joint `k`'s rotation as an axis-angle vector (radians) in its
/// parent's frame; joint 0's is the global orientation, applied about the wrist.
/// `wrist` is the wrist joint's position in world space, metres (MANO's `trans` in the
/// paper's convention `verts - joints[0] + trans`).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct HandParams {
    /// 16 axis-angle vectors, joint 0 first.
    #[cfg_attr(feature = "serde", serde(with = "pose_serde"))]
    pub pose: [f64; NUM_POSE],
    /// The wrist position in world space, metres.
    pub wrist: DVec3,
}

impl Default for HandParams {
    fn default() -> Self {
        Self::flat(DVec3::ZERO)
    }
}

impl HandParams {
    /// The flat open hand with its wrist at `wrist`.
    pub fn flat(wrist: DVec3) -> Self {
        Self {
            pose: [0.0; NUM_POSE],
            wrist,
        }
    }

    /// Joint `k`'s axis-angle vector.
    ///
    /// # Panics
    /// If `k` is not a joint (16 or more).
    pub fn joint(&self, k: usize) -> DVec3 {
        DVec3::new(self.pose[3 * k], self.pose[3 * k + 1], self.pose[3 * k + 2])
    }

    /// Sets joint `k`'s axis-angle vector.
    ///
    /// # Panics
    /// If `k` is not a joint (16 or more).
    pub fn set_joint(&mut self, k: usize, axis_angle: DVec3) {
        self.pose[3 * k..3 * k + 3].copy_from_slice(&axis_angle.to_array());
    }

    /// The global orientation (joint 0's axis-angle vector).
    pub fn global_orient(&self) -> DVec3 {
        self.joint(0)
    }

    /// All 51 numbers: pose first, then the wrist position.
    pub fn to_array(&self) -> [f64; NUM_PARAMS] {
        let mut out = [0.0; NUM_PARAMS];
        out[..NUM_POSE].copy_from_slice(&self.pose);
        out[NUM_POSE..].copy_from_slice(&self.wrist.to_array());
        out
    }

    /// The inverse of [`HandParams::to_array`].
    pub fn from_array(values: &[f64; NUM_PARAMS]) -> Self {
        let mut pose = [0.0; NUM_POSE];
        pose.copy_from_slice(&values[..NUM_POSE]);
        Self {
            pose,
            wrist: DVec3::new(values[NUM_POSE], values[NUM_POSE + 1], values[NUM_POSE + 2]),
        }
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        self.pose.iter().all(|v| v.is_finite()) && self.wrist.is_finite()
    }
}

const _: () = assert!(NUM_POSE == 3 * NUM_JOINTS);

#[cfg(feature = "serde")]
mod pose_serde {
    use super::NUM_POSE;
    use serde::{Deserialize, Deserializer, Serializer, de::Error};

    pub fn serialize<S: Serializer>(pose: &[f64; NUM_POSE], s: S) -> Result<S::Ok, S::Error> {
        s.collect_seq(pose.iter())
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; NUM_POSE], D::Error> {
        let values = Vec::<f64>::deserialize(d)?;
        values
            .as_slice()
            .try_into()
            .map_err(|_| D::Error::invalid_length(values.len(), &"48 pose numbers"))
    }
}
