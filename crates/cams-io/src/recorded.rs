//! Recorded demonstrations in a neutral layout, for importing into a dataset.
//!
//! # The folder
//!
//! - `params.npz`: the motion in the layout `cams replay --params` writes
//!   ([`crate::write_params`]): `hand_pose` `[T, 48]`, `hand_trans` `[T, 3]`, `obj_traj`
//!   `[T, P, 6]` (each part's world pose: translation, then rotation vector), `fps`,
//!   `part_names` `[P]`; `keypoints` may be present and is not needed.
//! - `<part name>.obj` for every part, metres, in the category's canonical frame at joint
//!   value 0 (what `cams example --meshes` writes).
//! - `meta.toml`:
//!
//! ```toml
//! category = "laptop"
//! stage_end_frames = [29, 74]   # the last frame of each of the category's stages
//! # Optional, one per non-root part; without them each moving part gets the category's
//! # revolute joint (rest pose identity, the category's limits) with the axis and pivot
//! # fitted to the recorded part motion.
//! [[joint]]
//! name = "hinge"
//! parent = "base"
//! child = "lid"
//! kind = "revolute"           # or "prismatic", "fixed"
//! axis = [1.0, 0.0, 0.0]      # parent frame
//! pivot = [0.0, 0.01, -0.1]   # revolute: a point on the axis, parent frame, metres
//! limits = [0.0, 2.356]       # radians (revolute) or metres (prismatic)
//! ```

use std::path::Path;

use cams_core::hand::HandParams;
use cams_core::object::{ArticulatedObject, Category, Joint, JointKind, ObjectState, ObjectTrajectory, Part, Rigid};
use cams_core::so3;
use glam::{DQuat, DVec3};
use serde::Deserialize;
use toml::Spanned;

use crate::dataset::Reader;
use crate::sequence::joint_kind_from;
use crate::{Error, read_mesh};

/// A recorded demonstration, read and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Recorded {
    /// The category.
    pub category: Category,
    /// The object (meshes from the OBJ files, joints given or fitted).
    pub object: ArticulatedObject,
    /// The object on every frame (as recorded), the frame rate and the stage ends.
    pub trajectory: ObjectTrajectory,
    /// The hand on every frame.
    pub hand_params: Vec<HandParams>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Meta {
    category: Spanned<String>,
    stage_end_frames: Spanned<Vec<usize>>,
    #[serde(default)]
    joint: Vec<Spanned<JointMeta>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct JointMeta {
    name: String,
    parent: String,
    child: String,
    kind: String,
    #[serde(default)]
    axis: [f64; 3],
    #[serde(default)]
    pivot: [f64; 3],
    #[serde(default)]
    limits: [f64; 2],
}

/// Reads a recorded demonstration folder (layout in the module doc). Every part's
/// recorded pose must follow its joint within [`cams_core::object::JOINT_ANGLE_TOLERANCE`]
/// and [`cams_core::object::JOINT_DISTANCE_TOLERANCE`]; anything else is an
/// [`Error::Invalid`] naming the file.
pub fn read_recorded(dir: &Path) -> Result<Recorded, Error> {
    let meta_path = dir.join("meta.toml");
    let text = Error::read_text(&meta_path)?;
    let meta: Meta = toml::from_str(&text).map_err(|e| Error::toml(&meta_path, &text, &e))?;
    // Where a key's value starts, as toml's own errors say it.
    let at = |span: std::ops::Range<usize>, key: &str| {
        let (line, column) = crate::error::line_col(&text, span.start);
        format!("line {line} column {column} ({key})")
    };
    let category = Category::from_name(meta.category.get_ref()).ok_or_else(|| {
        Error::invalid(
            &meta_path,
            at(meta.category.span(), "category"),
            format!(
                "unknown category `{}` (laptop, bucket, scissors, pliers, kettle)",
                meta.category.get_ref()
            ),
        )
    })?;
    let params_path = dir.join("params.npz");
    let (fps, part_names, hand_params, part_poses) = read_params_npz(&params_path)?;
    let info = category.info();
    if part_names.iter().map(String::as_str).ne(info.parts.iter().copied()) {
        return Err(Error::invalid(
            &params_path,
            "array `part_names`",
            format!("is {part_names:?}; a {} has parts {:?}", info.name, info.parts),
        ));
    }
    let t = hand_params.len();
    let stages = info.stages.len();
    let ends = meta.stage_end_frames.get_ref();
    // The last stage ends at the last frame: frames after it would belong to no stage.
    if ends.len() != stages
        || cams_core::object::check_stage_ends(ends, t).is_err()
        || ends.last() != Some(&(t.max(1) - 1))
    {
        return Err(Error::invalid(
            &meta_path,
            at(meta.stage_end_frames.span(), "stage_end_frames"),
            format!(
                "{ends:?}: a {} needs {stages} increasing frames above 0, the last at the recording's last frame {}",
                info.name,
                t.max(1) - 1
            ),
        ));
    }
    let parts = part_names
        .iter()
        .map(|name| {
            Ok(Part {
                name: name.clone(),
                mesh: read_mesh(&dir.join(format!("{name}.obj")))?,
            })
        })
        .collect::<Result<Vec<_>, Error>>()?;
    let joints = if meta.joint.is_empty() {
        (1..parts.len())
            .map(|child| fitted_joint(category, child, &part_poses))
            .collect::<Result<Vec<_>, String>>()
            .map_err(|m| Error::invalid(&params_path, "array `obj_traj`", m))?
    } else {
        meta.joint
            .iter()
            .map(|j| {
                given_joint(j.get_ref(), &part_names).map_err(|m| Error::invalid(&meta_path, at(j.span(), "joint"), m))
            })
            .collect::<Result<Vec<_>, Error>>()?
    };
    let fitted = meta.joint.is_empty();
    let mut object = ArticulatedObject {
        category: Some(category),
        parts,
        joints,
    };
    object
        .validate()
        .map_err(|e| Error::invalid(&meta_path, "joint", e.to_string()))?;
    let object_states: Vec<ObjectState> = part_poses
        .iter()
        .enumerate()
        .map(|(f, poses)| {
            let joint_values = object
                .joints
                .iter()
                .map(|j| {
                    j.value_of(&(poses[j.parent].inverse() * poses[j.child]))
                        .map_err(|(angle, dist)| {
                            format!(
                                "frame {f}: part `{}` is {angle:.2e} rad and {dist:.2e} m off joint `{}`",
                                part_names[j.child], j.name
                            )
                        })
                })
                .collect::<Result<Vec<_>, String>>()?;
            Ok(ObjectState {
                world_from_root: poses[0],
                joint_values,
            })
        })
        .collect::<Result<Vec<_>, String>>()
        .map_err(|m| Error::invalid(&params_path, "array `obj_traj`", m))?;
    // A fitted joint takes the category's limits, widened to what the recording does (a
    // real hinge closes a little past 0); given limits must hold the recorded values.
    if fitted {
        for (k, joint) in object.joints.iter_mut().enumerate() {
            if let JointKind::Revolute { limits, .. } = &mut joint.kind {
                for s in &object_states {
                    limits[0] = limits[0].min(s.joint_values[k]);
                    limits[1] = limits[1].max(s.joint_values[k]);
                }
            }
        }
    }
    object
        .check_states(&object_states)
        .map_err(|e| Error::invalid(&params_path, "array `obj_traj`", e.to_string()))?;
    Ok(Recorded {
        category,
        object,
        trajectory: ObjectTrajectory {
            fps,
            stage_end_frames: meta.stage_end_frames.into_inner(),
            states: object_states,
        },
        hand_params,
    })
}

type Params = (f64, Vec<String>, Vec<HandParams>, Vec<Vec<Rigid>>);

fn read_params_npz(path: &Path) -> Result<Params, Error> {
    let mut r = Reader::open(path)?;
    let hand_params = r.hand_params()?;
    let t = hand_params.len() as u64;
    if t == 0 {
        return Err(Error::invalid(path, "array `hand_pose`", "has no frames"));
    }
    let (shape, traj) = r.floats("obj_traj", &[Some(t), None, Some(6)])?;
    let fps = r.scalar("fps")?;
    if !(fps > 0.0 && fps.is_finite()) {
        return Err(Error::invalid(
            path,
            "array `fps`",
            format!("{fps} is not a frame rate"),
        ));
    }
    let p = shape[1] as usize;
    let part_names = r.strings("part_names", Some(p as u64))?;
    // Named by array (the hand's are `hand_pose` and `hand_trans`) and frame.
    if let Some(frame) = hand_params.iter().position(|h| !h.is_finite()) {
        return Err(Error::invalid(
            path,
            "array `hand_pose` / `hand_trans`",
            format!("frame {frame} holds a number that is not finite"),
        ));
    }
    if let Some(at) = traj.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid(
            path,
            "array `obj_traj`",
            format!("frame {} holds a number that is not finite", at / (6 * p.max(1))),
        ));
    }
    let part_poses = traj
        .chunks_exact(6 * p)
        .map(|frame| {
            frame
                .chunks_exact(6)
                .map(|c| {
                    let rotation = DQuat::from_mat3(&so3::exp(DVec3::new(c[3], c[4], c[5]))).normalize();
                    Rigid::new(rotation, DVec3::new(c[0], c[1], c[2]))
                })
                .collect()
        })
        .collect();
    Ok((fps, part_names, hand_params, part_poses))
}

fn given_joint(j: &JointMeta, part_names: &[String]) -> Result<Joint, String> {
    let index = |name: &str| {
        part_names.iter().position(|n| n == name).ok_or_else(|| {
            format!(
                "joint `{}`: no part `{name}` (parts: {})",
                j.name,
                part_names.join(", ")
            )
        })
    };
    let axis = DVec3::from_array(j.axis);
    let kind = joint_kind_from(&j.kind, axis.normalize_or_zero(), DVec3::from_array(j.pivot), j.limits)
        .map_err(|e| format!("joint `{}`: {e}", j.name))?;
    // Said here, at the joint's line, rather than by the object's check after; an axis
    // is taken as a direction, as goals files take it.
    if kind != JointKind::Fixed && !(axis.is_finite() && axis.length() > 1e-9) {
        return Err(format!("joint `{}`: the axis {:?} is not a direction", j.name, j.axis));
    }
    if j.limits[0].partial_cmp(&j.limits[1]).is_none_or(|o| o.is_gt()) {
        return Err(format!("joint `{}`: limits {:?} need low <= high", j.name, j.limits));
    }
    Ok(Joint {
        name: j.name.clone(),
        parent: index(&j.parent)?,
        child: index(&j.child)?,
        kind,
        parent_from_child_rest: Rigid::IDENTITY,
    })
}

/// The category's joint for `child` (revolute from the root, rest pose identity, the
/// category's limits), its axis and pivot fitted to the recorded relative motion at the
/// frame where it turns furthest: the axis is that rotation's, the pivot the point on
/// the axis nearest the part origin's fixed point.
fn fitted_joint(category: Category, child: usize, poses: &[Vec<Rigid>]) -> Result<Joint, String> {
    let info = category.info();
    let limits = info.joint_limits.ok_or("a rigid category has no joints")?;
    let relative: Vec<Rigid> = poses.iter().map(|p| p[0].inverse() * p[child]).collect();
    let furthest = relative
        .iter()
        .max_by(|a, b| {
            a.rotation
                .angle_between(DQuat::IDENTITY)
                .total_cmp(&b.rotation.angle_between(DQuat::IDENTITY))
        })
        .expect("frames present");
    // The rotation's half with w >= 0, so that the angle is at most pi and the axis points
    // the way the part turns: the recorded values then come out positive, as the
    // category's limits have them, not as 2 pi minus themselves about the reversed axis.
    let rotation = if furthest.rotation.w < 0.0 {
        -furthest.rotation
    } else {
        furthest.rotation
    };
    let (axis, angle) = rotation.to_axis_angle();
    if angle < 1e-3 {
        return Err(format!(
            "part `{}` never turns, so its joint cannot be fitted; give it as [[joint]] in meta.toml",
            info.parts[child]
        ));
    }
    // Rotation by `angle` about the line through p: t = (I - R) p. For p on the plane
    // through the origin perpendicular to the axis this inverts in closed form.
    let t = furthest.translation - axis * furthest.translation.dot(axis);
    let (c, s) = (1.0 - angle.cos(), angle.sin());
    let pivot = (t * c + axis.cross(t) * s) / (c * c + s * s);
    // The generator's names, so an imported instance reads like a generated one.
    let name = match category {
        Category::Laptop => "hinge",
        Category::Bucket => "pivots",
        _ => "pivot",
    };
    Ok(Joint {
        name: name.into(),
        parent: 0,
        child,
        kind: JointKind::Revolute { axis, pivot, limits },
        parent_from_child_rest: Rigid::IDENTITY,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fitted_hinge_reproduces_the_motion() {
        let axis = DVec3::new(1.0, 0.2, -0.1).normalize();
        let pivot = DVec3::new(0.05, 0.01, -0.12);
        let pivot = pivot - axis * pivot.dot(axis);
        let root = Rigid::new(DQuat::from_rotation_y(0.4), DVec3::new(0.1, 0.0, 0.3));
        let poses: Vec<Vec<Rigid>> = (0..10)
            .map(|f| vec![root, root * Rigid::about_axis(axis, pivot, 0.2 * f as f64)])
            .collect();
        // The same motion with the child's quaternions negated (the same rotations, as a
        // recording may store them) fits the same joint, not its reverse.
        let negated: Vec<Vec<Rigid>> = poses
            .iter()
            .map(|p| vec![p[0], Rigid::new(-p[1].rotation, p[1].translation)])
            .collect();
        for poses in [&poses, &negated] {
            let joint = fitted_joint(Category::Laptop, 1, poses).unwrap();
            let JointKind::Revolute { axis: a, pivot: p, .. } = joint.kind else {
                panic!("revolute")
            };
            assert!((a - axis).length() < 1e-9 && (p - pivot).length() < 1e-9, "{a} {p}");
            for (f, pose) in poses.iter().enumerate() {
                let v = joint.value_of(&(pose[0].inverse() * pose[1])).unwrap();
                assert!((v - 0.2 * f as f64).abs() < 1e-9, "{v}");
            }
        }
        let still: Vec<Vec<Rigid>> = (0..3).map(|_| vec![root, root]).collect();
        assert!(
            fitted_joint(Category::Laptop, 1, &still)
                .unwrap_err()
                .contains("never turns")
        );
    }
}
