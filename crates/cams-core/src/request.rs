//! The validated synthesis request: what every stage after parsing trusts.

use glam::{DQuat, DVec3};

use crate::hand::{AnatomicalFrames, HandParams, Preset};
use crate::object::{ArticulatedObject, Category, GoalSequence, ObjectState, ObjectTrajectory};
use crate::so3;

/// Where the object's meshes came from.
#[derive(Clone, Debug, PartialEq)]
pub enum ObjectSource {
    /// A built-in procedural instance.
    Generated {
        /// The instance seed.
        seed: u64,
        /// The main dimension, metres, when overridden.
        size: Option<f64>,
    },
    /// The user's mesh files (paths as given, relative to the goals file).
    Meshes(Vec<String>),
}

/// A checked request: object, goals, initial hand and frame rate are consistent (part
/// count matches the category, goals keep the joints on their limits, every stage lasts
/// at least one frame).
#[derive(Clone, Debug, PartialEq)]
pub struct SynthRequest {
    /// The object's category.
    pub category: Category,
    /// Frames per second.
    pub fps: f64,
    /// The object.
    pub object: ArticulatedObject,
    /// Where the object came from.
    pub object_source: ObjectSource,
    /// The initial state and the stage goals.
    pub goals: GoalSequence,
    /// The hand at frame 0.
    pub initial_hand: HandParams,
    /// The sampled object motion (derived from `goals` and `fps` when validated).
    pub trajectory: ObjectTrajectory,
}

/// The global orientation that points a flat hand's fingers along `fingers` with its
/// palm facing `palm` (both world directions; `palm` is made perpendicular).
pub fn hand_orientation(fingers: DVec3, palm: DVec3) -> DVec3 {
    // In MANO's frame the fingers point -x and the palm faces -y.
    let x = -fingers.normalize();
    let y = -(palm - x * palm.dot(x)).normalize();
    let z = x.cross(y);
    so3::log(glam::DMat3::from_cols(x, y, z))
}

/// A sensible starting hand for a task: the `preset` fingers, the palm facing down, the
/// fingers pointing at the object from its front (+z), the wrist a hand's length in
/// front of and above the object's bounding box in `state`.
pub fn default_initial_hand(
    object: &ArticulatedObject,
    state: &ObjectState,
    frames: &AnatomicalFrames,
    preset: Preset,
) -> HandParams {
    let (lo, hi) = object_bounds(object, state);
    let centre = (lo + hi) * 0.5;
    let wrist = DVec3::new(centre.x, hi.y + 0.08, hi.z + 0.2);
    let global = hand_orientation(-DVec3::Z, -DVec3::Y);
    frames.to_params(&preset.pose(global, wrist))
}

/// World bounds of the object's parts in a state.
pub fn object_bounds(object: &ArticulatedObject, state: &ObjectState) -> (DVec3, DVec3) {
    let poses = object.part_poses(state);
    let mut lo = DVec3::splat(f64::INFINITY);
    let mut hi = DVec3::splat(f64::NEG_INFINITY);
    for (part, pose) in object.parts.iter().zip(poses) {
        for v in &part.mesh.vertices {
            let w = pose.transform_point(*v);
            lo = lo.min(w);
            hi = hi.max(w);
        }
    }
    (lo, hi)
}

/// Rotation from Euler angles in degrees, applied about the fixed x, then y, then z axes.
pub fn rotation_from_euler_deg(euler_deg: [f64; 3]) -> DQuat {
    let [x, y, z] = euler_deg.map(f64::to_radians);
    DQuat::from_euler(glam::EulerRot::ZYX, z, y, x)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_orientation_points_the_fingers_and_palm() {
        let theta = hand_orientation(DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, -1.0, 0.0));
        let r = so3::exp(theta);
        assert!((r * DVec3::NEG_X - DVec3::NEG_Z).length() < 1e-12);
        assert!((r * DVec3::NEG_Y - DVec3::NEG_Y).length() < 1e-12);
    }

    #[test]
    fn euler_order_is_x_then_y_then_z() {
        let q = rotation_from_euler_deg([90.0, 90.0, 0.0]);
        // x first: y -> z; then y: z -> x.
        assert!((q * DVec3::Y - DVec3::X).length() < 1e-12);
    }
}
