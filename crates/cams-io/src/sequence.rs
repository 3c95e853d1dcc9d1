//! Manipulation sequences as files: an animated, skinned binary glTF that any glTF
//! viewer plays and that cams reads back exactly, and MANO parameters for numpy users.
//!
//! # The .glb layout
//!
//! - Scene root nodes: `hand` (the skinned hand mesh, untransformed, as glTF asks), the
//!   joint hierarchy rooted at `wrist` (nodes named as MANO's joints: `index1` ..
//!   `thumb3`), and the object's root part (its jointed parts are child nodes, so a
//!   lid hangs under its base). Part nodes carry the part meshes in their own frames.
//! - The skin binds the 16 joint nodes with inverse bind matrices at the hand's rest
//!   pose; each vertex carries its four largest skin weights.
//! - One animation, `manipulation`, one keyframe per frame at `frame / fps` seconds:
//!   the wrist's translation and every joint's rotation, and each part node's local
//!   translation and rotation.
//! - `scenes[0].extras.cams` holds everything needed to rebuild the sequence bit for
//!   bit (JSON numbers are written shortest-round-trip): `format` = `"cams-sequence"`,
//!   `version`, `fps`, `category`, `hand` (`model`, `betas`), `hand_params` (frames x 51,
//!   flattened: 48 pose numbers then the wrist), `keypoints` (frames x 21 x 3),
//!   `object` (`parts`: name, `vertices` (flattened x, y, z), `triangles`; `joints`:
//!   name, parent, child, kind, axis, pivot, limits, `rest` = parent-from-child at value
//!   0 as translation then quaternion x, y, z, w), `object_states` (`root` as translation
//!   then quaternion, `joints`), `stage_names`, `stage_end_frames`, `contacts` (frames x
//!   5 booleans, thumb first), `frame_metrics` and `summary_metrics`, and, when the
//!   sequence has one, `plan`: the CAMS plan (`num_parts`; `contacts` per transition,
//!   part and finger, `null` or `{npcs, normal_npcs}`; `stages`, each `times` and per
//!   sample, part and finger `{start, end, contact, near}` with embeddings
//!   `{tip_offset, directions}`), all vectors as `[x, y, z]`.

use std::collections::BTreeMap;
use std::path::Path;

use cams_core::hand::{Hand, HandKind, HandParams, JOINT_NAMES, NUM_JOINTS, NUM_KEYPOINTS, NUM_PARAMS, PARENTS};
use cams_core::mesh::{TriMesh, vertex_normals};
use cams_core::object::{ArticulatedObject, Category, Joint, JointKind, ObjectState, Part, Rigid};
use cams_core::plan::CamsPlan;
use cams_core::sequence::{HandInfo, ManipulationSequence};
use cams_core::so3;
use glam::{DQuat, DVec3};
use gltf_json as json;
use serde::{Deserialize, Serialize};

use crate::glb::{GlbWriter, MeshData, SkinAttributes};
use crate::mano_npz::{npy_bytes, npy_strings};
use crate::pose::motion_out_of_range;
use crate::{Error, write_atomic};

/// The hand's material colour (skin); the object's is blue-grey, so they read apart.
pub const HAND_COLOR: [f32; 4] = [0.87, 0.67, 0.55, 1.0];
const OBJECT_COLOR: [f32; 4] = [0.45, 0.55, 0.68, 1.0];
/// The `format` tag in the extras.
const FORMAT: &str = "cams-sequence";
/// The extras layout version.
const VERSION: u32 = 1;
/// Largest frame count read back (an hour at 240 fps); guards hostile files.
const MAX_FRAMES: usize = 864_000;
/// Largest sequence file read, bytes (a goals file's longest task, 36,000 frames, takes
/// about a tenth of it).
const MAX_SEQUENCE_BYTES: u64 = 1 << 30;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields, expecting = "an object with the key `cams`")]
struct Extras {
    cams: SequenceJson,
}

#[derive(Serialize, Deserialize)]
#[serde(
    deny_unknown_fields,
    expecting = "a cams sequence (an object with `format`, `version`, ..)"
)]
struct SequenceJson {
    format: String,
    version: u32,
    fps: f64,
    category: Option<Category>,
    hand: HandJson,
    frames: usize,
    hand_params: Vec<f64>,
    keypoints: Vec<f64>,
    object: ObjectJson,
    object_states: Vec<StateJson>,
    stage_names: Vec<String>,
    stage_end_frames: Vec<usize>,
    contacts: Vec<[bool; 5]>,
    // Empty collections may be left out: glTF tools such as pygltflib drop them when
    // they save a file again.
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    frame_metrics: BTreeMap<String, Vec<f64>>,
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    summary_metrics: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    plan: Option<CamsPlan>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct HandJson {
    model: String,
    #[serde(default)]
    betas: Vec<f64>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectJson {
    parts: Vec<PartJson>,
    #[serde(default)]
    joints: Vec<JointJson>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PartJson {
    name: String,
    vertices: Vec<f64>,
    triangles: Vec<u32>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct JointJson {
    name: String,
    parent: usize,
    child: usize,
    kind: String,
    axis: [f64; 3],
    pivot: [f64; 3],
    limits: [f64; 2],
    rest: [f64; 7],
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct StateJson {
    root: [f64; 7],
    #[serde(default)]
    joints: Vec<f64>,
}

/// A joint's kind as its name, axis and pivot (zero where the kind has none).
pub(crate) fn joint_kind_parts(kind: &JointKind) -> (&'static str, DVec3, DVec3) {
    match kind {
        JointKind::Fixed => ("fixed", DVec3::ZERO, DVec3::ZERO),
        JointKind::Revolute { axis, pivot, .. } => ("revolute", *axis, *pivot),
        JointKind::Prismatic { axis, .. } => ("prismatic", *axis, DVec3::ZERO),
    }
}

/// The inverse of [`joint_kind_parts`] (with the limits).
pub(crate) fn joint_kind_from(kind: &str, axis: DVec3, pivot: DVec3, limits: [f64; 2]) -> Result<JointKind, String> {
    Ok(match kind {
        "fixed" => JointKind::Fixed,
        // Radians: a limit beyond a full turn is almost surely degrees.
        "revolute" if limits.iter().any(|l| l.abs() > std::f64::consts::TAU) => {
            return Err(format!(
                "revolute limits {limits:?} are radians, and these pass a full turn (degrees? {:?} would be radians)",
                limits.map(f64::to_radians)
            ));
        }
        "revolute" => JointKind::Revolute { axis, pivot, limits },
        "prismatic" => JointKind::Prismatic { axis, limits },
        other => return Err(format!("unknown joint kind `{other}`")),
    })
}

/// A part from flattened vertex triples and triangle indices, checked to refer to its
/// own vertices.
pub(crate) fn part_from_arrays(name: String, vertices: &[f64], triangles: &[u32]) -> Result<Part, String> {
    if !vertices.len().is_multiple_of(3) || !triangles.len().is_multiple_of(3) {
        return Err(format!("part `{name}`: vertex or triangle arrays are not triples"));
    }
    let vertices: Vec<DVec3> = vertices.chunks_exact(3).map(|c| DVec3::new(c[0], c[1], c[2])).collect();
    if triangles.iter().any(|i| *i as usize >= vertices.len()) {
        return Err(format!(
            "part `{name}`: a triangle refers past its {} vertices",
            vertices.len()
        ));
    }
    let triangles = triangles.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    Ok(Part {
        name,
        mesh: TriMesh::new(vertices, triangles),
    })
}

/// Translation then quaternion x, y, z, w.
pub(crate) fn rigid_to_array(r: &Rigid) -> [f64; 7] {
    let t = r.translation;
    let q = r.rotation;
    [t.x, t.y, t.z, q.x, q.y, q.z, q.w]
}

/// The inverse of [`rigid_to_array`].
pub(crate) fn rigid_from_array(a: &[f64; 7]) -> Rigid {
    Rigid::new(DQuat::from_xyzw(a[3], a[4], a[5], a[6]), DVec3::new(a[0], a[1], a[2]))
}

fn to_json(seq: &ManipulationSequence) -> SequenceJson {
    let joints = seq
        .object
        .joints
        .iter()
        .map(|j| {
            let (kind, axis, pivot) = joint_kind_parts(&j.kind);
            JointJson {
                name: j.name.clone(),
                parent: j.parent,
                child: j.child,
                kind: kind.into(),
                axis: axis.to_array(),
                pivot: pivot.to_array(),
                limits: j.limits(),
                rest: rigid_to_array(&j.parent_from_child_rest),
            }
        })
        .collect();
    SequenceJson {
        format: FORMAT.into(),
        version: VERSION,
        fps: seq.fps,
        category: seq.category,
        hand: HandJson {
            model: match seq.hand.kind {
                HandKind::Open => "open".into(),
                HandKind::Mano => "mano".into(),
            },
            betas: seq.hand.betas.clone(),
        },
        frames: seq.num_frames(),
        hand_params: seq.hand_params.iter().flat_map(|p| p.to_array()).collect(),
        keypoints: seq.keypoints.iter().flatten().flat_map(|k| k.to_array()).collect(),
        object: ObjectJson {
            parts: seq
                .object
                .parts
                .iter()
                .map(|p| PartJson {
                    name: p.name.clone(),
                    vertices: p.mesh.vertices.iter().flat_map(|v| v.to_array()).collect(),
                    triangles: p.mesh.triangles.as_flattened().to_vec(),
                })
                .collect(),
            joints,
        },
        object_states: seq
            .object_states
            .iter()
            .map(|s| StateJson {
                root: rigid_to_array(&s.world_from_root),
                joints: s.joint_values.clone(),
            })
            .collect(),
        stage_names: seq.stage_names.clone(),
        stage_end_frames: seq.stage_end_frames.clone(),
        contacts: seq.contacts.clone(),
        frame_metrics: seq.frame_metrics.clone(),
        summary_metrics: seq.summary_metrics.clone(),
        plan: seq.plan.clone(),
    }
}

fn from_json(s: SequenceJson) -> Result<ManipulationSequence, String> {
    if s.format != FORMAT {
        return Err(format!("`format` is `{}`, expected `{FORMAT}`", s.format));
    }
    if s.version != VERSION {
        return Err(format!(
            "layout version {} is not the {VERSION} this cams reads",
            s.version
        ));
    }
    let n = s.frames;
    if n == 0 || n > MAX_FRAMES {
        return Err(format!("{n} frames (expected 1 to {MAX_FRAMES})"));
    }
    let expect = |what: &str, len: usize, want: usize| {
        if len == want {
            Ok(())
        } else {
            Err(format!("`{what}` has {len} values, {want} expected for {n} frames"))
        }
    };
    expect("hand_params", s.hand_params.len(), n * NUM_PARAMS)?;
    expect("keypoints", s.keypoints.len(), n * NUM_KEYPOINTS * 3)?;
    let hand_params = s
        .hand_params
        .chunks_exact(NUM_PARAMS)
        .map(|c| HandParams::from_array(c.try_into().expect("chunks of 51")))
        .collect();
    let keypoints = s
        .keypoints
        .chunks_exact(NUM_KEYPOINTS * 3)
        .map(|c| std::array::from_fn(|k| DVec3::new(c[3 * k], c[3 * k + 1], c[3 * k + 2])))
        .collect();
    let parts = s
        .object
        .parts
        .into_iter()
        .map(|p| part_from_arrays(p.name, &p.vertices, &p.triangles))
        .collect::<Result<Vec<_>, _>>()?;
    let mut joints = Vec::with_capacity(s.object.joints.len());
    for j in s.object.joints {
        let kind = joint_kind_from(&j.kind, DVec3::from_array(j.axis), DVec3::from_array(j.pivot), j.limits)
            .map_err(|e| format!("joint `{}`: {e}", j.name))?;
        joints.push(Joint {
            name: j.name,
            parent: j.parent,
            child: j.child,
            kind,
            parent_from_child_rest: rigid_from_array(&j.rest),
        });
    }
    let seq = ManipulationSequence {
        fps: s.fps,
        category: s.category,
        hand: HandInfo {
            kind: match s.hand.model.as_str() {
                "open" => HandKind::Open,
                "mano" => HandKind::Mano,
                other => return Err(format!("unknown hand model `{other}`")),
            },
            betas: s.hand.betas,
        },
        hand_params,
        keypoints,
        object: ArticulatedObject {
            category: s.category,
            parts,
            joints,
        },
        object_states: s
            .object_states
            .into_iter()
            .map(|st| ObjectState {
                world_from_root: rigid_from_array(&st.root),
                joint_values: st.joints,
            })
            .collect(),
        stage_names: s.stage_names,
        stage_end_frames: s.stage_end_frames,
        contacts: s.contacts,
        frame_metrics: s.frame_metrics,
        summary_metrics: s.summary_metrics,
        plan: s.plan,
    };
    seq.check().map_err(|e| e.to_string())?;
    // What a goals file would refuse, a sequence may not hold either: it is scored and
    // shown as a motion of this object and hand.
    let names: Vec<&str> = seq.object.parts.iter().map(|p| p.name.as_str()).collect();
    if let Some(info) = seq.category.map(Category::info)
        && names != info.parts
    {
        return Err(format!(
            "`category` is {}, whose parts are {:?}, but the object's are {names:?}",
            info.name, info.parts
        ));
    }
    if let Some(problem) = motion_out_of_range(
        &seq.object,
        &seq.object_states,
        &seq.hand_params,
        seq.fps,
        "hand_params",
    ) {
        return Err(problem);
    }
    Ok(seq)
}

fn f32s(v: DVec3) -> [f32; 3] {
    v.as_vec3().to_array()
}

fn quat_f32(q: DQuat) -> [f32; 4] {
    let q = q.as_quat().normalize();
    [q.x, q.y, q.z, q.w]
}

/// Rotation keys with each in the hemisphere of the one before (q and -q are the same
/// rotation): importers that interpolate the four numbers one by one (animation curves)
/// would otherwise spin the part half a turn between two keys of a sign flip.
fn rotation_track(rotations: impl IntoIterator<Item = DQuat>) -> Vec<f32> {
    let mut previous: Option<DQuat> = None;
    rotations
        .into_iter()
        .flat_map(|q| {
            let q = match previous {
                Some(p) if p.dot(q) < 0.0 => -q,
                _ => q,
            };
            previous = Some(q);
            quat_f32(q)
        })
        .collect()
}

/// Each vertex's four largest skin weights, renormalised (glTF's JOINTS_0 / WEIGHTS_0).
fn top4_weights(hand: &Hand) -> (Vec<[u8; 4]>, Vec<[f32; 4]>) {
    let skin = hand.model().skin();
    (0..hand.num_vertices())
        .map(|i| {
            let mut entries: Vec<(u8, f64)> = skin.vertex(i).to_vec();
            entries.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            entries.truncate(4);
            let sum: f64 = entries.iter().map(|e| e.1).sum();
            let mut joints = [0u8; 4];
            let mut weights = [0f32; 4];
            for (slot, (j, w)) in entries.iter().enumerate() {
                joints[slot] = *j;
                weights[slot] = (*w / sum) as f32;
            }
            // Make the f32 weights sum to one exactly enough for validators.
            let total: f32 = weights.iter().sum();
            weights[0] += 1.0 - total;
            (joints, weights)
        })
        .unzip()
}

/// The `.glb` bytes of a sequence; `hand` is the model it was made with (for the skin).
pub fn sequence_glb(seq: &ManipulationSequence, hand: &Hand) -> Result<Vec<u8>, String> {
    use json::accessor::Type;
    use json::animation::{Interpolation, Property};
    seq.check().map_err(|e| e.to_string())?;
    let mut w = GlbWriter::new();
    let n = seq.num_frames();

    // The skinned hand at its rest pose.
    let rest = hand.rest_vertices();
    let positions: Vec<[f32; 3]> = rest.iter().map(|v| f32s(*v)).collect();
    let normals: Vec<[f32; 3]> = vertex_normals(rest, hand.model().faces())
        .iter()
        .map(|v| f32s(*v))
        .collect();
    let (joints, weights) = top4_weights(hand);
    let hand_mesh = w.mesh(
        &MeshData {
            name: "hand",
            positions: &positions,
            normals: &normals,
            triangles: hand.model().faces(),
            color: HAND_COLOR,
        },
        Some(&SkinAttributes {
            joints: &joints,
            weights: &weights,
        }),
    );
    // Joint nodes (static transforms at frame 0); children before parents are pushed,
    // so create them first and attach children afterwards.
    let rest_joints = hand.rest_joints();
    let first = hand.pose(&seq.hand_params[0]);
    let mut joint_nodes = Vec::with_capacity(NUM_JOINTS);
    for k in 0..NUM_JOINTS {
        let translation = match PARENTS[k] {
            None => seq.hand_params[0].wrist,
            Some(p) => rest_joints[k] - rest_joints[p],
        };
        let node = w.root.push(json::Node {
            name: Some(JOINT_NAMES[k].to_string()),
            translation: Some(f32s(translation)),
            rotation: Some(json::scene::UnitQuaternion(quat_f32(DQuat::from_mat3(
                &first.local_rotation(k),
            )))),
            ..Default::default()
        });
        joint_nodes.push(node);
    }
    for k in 0..NUM_JOINTS {
        let children: Vec<_> = (0..NUM_JOINTS)
            .filter(|c| PARENTS[*c] == Some(k))
            .map(|c| joint_nodes[c])
            .collect();
        if !children.is_empty() {
            w.root.nodes[joint_nodes[k].value()].children = Some(children);
        }
    }
    // Inverse bind matrices: the rest pose with the wrist at its rest joint.
    let ibm: Vec<f32> = (0..NUM_JOINTS)
        .flat_map(|k| glam::Mat4::from_translation(-rest_joints[k].as_vec3()).to_cols_array())
        .collect();
    let ibm_accessor = w.float_accessor(&ibm, Type::Mat4, 16, None, false);
    let skin = w.root.push(json::Skin {
        extensions: None,
        extras: Default::default(),
        inverse_bind_matrices: Some(ibm_accessor),
        joints: joint_nodes.clone(),
        name: Some("hand-skin".into()),
        skeleton: Some(joint_nodes[0]),
    });
    let hand_node = w.root.push(json::Node {
        name: Some("hand".into()),
        mesh: Some(hand_mesh),
        skin: Some(skin),
        ..Default::default()
    });

    // Object parts: the root at its world pose, jointed parts under their parents.
    let object = &seq.object;
    let local_pose = |state: &ObjectState, part: usize| -> Rigid {
        match object.joint_of(part) {
            None => state.world_from_root,
            Some((ji, j)) => j.parent_from_child(state.joint_values[ji]),
        }
    };
    let mut part_nodes = Vec::with_capacity(object.parts.len());
    for (i, part) in object.parts.iter().enumerate() {
        let positions: Vec<[f32; 3]> = part.mesh.vertices.iter().map(|v| f32s(*v)).collect();
        let normals: Vec<[f32; 3]> = part.mesh.vertex_normals().iter().map(|v| f32s(*v)).collect();
        let mesh = w.mesh(
            &MeshData {
                name: &part.name,
                positions: &positions,
                normals: &normals,
                triangles: &part.mesh.triangles,
                color: OBJECT_COLOR,
            },
            None,
        );
        let pose = local_pose(&seq.object_states[0], i);
        let node = w.root.push(json::Node {
            name: Some(part.name.clone()),
            mesh: Some(mesh),
            translation: Some(f32s(pose.translation)),
            rotation: Some(json::scene::UnitQuaternion(quat_f32(pose.rotation))),
            ..Default::default()
        });
        part_nodes.push(node);
    }
    for j in &object.joints {
        let node = &mut w.root.nodes[part_nodes[j.parent].value()];
        node.children.get_or_insert_with(Vec::new).push(part_nodes[j.child]);
    }

    // The animation: one keyframe per frame.
    let times: Vec<f32> = (0..n).map(|f| (f as f64 / seq.fps) as f32).collect();
    let input = w.float_accessor(&times, Type::Scalar, 1, None, true);
    let mut samplers = Vec::new();
    let mut channels = Vec::new();
    let mut channel = |w: &mut GlbWriter, node, path: Property, values: Vec<f32>| {
        let (type_, width) = match path {
            Property::Rotation => (Type::Vec4, 4),
            _ => (Type::Vec3, 3),
        };
        let output = w.float_accessor(&values, type_, width, None, false);
        samplers.push(json::animation::Sampler {
            extensions: None,
            extras: Default::default(),
            input,
            interpolation: json::validation::Checked::Valid(Interpolation::Linear),
            output,
        });
        channels.push(json::animation::Channel {
            sampler: json::Index::new(samplers.len() as u32 - 1),
            target: json::animation::Target {
                extensions: None,
                extras: Default::default(),
                node,
                path: json::validation::Checked::Valid(path),
            },
            extensions: None,
            extras: Default::default(),
        });
    };
    let wrist_track: Vec<f32> = seq.hand_params.iter().flat_map(|p| f32s(p.wrist)).collect();
    channel(&mut w, joint_nodes[0], Property::Translation, wrist_track);
    for (k, node) in joint_nodes.iter().enumerate() {
        let track = rotation_track(seq.hand_params.iter().map(|p| DQuat::from_mat3(&so3::exp(p.joint(k)))));
        channel(&mut w, *node, Property::Rotation, track);
    }
    for (i, node) in part_nodes.iter().enumerate() {
        let poses: Vec<Rigid> = seq.object_states.iter().map(|s| local_pose(s, i)).collect();
        channel(
            &mut w,
            *node,
            Property::Translation,
            poses.iter().flat_map(|p| f32s(p.translation)).collect(),
        );
        channel(
            &mut w,
            *node,
            Property::Rotation,
            rotation_track(poses.iter().map(|p| p.rotation)),
        );
    }
    w.root.push(json::Animation {
        extensions: None,
        extras: Default::default(),
        channels,
        name: Some("manipulation".into()),
        samplers,
    });
    w.scene_nodes = vec![hand_node, joint_nodes[0], part_nodes[0]];
    w.scene_extras =
        Some(serde_json::to_string(&Extras { cams: to_json(seq) }).map_err(|e| format!("encoding the sequence: {e}"))?);
    w.finish()
}

/// Writes a sequence as `.glb`, atomically.
pub fn write_sequence_glb(path: &Path, seq: &ManipulationSequence, hand: &Hand) -> Result<(), Error> {
    let bytes = sequence_glb(seq, hand).map_err(|message| Error::Encode {
        path: path.to_path_buf(),
        message,
    })?;
    write_atomic(path, &bytes)
}

/// Reads a sequence written by [`write_sequence_glb`]. Any other glTF, a truncated file
/// or inconsistent data is an error, never a panic.
pub fn read_sequence_glb(path: &Path) -> Result<ManipulationSequence, Error> {
    let bytes = Error::read_capped(path, MAX_SEQUENCE_BYTES, "sequence")?;
    parse_sequence_glb(&bytes, path)
}

/// [`read_sequence_glb`] on bytes; `path` names the file in errors.
pub fn parse_sequence_glb(bytes: &[u8], path: &Path) -> Result<ManipulationSequence, Error> {
    let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| Error::invalid(path, "glTF", e.to_string()))?;
    let extras = gltf
        .scenes()
        .next()
        .and_then(|s| s.extras().as_ref().map(|raw| raw.get().to_string()))
        .filter(|text| text.contains("\"cams\""))
        .ok_or_else(|| {
            Error::invalid(
                path,
                "scenes[0].extras",
                "not a cams sequence (no `cams` data); cams reads sequences that cams wrote",
            )
        })?;
    let parsed: Extras = Error::json(path, "scenes[0].extras", &extras)?;
    from_json(parsed.cams).map_err(|m| Error::invalid(path, "scenes[0].extras.cams", m))
}

/// The reference implementation's result arrays: `hand_pose` (T x 48), `hand_trans`
/// (T x 3, the wrist position), `obj_traj` (T x parts x 6: translation then rotation
/// vector of each part's world pose), `fps`, `part_names`, and `keypoints` (T x 21 x 3).
struct ParamArrays {
    frames: usize,
    parts: usize,
    hand_pose: Vec<f64>,
    hand_trans: Vec<f64>,
    obj_traj: Vec<f64>,
    keypoints: Vec<f64>,
    part_names: Vec<String>,
    fps: f64,
}

fn param_arrays(seq: &ManipulationSequence) -> ParamArrays {
    let mut obj_traj = Vec::with_capacity(seq.num_frames() * seq.object.parts.len() * 6);
    for f in 0..seq.num_frames() {
        for pose in seq.part_poses(f) {
            obj_traj.extend(pose.translation.to_array());
            obj_traj.extend(so3::log(pose.rotation_matrix()).to_array());
        }
    }
    ParamArrays {
        frames: seq.num_frames(),
        parts: seq.object.parts.len(),
        hand_pose: seq.hand_params.iter().flat_map(|p| p.pose).collect(),
        hand_trans: seq.hand_params.iter().flat_map(|p| p.wrist.to_array()).collect(),
        obj_traj,
        keypoints: seq.keypoints.iter().flatten().flat_map(|k| k.to_array()).collect(),
        part_names: seq.object.parts.iter().map(|p| p.name.clone()).collect(),
        fps: seq.fps,
    }
}

/// Writes the sequence's MANO parameters as `.npz` (numpy's `np.load`) or `.json`,
/// chosen by the extension, atomically.
pub fn write_params(path: &Path, seq: &ManipulationSequence) -> Result<(), Error> {
    // The arrays index every frame's fields, which the public fields can leave unequal.
    seq.check().map_err(|e| Error::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    })?;
    let a = param_arrays(seq);
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .unwrap_or_default()
        .to_ascii_lowercase();
    let enc = |e: std::io::Error| Error::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let (t, p) = (a.frames as u64, a.parts as u64);
    match ext.as_str() {
        "npz" => {
            let entries: Vec<(&str, Vec<u8>)> = vec![
                ("hand_pose", npy_bytes(&[t, 48], &a.hand_pose).map_err(enc)?),
                ("hand_trans", npy_bytes(&[t, 3], &a.hand_trans).map_err(enc)?),
                ("obj_traj", npy_bytes(&[t, p, 6], &a.obj_traj).map_err(enc)?),
                (
                    "keypoints",
                    npy_bytes(&[t, NUM_KEYPOINTS as u64, 3], &a.keypoints).map_err(enc)?,
                ),
                ("fps", npy_bytes(&[], &[a.fps]).map_err(enc)?),
                (
                    "part_names",
                    npy_strings(&[a.part_names.len() as u64], &a.part_names).map_err(enc)?,
                ),
            ];
            crate::mano_npz::write_npz(path, entries)
        }
        "json" => {
            let rows =
                |v: &[f64], width: usize| -> Vec<Vec<f64>> { v.chunks_exact(width).map(<[f64]>::to_vec).collect() };
            let obj: Vec<Vec<Vec<f64>>> = a
                .obj_traj
                .chunks_exact(a.parts * 6)
                .map(|frame| rows(frame, 6))
                .collect();
            let kp: Vec<Vec<Vec<f64>>> = a
                .keypoints
                .chunks_exact(NUM_KEYPOINTS * 3)
                .map(|frame| rows(frame, 3))
                .collect();
            let value = serde_json::json!({
                "hand_pose": rows(&a.hand_pose, 48),
                "hand_trans": rows(&a.hand_trans, 3),
                "obj_traj": obj,
                "keypoints": kp,
                "fps": a.fps,
                "part_names": a.part_names,
            });
            write_atomic(path, value.to_string().as_bytes())
        }
        other => Err(Error::invalid(
            path,
            "file name",
            format!("parameters are written as .npz or .json, not `.{other}`"),
        )),
    }
}
