//! The result of a synthesis: a hand-object manipulation, frame by frame.

use std::collections::BTreeMap;

use glam::DVec3;

use crate::hand::{Hand, HandKind, HandParams, NUM_KEYPOINTS};
use crate::object::{ArticulatedObject, Category, ObjectState, Rigid};
use crate::plan::CamsPlan;
use crate::so3;

/// Which hand model a sequence was made with.
#[derive(Clone, Debug, PartialEq)]
pub struct HandInfo {
    /// The open hand or a user's MANO model.
    pub kind: HandKind,
    /// MANO shape coefficients (empty for the open hand).
    pub betas: Vec<f64>,
}

/// A hand-object manipulation sequence: one hand pose and one object state per frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ManipulationSequence {
    /// Frames per second.
    pub fps: f64,
    /// The object's category, when known.
    pub category: Option<Category>,
    /// The hand model.
    pub hand: HandInfo,
    /// MANO parameters per frame.
    pub hand_params: Vec<HandParams>,
    /// The 21 posed keypoints per frame (paper order), world, metres.
    pub keypoints: Vec<[DVec3; NUM_KEYPOINTS]>,
    /// The object (part meshes and joints).
    pub object: ArticulatedObject,
    /// The object's state per frame.
    pub object_states: Vec<ObjectState>,
    /// Stage names, in order.
    pub stage_names: Vec<String>,
    /// The frame at which each stage ends.
    pub stage_end_frames: Vec<usize>,
    /// Per frame and finger ([`crate::hand::Finger`] order): whether it touches the object.
    pub contacts: Vec<[bool; 5]>,
    /// Per-frame metric series by name (e.g. `penetration_percent`), when computed.
    pub frame_metrics: BTreeMap<String, Vec<f64>>,
    /// Summary metrics by name, when computed (cams-eval stores [`SUMMARY_METRICS`]).
    pub summary_metrics: BTreeMap<String, f64>,
    /// The CAMS plan the motion realizes (synthesized sequences), or its extracted plan.
    pub plan: Option<CamsPlan>,
}

/// The summary metrics a scored sequence carries, by name, in the order they are shown:
/// the paper's Pen (with its deepest vertex), Mov and Art, then the hand under the table.
pub const SUMMARY_METRICS: [&str; 6] = [
    "penetration_percent",
    "max_penetration_m",
    "contact_movement",
    "articulation",
    "table_penetration_percent",
    "max_table_depth_m",
];

/// A sequence whose parts do not fit together.
#[derive(Clone, Debug, PartialEq)]
pub struct SequenceError(pub String);

impl std::fmt::Display for SequenceError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for SequenceError {}

impl ManipulationSequence {
    /// A sequence from hand poses and object states (same length), with the keypoints
    /// posed on `hand` and no contacts or metrics yet.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        fps: f64,
        category: Option<Category>,
        hand: &Hand,
        betas: Vec<f64>,
        hand_params: Vec<HandParams>,
        object: ArticulatedObject,
        object_states: Vec<ObjectState>,
        stages: Vec<(String, usize)>,
    ) -> Result<Self, SequenceError> {
        let keypoints = hand_params.iter().map(|p| hand.pose(p).keypoints()).collect();
        let (stage_names, stage_end_frames) = stages.into_iter().unzip();
        let seq = Self {
            fps,
            category,
            hand: HandInfo {
                kind: hand.model().kind(),
                betas,
            },
            contacts: vec![[false; 5]; hand_params.len()],
            hand_params,
            keypoints,
            object,
            object_states,
            stage_names,
            stage_end_frames,
            frame_metrics: BTreeMap::new(),
            summary_metrics: BTreeMap::new(),
            plan: None,
        };
        seq.check()?;
        Ok(seq)
    }

    /// Number of frames.
    pub fn num_frames(&self) -> usize {
        self.hand_params.len()
    }

    /// Every part's world pose on a frame.
    ///
    /// # Panics
    /// If `frame` is not a frame of the sequence.
    pub fn part_poses(&self, frame: usize) -> Vec<Rigid> {
        self.object.part_poses(&self.object_states[frame])
    }

    /// Checks that every per-frame array has one entry per frame, states fit the object,
    /// stages end in order within the sequence, numbers are finite, and a plan (when
    /// present) fits the stages and parts.
    pub fn check(&self) -> Result<(), SequenceError> {
        let n = self.num_frames();
        let bad = |m: String| Err(SequenceError(m));
        if n == 0 {
            return bad("the sequence has no frames".into());
        }
        if !(self.fps.is_finite() && self.fps > 0.0) {
            return bad(format!("fps must be positive, found {}", self.fps));
        }
        for (what, len) in [
            ("keypoints", self.keypoints.len()),
            ("object_states", self.object_states.len()),
            ("contacts", self.contacts.len()),
        ] {
            if len != n {
                return bad(format!("{what} has {len} frames, hand_params has {n}"));
            }
        }
        for (name, series) in &self.frame_metrics {
            if series.len() != n {
                return bad(format!("metric `{name}` has {} frames, the sequence {n}", series.len()));
            }
        }
        self.object.validate().map_err(|e| SequenceError(e.to_string()))?;
        for (i, s) in self.object_states.iter().enumerate() {
            if s.joint_values.len() != self.object.joints.len() {
                return bad(format!(
                    "frame {i}: {} joint values for {} joints",
                    s.joint_values.len(),
                    self.object.joints.len()
                ));
            }
            if !s.world_from_root.is_valid() || s.joint_values.iter().any(|v| !v.is_finite()) {
                return bad(format!(
                    "frame {i}: the object state is not finite numbers with a unit rotation"
                ));
            }
        }
        if let Some(i) = self.hand_params.iter().position(|p| !p.is_finite()) {
            return bad(format!("frame {i}: hand parameters are not finite"));
        }
        if self.stage_names.len() != self.stage_end_frames.len() {
            return bad("stage names and stage ends differ in number".into());
        }
        crate::object::check_stage_ends(&self.stage_end_frames, n).map_err(SequenceError)?;
        if let Some(plan) = &self.plan {
            plan.check(self.stage_end_frames.len(), self.object.parts.len())
                .map_err(|e| SequenceError(format!("plan: {e}")))?;
        }
        Ok(())
    }
}

/// A hand pose that rides rigidly with a part: its wrist and global orientation keep
/// their pose relative to the part, the fingers keep their pose.
pub fn ride_with(params: &HandParams, part_from_world_at_start: &Rigid, world_from_part_now: &Rigid) -> HandParams {
    let hand_start = Rigid::new(glam::DQuat::from_mat3(&so3::exp(params.global_orient())), params.wrist);
    let hand_now = *world_from_part_now * (*part_from_world_at_start * hand_start);
    let mut out = *params;
    out.set_joint(0, so3::log(hand_now.rotation_matrix()));
    out.wrist = hand_now.translation;
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_hand_riding_with_a_part_keeps_its_relative_pose() {
        let mut params = HandParams::flat(DVec3::new(0.1, 0.2, 0.3));
        params.set_joint(0, DVec3::new(0.2, -0.4, 0.1));
        let start = Rigid::new(glam::DQuat::from_rotation_y(0.3), DVec3::new(0.0, 0.1, 0.0));
        let now = Rigid::about_axis(DVec3::X, DVec3::new(0.0, 0.1, -0.1), 0.8) * start;
        let moved = ride_with(&params, &start.inverse(), &now);
        let hand = Hand::open();
        let a = hand.pose(&params).keypoints();
        let b = hand.pose(&moved).keypoints();
        let rel = now * start.inverse();
        for (x, y) in a.iter().zip(&b) {
            assert!((rel.transform_point(*x) - *y).length() < 1e-12);
        }
    }
}
