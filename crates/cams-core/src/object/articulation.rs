//! Articulated objects: rigid parts with meshes, joined by joints into a tree.

use std::fmt;

use glam::DVec3;

use super::category::Category;
use super::rigid::Rigid;
use crate::mesh::{MAX_COORDINATE_M, MeshDefect, TriMesh, within_reach};

/// How a child part moves relative to its parent. Axes and pivots are in the parent's
/// part frame.
#[derive(Clone, Debug, PartialEq)]
pub enum JointKind {
    /// No relative motion.
    Fixed,
    /// Rotation about a line; the value is the angle in radians.
    Revolute {
        /// Unit axis (positive values rotate counter-clockwise about it).
        axis: DVec3,
        /// A point on the axis.
        pivot: DVec3,
        /// Lowest and highest angle, radians.
        limits: [f64; 2],
    },
    /// Translation along an axis; the value is the distance in metres.
    Prismatic {
        /// Unit axis.
        axis: DVec3,
        /// Lowest and highest offset, metres.
        limits: [f64; 2],
    },
}

/// A joint from a parent part to a child part.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    /// Name, e.g. `hinge`.
    pub name: String,
    /// Index of the parent part.
    pub parent: usize,
    /// Index of the child part.
    pub child: usize,
    /// The motion it allows.
    pub kind: JointKind,
    /// The child's pose in the parent frame at joint value 0.
    pub parent_from_child_rest: Rigid,
}

/// How far a relative pose may stray from a joint's motion and still count as on it.
pub const JOINT_ANGLE_TOLERANCE: f64 = 1e-3;
/// Translation counterpart of [`JOINT_ANGLE_TOLERANCE`], metres.
pub const JOINT_DISTANCE_TOLERANCE: f64 = 1e-4;

impl Joint {
    /// The child's pose in the parent frame at joint value `value`.
    pub fn parent_from_child(&self, value: f64) -> Rigid {
        match &self.kind {
            JointKind::Fixed => self.parent_from_child_rest,
            JointKind::Revolute { axis, pivot, .. } => {
                Rigid::about_axis(*axis, *pivot, value) * self.parent_from_child_rest
            }
            JointKind::Prismatic { axis, .. } => Rigid::from_translation(*axis * value) * self.parent_from_child_rest,
        }
    }

    /// The value's allowed range (`[0, 0]` for a fixed joint).
    pub fn limits(&self) -> [f64; 2] {
        match &self.kind {
            JointKind::Fixed => [0.0, 0.0],
            JointKind::Revolute { limits, .. } | JointKind::Prismatic { limits, .. } => *limits,
        }
    }

    /// The joint value that puts the child at `parent_from_child`, or how far that pose
    /// is from any pose the joint allows (radians, metres).
    pub fn value_of(&self, parent_from_child: &Rigid) -> Result<f64, (f64, f64)> {
        // The motion the joint must explain, relative to the rest pose.
        let motion = *parent_from_child * self.parent_from_child_rest.inverse();
        let value = match &self.kind {
            JointKind::Fixed => 0.0,
            JointKind::Revolute { axis, .. } => {
                let (a, angle) = motion.rotation.to_axis_angle();
                let signed = if a.dot(*axis) >= 0.0 { angle } else { -angle };
                // Wrap into (-pi, pi].
                (signed + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
            }
            JointKind::Prismatic { axis, .. } => motion.translation.dot(*axis),
        };
        let (angle, dist) = self.parent_from_child(value).distance(parent_from_child);
        if angle <= JOINT_ANGLE_TOLERANCE && dist <= JOINT_DISTANCE_TOLERANCE {
            Ok(value)
        } else {
            Err((angle, dist))
        }
    }
}

/// One rigid part: a name and a closed triangle mesh in the part's own frame, metres.
#[derive(Clone, Debug, PartialEq)]
pub struct Part {
    /// Name, e.g. `lid`.
    pub name: String,
    /// The surface, in the part frame.
    pub mesh: TriMesh,
}

/// An object: parts joined into a tree by joints. Part 0 is the root; every other part
/// is the child of exactly one joint whose parent comes earlier in the list.
#[derive(Clone, Debug, PartialEq)]
pub struct ArticulatedObject {
    /// The category, when known.
    pub category: Option<Category>,
    /// Parts, root first.
    pub parts: Vec<Part>,
    /// One joint per non-root part.
    pub joints: Vec<Joint>,
}

/// The configuration of an object: where its root is and its joint values.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectState {
    /// The root part's pose.
    pub world_from_root: Rigid,
    /// One value per joint, in [`ArticulatedObject::joints`] order (radians or metres).
    pub joint_values: Vec<f64>,
}

/// An object whose structure cannot be used.
#[derive(Clone, Debug, PartialEq)]
pub enum ObjectError {
    /// The object has no parts.
    NoParts,
    /// A part's joint structure is wrong.
    Joints(String),
    /// A part's mesh is unusable.
    Mesh {
        /// The part.
        part: String,
        /// What is wrong.
        message: String,
    },
    /// A state of the object (a frame of a motion) is not one it can take.
    State {
        /// The frame.
        frame: usize,
        /// What is wrong.
        message: String,
    },
}

impl fmt::Display for ObjectError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ObjectError::NoParts => write!(f, "the object has no parts"),
            ObjectError::Joints(m) => write!(f, "joints: {m}"),
            ObjectError::Mesh { part, message } => write!(f, "part `{part}`: {message}"),
            ObjectError::State { frame, message } => write!(f, "frame {frame}: {message}"),
        }
    }
}

impl std::error::Error for ObjectError {}

impl ArticulatedObject {
    /// Checks the structure: parts present, one joint per non-root part with an earlier
    /// parent, unit axes, ordered limits, non-empty meshes.
    pub fn validate(&self) -> Result<(), ObjectError> {
        if self.parts.is_empty() {
            return Err(ObjectError::NoParts);
        }
        if self.joints.len() != self.parts.len() - 1 {
            return Err(ObjectError::Joints(format!(
                "{} parts need {} joints, found {}",
                self.parts.len(),
                self.parts.len() - 1,
                self.joints.len()
            )));
        }
        let mut has_parent = vec![false; self.parts.len()];
        for j in &self.joints {
            if j.child == 0 || j.child >= self.parts.len() || j.parent >= j.child {
                return Err(ObjectError::Joints(format!(
                    "joint `{}` joins part {} to part {}: parents must come before children and part 0 is the root",
                    j.name, j.parent, j.child
                )));
            }
            if std::mem::replace(&mut has_parent[j.child], true) {
                return Err(ObjectError::Joints(format!(
                    "part `{}` has two joints",
                    self.parts[j.child].name
                )));
            }
            let (axis, limits) = match &j.kind {
                JointKind::Fixed => (DVec3::X, [0.0, 0.0]),
                JointKind::Revolute { axis, limits, .. } | JointKind::Prismatic { axis, limits } => (*axis, *limits),
            };
            let ordered = limits[0].partial_cmp(&limits[1]).is_some_and(|o| o.is_le());
            if (axis.length() - 1.0).abs() > 1e-9 || !ordered {
                return Err(ObjectError::Joints(format!(
                    "joint `{}` needs a unit axis and limits low <= high",
                    j.name
                )));
            }
        }
        for part in &self.parts {
            let mesh = &part.mesh;
            let bad = |message: String| ObjectError::Mesh {
                part: part.name.clone(),
                message,
            };
            if let Some(vertex) = mesh.vertices.iter().position(|v| !v.is_finite()) {
                return Err(bad(format!("vertex {vertex} is not finite")));
            }
            if let Some(vertex) = mesh.vertices.iter().position(|v| !within_reach(*v)) {
                return Err(bad(MeshDefect::TooFar { vertex }.to_string()));
            }
            if let Some(face) = mesh
                .triangles
                .iter()
                .position(|t| t.iter().any(|i| *i as usize >= mesh.vertices.len()))
            {
                return Err(bad(format!("face {face} refers to a missing vertex")));
            }
            // Degenerate triangles are ignored by the queries; a part needs one that is not.
            if (0..mesh.triangles.len()).all(|face| mesh.is_degenerate(face)) {
                return Err(bad("has no triangle of positive area".into()));
            }
        }
        Ok(())
    }

    /// Checks states of this object (a motion's, frame by frame): one finite value per
    /// joint within its limits (to [`JOINT_ANGLE_TOLERANCE`] or
    /// [`JOINT_DISTANCE_TOLERANCE`]), and a finite root pose with a unit rotation.
    pub fn check_states(&self, states: &[ObjectState]) -> Result<(), ObjectError> {
        for (frame, s) in states.iter().enumerate() {
            let bad = |message: String| Err(ObjectError::State { frame, message });
            if s.joint_values.len() != self.joints.len() {
                return bad(format!(
                    "{} joint value(s) for {} joint(s)",
                    s.joint_values.len(),
                    self.joints.len()
                ));
            }
            let root = &s.world_from_root;
            if !root.translation.is_finite() || !root.rotation.is_finite() || !root.rotation.is_normalized() {
                return bad("the root pose needs a finite translation and a unit rotation".into());
            }
            if !within_reach(root.translation) {
                return bad(format!(
                    "the root at {:?} is more than {MAX_COORDINATE_M} m from the origin (metres)",
                    root.translation.to_array()
                ));
            }
            for (j, v) in self.joints.iter().zip(&s.joint_values) {
                let tolerance = match j.kind {
                    JointKind::Prismatic { .. } => JOINT_DISTANCE_TOLERANCE,
                    _ => JOINT_ANGLE_TOLERANCE,
                };
                let [lo, hi] = j.limits();
                if !v.is_finite() || *v < lo - tolerance || *v > hi + tolerance {
                    return bad(format!("joint `{}` at {v}, outside its limits [{lo}, {hi}]", j.name));
                }
            }
        }
        Ok(())
    }

    /// The joint whose child is `part`, if any.
    pub fn joint_of(&self, part: usize) -> Option<(usize, &Joint)> {
        self.joints.iter().enumerate().find(|(_, j)| j.child == part)
    }

    /// The index of a part by name.
    pub fn part_index(&self, name: &str) -> Option<usize> {
        self.parts.iter().position(|p| p.name == name)
    }

    /// The state with the root at `world_from_root` and every joint at 0 clamped into
    /// its limits.
    pub fn rest_state(&self, world_from_root: Rigid) -> ObjectState {
        ObjectState {
            world_from_root,
            joint_values: self
                .joints
                .iter()
                // Not `clamp`, which panics on limits out of order (the fields are public).
                .map(|j| 0.0f64.max(j.limits()[0]).min(j.limits()[1]))
                .collect(),
        }
    }

    /// Every part's world pose (`world_from_part`) in a state.
    ///
    /// # Panics
    /// If the state has fewer joint values than the object has joints, or a joint names a
    /// part the object does not have ([`Self::validate`] refuses such objects).
    pub fn part_poses(&self, state: &ObjectState) -> Vec<Rigid> {
        let mut poses = vec![state.world_from_root; self.parts.len()];
        // Parents come before children, so one pass in order suffices.
        let mut order: Vec<(usize, &Joint)> = self.joints.iter().enumerate().collect();
        order.sort_by_key(|(_, j)| j.child);
        for (i, j) in order {
            poses[j.child] = poses[j.parent] * j.parent_from_child(state.joint_values[i]);
        }
        poses
    }

    /// The height (world y) of the object's lowest vertex in `state`: at the first frame, the
    /// table it rests on (`+inf` for an object without vertices).
    ///
    /// # Panics
    /// As [`Self::part_poses`].
    pub fn lowest_point_y(&self, state: &ObjectState) -> f64 {
        self.parts
            .iter()
            .zip(self.part_poses(state))
            .flat_map(|(part, pose)| part.mesh.vertices.iter().map(move |v| pose.transform_point(*v).y))
            .fold(f64::INFINITY, f64::min)
    }

    /// Whether every joint value of a state is within its limits (with `tolerance`).
    pub fn within_limits(&self, state: &ObjectState, tolerance: f64) -> Result<(), (usize, f64)> {
        for (i, (j, v)) in self.joints.iter().zip(&state.joint_values).enumerate() {
            let [lo, hi] = j.limits();
            if *v < lo - tolerance || *v > hi + tolerance {
                return Err((i, *v));
            }
        }
        Ok(())
    }
}
