//! Demonstrations as training data: one `.npz` per demonstration (numpy's `np.load`),
//! holding the motion, the object it manipulates and the CAMS plan extracted from it.
//!
//! # The per-demonstration `.npz`
//!
//! `T` frames, `P` parts, `J = P - 1` joints, `S` stages, `K` samples in a stage, `N`
//! points per part. Float arrays are float64, integer arrays int64 (triangles uint32,
//! seeds uint64), strings numpy unicode; scalars are 0-d arrays. Fingers are in the
//! order thumb, index, middle, ring, little.
//!
//! | key | shape | meaning |
//! |---|---|---|
//! | `format_version` | `[]` | [`DEMO_FORMAT_VERSION`] |
//! | `category` | `[]` str | `laptop`, `bucket`, `scissors`, `pliers` or `kettle` |
//! | `instance_seed`, `variation_seed` | `[]` uint64 | the seeds of a generated demonstration (absent for recorded ones) |
//! | `style` | `[]` str | the grasp style's name (`recorded` for imported ones) |
//! | `penetration_percent`, `contact_movement`, `articulation` | `[]` | the demonstration's Pen (%), Mov and Art |
//! | `fps` | `[]` | frames per second |
//! | `hand_pose` | `[T, 48]` | MANO's axis-angle pose, joint 0 (the global orientation) first |
//! | `hand_trans` | `[T, 3]` | the wrist position, metres |
//! | `keypoints` | `[T, 21, 3]` | the hand's 21 keypoints, metres |
//! | `stage_end_frames` | `[S]` | the last frame of each stage |
//! | `part_names` | `[P]` str | root first |
//! | `part_poses` | `[T, P, 7]` | `world_from_part`: translation, then quaternion x, y, z, w |
//! | `joint_values` | `[T, J]` | radians or metres (with `part_poses[:, 0]` this is the object state) |
//! | `joint_names`, `joint_kind` | `[J]` str | kind: `fixed`, `revolute` or `prismatic` |
//! | `joint_parent_child` | `[J, 2]` | part indices |
//! | `joint_axis`, `joint_pivot` | `[J, 3]` | parent frame (the pivot is zero where the kind has none) |
//! | `joint_limits` | `[J, 2]` | low, high |
//! | `joint_rest` | `[J, 7]` | parent-from-child at value 0, translation then quaternion |
//! | `part{p}_vertices` | `[V, 3]` | part `p`'s mesh in its own frame, metres |
//! | `part{p}_triangles` | `[F, 3]` uint32 | counter-clockwise seen from outside |
//! | `part{p}_points` | `[N, 6]` | points uniform by area on part `p`, in its NPCS, then their NPCS normals |
//! | `contacts` | `[S, P, 5, 7]` | per transition (end of stage `s`): `[flag, NPCS point, NPCS normal]` rows |
//! | `stage{s}_times` | `[K]` | normalized sample times in `[0, 1]` |
//! | `stage{s}_states` | `[K, P, 5, 32]` | start embedding (15), end embedding (15), contact, near |
//! | `control` | `[P, 51]` | the frame-0 hand in each part's frame: 48 pose numbers (global rotation relative to the part), wrist position |
//!
//! An embedding's 15 numbers are the tip's offset from the contact, then the unit
//! directions from the tip to its three joints and to the wrist, all in the part frame
//! ([`FingerEmbedding::to_array`]). [`read_demo`] gives back exactly what
//! [`write_demo`] was given, bit for bit.

use std::io::{Read, Seek};
use std::path::Path;

use cams_core::hand::{HandParams, NUM_KEYPOINTS, NUM_PARAMS, NUM_POSE};
use cams_core::mesh::{MAX_COORDINATE_M, within_reach};
use cams_core::object::{ArticulatedObject, Category, Joint, ObjectState, ObjectTrajectory, Rigid};
use cams_core::plan::{CONTACT_LEN, CamsPlan, ContactTarget, EMBEDDING_LEN, FingerEmbedding, FingerState, StagePlan};
use cams_core::sequence::ride_with;
use glam::DVec3;

use crate::Error;
use crate::mano_npz::{
    Shaped, expect_shape, floats, ints, npy_bytes, npy_strings, open_npz, read_array, read_typed, write_npz,
};
use crate::pose::motion_out_of_range;
use crate::sequence::{joint_kind_from, joint_kind_parts, part_from_arrays, rigid_from_array, rigid_to_array};

/// The layout version in `format_version`.
pub const DEMO_FORMAT_VERSION: i64 = 1;

/// Numbers per finger in `stage{s}_states`: two embeddings, contact, near.
pub const STATE_LEN: usize = 2 * EMBEDDING_LEN + 2;

/// Numbers per part in `control`: the hand's 51 parameters.
pub const CONTROL_LEN: usize = NUM_PARAMS;

/// Where a demonstration came from and how well it did.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoMeta {
    /// The object's category.
    pub category: Category,
    /// The instance's seed (generated demonstrations).
    pub instance_seed: Option<u64>,
    /// The seed of the goals, initial hand, style and jitter (generated demonstrations).
    pub variation_seed: Option<u64>,
    /// The grasp style's name.
    pub style: String,
    /// Pen, percent.
    pub penetration_percent: f64,
    /// Mov.
    pub contact_movement: f64,
    /// Art.
    pub articulation: f64,
}

/// One demonstration as stored: motion, object, plan and the parts' point clouds.
#[derive(Clone, Debug, PartialEq)]
pub struct DemoRecord {
    /// Provenance and scores.
    pub meta: DemoMeta,
    /// The object, meshes in part frames.
    pub object: ArticulatedObject,
    /// The object on every frame, its frame rate and stage ends.
    pub trajectory: ObjectTrajectory,
    /// The hand on every frame.
    pub hand_params: Vec<HandParams>,
    /// The hand's keypoints on every frame.
    pub keypoints: Vec<[DVec3; NUM_KEYPOINTS]>,
    /// The plan extracted from the motion.
    pub plan: CamsPlan,
    /// Per part, points and normals in its NPCS (`[x, y, z, nx, ny, nz]`).
    pub part_points: Vec<Vec<[f64; 6]>>,
}

impl DemoRecord {
    /// Every part's `world_from_part` on every frame.
    pub fn part_poses(&self) -> Vec<Vec<Rigid>> {
        self.trajectory
            .states
            .iter()
            .map(|s| self.object.part_poses(s))
            .collect()
    }

    /// The frame-0 hand in each part's frame (the planner's control input): the wrist and
    /// global orientation relative to the part, the fingers as they are.
    pub fn control(&self) -> Vec<HandParams> {
        let first = &self.hand_params[0];
        self.object
            .part_poses(&self.trajectory.states[0])
            .iter()
            .map(|world_from_part| ride_with(first, &world_from_part.inverse(), &Rigid::IDENTITY))
            .collect()
    }

    /// Checks that the pieces agree in length and shape, so that a record can be written.
    pub fn check(&self) -> Result<(), String> {
        let t = self.hand_params.len();
        let p = self.object.parts.len();
        if t == 0 || self.trajectory.states.len() != t || self.keypoints.len() != t {
            return Err(format!(
                "{t} hand frames, {} object states and {} keypoint frames (need the same, at least one)",
                self.trajectory.states.len(),
                self.keypoints.len()
            ));
        }
        self.object.validate().map_err(|e| e.to_string())?;
        if self
            .trajectory
            .states
            .iter()
            .any(|s| s.joint_values.len() != self.object.joints.len())
        {
            return Err("an object state's joint values do not match the joints".into());
        }
        let ends = &self.trajectory.stage_end_frames;
        cams_core::object::check_stage_ends(ends, t)?;
        self.plan.check(ends.len(), p).map_err(|e| format!("plan: {e}"))?;
        if self.part_points.len() != p {
            return Err(format!("{} point clouds for {p} parts", self.part_points.len()));
        }
        // What a goals file or a sequence could not hold, a demonstration may not either:
        // training and the held-out comparison take its numbers as they are.
        let t = &self.trajectory;
        if let Some(problem) = motion_out_of_range(
            &self.object,
            &t.states,
            &self.hand_params,
            t.fps,
            "hand_pose` / `hand_trans",
        ) {
            return Err(problem);
        }
        if let Some(frame) = self.keypoints.iter().position(|k| !k.iter().all(|p| within_reach(*p))) {
            return Err(format!(
                "`keypoints`, frame {frame}: not finite, or more than {MAX_COORDINATE_M} m from the origin"
            ));
        }
        for (part, points) in self.part_points.iter().enumerate() {
            if points.is_empty() || points.iter().flatten().any(|x| !x.is_finite()) {
                return Err(format!(
                    "`part{part}_points`: empty, or holds a number that is not finite"
                ));
            }
        }
        Ok(())
    }
}

fn embedding_from(values: &[f64]) -> FingerEmbedding {
    // Not `FingerEmbedding::from_array`: that renormalizes the directions, and the
    // stored ones are returned exactly as written.
    let v = |i: usize| DVec3::new(values[i], values[i + 1], values[i + 2]);
    FingerEmbedding {
        tip_offset: v(0),
        directions: std::array::from_fn(|k| v(3 + 3 * k)),
    }
}

/// Writes a demonstration as `.npz` (layout in the module doc), atomically; the same
/// record always gives the same bytes.
pub fn write_demo(path: &Path, record: &DemoRecord) -> Result<(), Error> {
    record.check().map_err(|message| Error::Encode {
        path: path.to_path_buf(),
        message,
    })?;
    let enc = |e: std::io::Error| Error::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let object = &record.object;
    let (t, p, j, s) = (
        record.hand_params.len() as u64,
        object.parts.len() as u64,
        object.joints.len() as u64,
        record.plan.num_stages() as u64,
    );
    let meta = &record.meta;
    let mut entries: Vec<(String, Vec<u8>)> = vec![
        (
            "format_version".into(),
            npy_bytes(&[], &[DEMO_FORMAT_VERSION]).map_err(enc)?,
        ),
        (
            "category".into(),
            npy_strings(&[], &[meta.category.name().to_string()]).map_err(enc)?,
        ),
        (
            "style".into(),
            npy_strings(&[], std::slice::from_ref(&meta.style)).map_err(enc)?,
        ),
        (
            "penetration_percent".into(),
            npy_bytes(&[], &[meta.penetration_percent]).map_err(enc)?,
        ),
        (
            "contact_movement".into(),
            npy_bytes(&[], &[meta.contact_movement]).map_err(enc)?,
        ),
        (
            "articulation".into(),
            npy_bytes(&[], &[meta.articulation]).map_err(enc)?,
        ),
        ("fps".into(), npy_bytes(&[], &[record.trajectory.fps]).map_err(enc)?),
    ];
    for (key, seed) in [
        ("instance_seed", meta.instance_seed),
        ("variation_seed", meta.variation_seed),
    ] {
        if let Some(seed) = seed {
            entries.push((key.into(), npy_bytes(&[], &[seed]).map_err(enc)?));
        }
    }
    let pose: Vec<f64> = record.hand_params.iter().flat_map(|h| h.pose).collect();
    let trans: Vec<f64> = record.hand_params.iter().flat_map(|h| h.wrist.to_array()).collect();
    let keypoints: Vec<f64> = record.keypoints.iter().flatten().flat_map(|k| k.to_array()).collect();
    let ends: Vec<i64> = record.trajectory.stage_end_frames.iter().map(|e| *e as i64).collect();
    let poses: Vec<f64> = record.part_poses().iter().flatten().flat_map(rigid_to_array).collect();
    let joint_values: Vec<f64> = record
        .trajectory
        .states
        .iter()
        .flat_map(|s| s.joint_values.clone())
        .collect();
    entries.extend([
        (
            "hand_pose".into(),
            npy_bytes(&[t, NUM_POSE as u64], &pose).map_err(enc)?,
        ),
        ("hand_trans".into(), npy_bytes(&[t, 3], &trans).map_err(enc)?),
        (
            "keypoints".into(),
            npy_bytes(&[t, NUM_KEYPOINTS as u64, 3], &keypoints).map_err(enc)?,
        ),
        ("stage_end_frames".into(), npy_bytes(&[s], &ends).map_err(enc)?),
        ("part_poses".into(), npy_bytes(&[t, p, 7], &poses).map_err(enc)?),
        ("joint_values".into(), npy_bytes(&[t, j], &joint_values).map_err(enc)?),
    ]);
    let names: Vec<String> = object.parts.iter().map(|part| part.name.clone()).collect();
    entries.push(("part_names".into(), npy_strings(&[p], &names).map_err(enc)?));
    let mut joint_kinds = Vec::new();
    let (mut parent_child, mut axes, mut pivots, mut limits, mut rests) = (vec![], vec![], vec![], vec![], vec![]);
    for joint in &object.joints {
        let (kind, axis, pivot) = joint_kind_parts(&joint.kind);
        joint_kinds.push(kind.to_string());
        parent_child.extend([joint.parent as i64, joint.child as i64]);
        axes.extend(axis.to_array());
        pivots.extend(pivot.to_array());
        limits.extend(joint.limits());
        rests.extend(rigid_to_array(&joint.parent_from_child_rest));
    }
    let joint_names: Vec<String> = object.joints.iter().map(|joint| joint.name.clone()).collect();
    entries.extend([
        ("joint_names".into(), npy_strings(&[j], &joint_names).map_err(enc)?),
        ("joint_kind".into(), npy_strings(&[j], &joint_kinds).map_err(enc)?),
        (
            "joint_parent_child".into(),
            npy_bytes(&[j, 2], &parent_child).map_err(enc)?,
        ),
        ("joint_axis".into(), npy_bytes(&[j, 3], &axes).map_err(enc)?),
        ("joint_pivot".into(), npy_bytes(&[j, 3], &pivots).map_err(enc)?),
        ("joint_limits".into(), npy_bytes(&[j, 2], &limits).map_err(enc)?),
        ("joint_rest".into(), npy_bytes(&[j, 7], &rests).map_err(enc)?),
    ]);
    for (k, (part, points)) in object.parts.iter().zip(&record.part_points).enumerate() {
        let vertices: Vec<f64> = part.mesh.vertices.iter().flat_map(|v| v.to_array()).collect();
        let (nv, nf, np) = (
            part.mesh.vertices.len() as u64,
            part.mesh.triangles.len() as u64,
            points.len() as u64,
        );
        entries.extend([
            (
                format!("part{k}_vertices"),
                npy_bytes(&[nv, 3], &vertices).map_err(enc)?,
            ),
            (
                format!("part{k}_triangles"),
                npy_bytes(&[nf, 3], part.mesh.triangles.as_flattened()).map_err(enc)?,
            ),
            (
                format!("part{k}_points"),
                npy_bytes(&[np, 6], points.as_flattened()).map_err(enc)?,
            ),
        ]);
    }
    let contacts: Vec<f64> = record
        .plan
        .contacts
        .iter()
        .flatten()
        .flatten()
        .flat_map(|c| ContactTarget::to_row(c.as_ref()))
        .collect();
    entries.push((
        "contacts".into(),
        npy_bytes(&[s, p, 5, CONTACT_LEN as u64], &contacts).map_err(enc)?,
    ));
    for (k, stage) in record.plan.stages.iter().enumerate() {
        let states: Vec<f64> = stage
            .states
            .iter()
            .flatten()
            .flatten()
            .flat_map(|f| {
                let mut row = Vec::with_capacity(STATE_LEN);
                row.extend(f.start.to_array());
                row.extend(f.end.to_array());
                row.extend([f.contact, f.near]);
                row
            })
            .collect();
        let samples = stage.times.len() as u64;
        entries.extend([
            (
                format!("stage{k}_times"),
                npy_bytes(&[samples], &stage.times).map_err(enc)?,
            ),
            (
                format!("stage{k}_states"),
                npy_bytes(&[samples, p, 5, STATE_LEN as u64], &states).map_err(enc)?,
            ),
        ]);
    }
    let control: Vec<f64> = record.control().iter().flat_map(HandParams::to_array).collect();
    entries.push((
        "control".into(),
        npy_bytes(&[p, CONTROL_LEN as u64], &control).map_err(enc)?,
    ));
    write_npz(path, entries)
}

/// An `.npz` being read array by array, with its path for errors.
pub(crate) struct Reader<R> {
    archive: zip::ZipArchive<R>,
    path: std::path::PathBuf,
}

impl Reader<std::io::BufReader<std::fs::File>> {
    pub(crate) fn open(path: &Path) -> Result<Self, Error> {
        Ok(Reader {
            archive: open_npz(path)?,
            path: path.to_path_buf(),
        })
    }
}

impl<R: Read + Seek> Reader<R> {
    fn missing(&self, key: &str) -> Error {
        Error::invalid(&self.path, format!("array `{key}`"), "is missing")
    }

    /// A float array of the given shape (`None`: any length on that axis).
    pub(crate) fn floats(&mut self, key: &str, shape: &[Option<u64>]) -> Result<Shaped<f64>, Error> {
        let array = read_array(&mut self.archive, &self.path, key)?.ok_or_else(|| self.missing(key))?;
        expect_shape(&self.path, key, &array, shape)?;
        Ok((array.shape.clone(), floats(array)))
    }

    /// A 0-d float.
    pub(crate) fn scalar(&mut self, key: &str) -> Result<f64, Error> {
        Ok(self.floats(key, &[])?.1[0])
    }

    fn ints(&mut self, key: &str, shape: &[Option<u64>]) -> Result<Vec<i64>, Error> {
        let array = read_array(&mut self.archive, &self.path, key)?.ok_or_else(|| self.missing(key))?;
        expect_shape(&self.path, key, &array, shape)?;
        ints(&self.path, key, array)
    }

    fn indices(&mut self, key: &str, shape: &[Option<u64>]) -> Result<Vec<usize>, Error> {
        self.ints(key, shape)?
            .into_iter()
            .map(|v| {
                usize::try_from(v)
                    .map_err(|_| Error::invalid(&self.path, format!("array `{key}`"), format!("{v} is not an index")))
            })
            .collect()
    }

    /// One string (`count` `None`) or `count` of them.
    pub(crate) fn strings(&mut self, key: &str, count: Option<u64>) -> Result<Vec<String>, Error> {
        let (shape, values) =
            read_typed::<String, _>(&mut self.archive, &self.path, key)?.ok_or_else(|| self.missing(key))?;
        let ok = match count {
            None => shape.is_empty(),
            Some(n) => shape == [n],
        };
        if !ok {
            return Err(Error::invalid(
                &self.path,
                format!("array `{key}`"),
                format!("expected {} strings, found shape {shape:?}", count.unwrap_or(1)),
            ));
        }
        Ok(values)
    }

    /// MANO's parameters of every frame from `hand_pose` `[T, 48]` and `hand_trans`
    /// `[T, 3]` (the layout of both the dataset and `write_params`).
    pub(crate) fn hand_params(&mut self) -> Result<Vec<HandParams>, Error> {
        let (shape, pose) = self.floats("hand_pose", &[None, Some(NUM_POSE as u64)])?;
        let (_, trans) = self.floats("hand_trans", &[Some(shape[0]), Some(3)])?;
        Ok(pose
            .chunks_exact(NUM_POSE)
            .zip(trans.chunks_exact(3))
            .map(|(pose, w)| HandParams {
                pose: pose.try_into().expect("chunks of 48"),
                wrist: DVec3::new(w[0], w[1], w[2]),
            })
            .collect())
    }

    fn seed(&mut self, key: &str) -> Result<Option<u64>, Error> {
        match read_typed::<u64, _>(&mut self.archive, &self.path, key)? {
            None => Ok(None),
            Some((shape, values)) if shape.is_empty() => Ok(Some(values[0])),
            Some((shape, _)) => Err(Error::invalid(
                &self.path,
                format!("array `{key}`"),
                format!("expected a scalar, found shape {shape:?}"),
            )),
        }
    }
}

/// Reads a demonstration written by [`write_demo`]; a file of another layout, a
/// missing array or a wrong shape is an [`Error::Invalid`] naming the array.
pub fn read_demo(path: &Path) -> Result<DemoRecord, Error> {
    let mut r = Reader::open(path)?;
    let version = r.ints("format_version", &[])?[0];
    if version != DEMO_FORMAT_VERSION {
        return Err(Error::invalid(
            path,
            "array `format_version`",
            format!("is {version}; this cams reads version {DEMO_FORMAT_VERSION}"),
        ));
    }
    let category_name = r.strings("category", None)?.remove(0);
    let category = Category::from_name(&category_name)
        .ok_or_else(|| Error::invalid(path, "array `category`", format!("unknown category `{category_name}`")))?;
    let meta = DemoMeta {
        category,
        instance_seed: r.seed("instance_seed")?,
        variation_seed: r.seed("variation_seed")?,
        style: r.strings("style", None)?.remove(0),
        penetration_percent: r.scalar("penetration_percent")?,
        contact_movement: r.scalar("contact_movement")?,
        articulation: r.scalar("articulation")?,
    };
    let fps = r.scalar("fps")?;
    let hand_params: Vec<HandParams> = r.hand_params()?;
    let t = hand_params.len() as u64;
    let (_, keypoints) = r.floats("keypoints", &[Some(t), Some(NUM_KEYPOINTS as u64), Some(3)])?;
    let keypoints = keypoints
        .chunks_exact(NUM_KEYPOINTS * 3)
        .map(|c| std::array::from_fn(|k| DVec3::new(c[3 * k], c[3 * k + 1], c[3 * k + 2])))
        .collect();
    let stage_end_frames = r.indices("stage_end_frames", &[None])?;
    let s = stage_end_frames.len() as u64;
    let (shape, poses) = r.floats("part_poses", &[Some(t), None, Some(7)])?;
    let p = shape[1];
    if p == 0 {
        return Err(Error::invalid(path, "array `part_poses`", "has no parts"));
    }
    let part_names = r.strings("part_names", Some(p))?;
    let j = p - 1;
    let (_, joint_values) = r.floats("joint_values", &[Some(t), Some(j)])?;
    let j_len = j as usize;
    let object_states = poses
        .chunks_exact(7 * p as usize)
        .enumerate()
        .map(|(f, pose)| ObjectState {
            world_from_root: rigid_from_array(pose[..7].try_into().expect("7 numbers")),
            joint_values: joint_values[f * j_len..(f + 1) * j_len].to_vec(),
        })
        .collect();
    let mut parts = Vec::with_capacity(p as usize);
    for (k, name) in part_names.into_iter().enumerate() {
        let (_, vertices) = r.floats(&format!("part{k}_vertices"), &[None, Some(3)])?;
        let triangles: Vec<u32> = r
            .indices(&format!("part{k}_triangles"), &[None, Some(3)])?
            .into_iter()
            .map(|i| i as u32)
            .collect();
        parts.push(
            part_from_arrays(name, &vertices, &triangles).map_err(|m| Error::invalid(path, format!("part {k}"), m))?,
        );
    }
    let joint_names = r.strings("joint_names", Some(j))?;
    let joint_kinds = r.strings("joint_kind", Some(j))?;
    let parent_child = r.indices("joint_parent_child", &[Some(j), Some(2)])?;
    let (_, axes) = r.floats("joint_axis", &[Some(j), Some(3)])?;
    let (_, pivots) = r.floats("joint_pivot", &[Some(j), Some(3)])?;
    let (_, limits) = r.floats("joint_limits", &[Some(j), Some(2)])?;
    let (_, rests) = r.floats("joint_rest", &[Some(j), Some(7)])?;
    let v3 = |a: &[f64], i: usize| DVec3::new(a[3 * i], a[3 * i + 1], a[3 * i + 2]);
    let mut joints = Vec::with_capacity(j as usize);
    for (i, (name, kind)) in joint_names.into_iter().zip(&joint_kinds).enumerate() {
        let kind = joint_kind_from(kind, v3(&axes, i), v3(&pivots, i), [limits[2 * i], limits[2 * i + 1]])
            .map_err(|m| Error::invalid(path, "array `joint_kind`", m))?;
        joints.push(Joint {
            name,
            parent: parent_child[2 * i],
            child: parent_child[2 * i + 1],
            kind,
            parent_from_child_rest: rigid_from_array(rests[7 * i..7 * i + 7].try_into().expect("7 numbers")),
        });
    }
    let object = ArticulatedObject {
        category: Some(category),
        parts,
        joints,
    };
    let mut part_points = Vec::with_capacity(p as usize);
    for k in 0..p {
        let (_, points) = r.floats(&format!("part{k}_points"), &[None, Some(6)])?;
        part_points.push(
            points
                .chunks_exact(6)
                .map(|c| c.try_into().expect("rows of 6"))
                .collect(),
        );
    }
    let (_, rows) = r.floats("contacts", &[Some(s), Some(p), Some(5), Some(CONTACT_LEN as u64)])?;
    let fingers = |rows: &[f64]| -> [Option<ContactTarget>; 5] {
        // Read as stored (`ContactTarget::from_row` renormalizes the normal).
        std::array::from_fn(|f| {
            let row = &rows[f * CONTACT_LEN..(f + 1) * CONTACT_LEN];
            (row[0] > 0.5).then(|| ContactTarget {
                npcs: DVec3::new(row[1], row[2], row[3]),
                normal_npcs: DVec3::new(row[4], row[5], row[6]),
            })
        })
    };
    let contacts = rows
        .chunks_exact(p as usize * 5 * CONTACT_LEN)
        .map(|transition| transition.chunks_exact(5 * CONTACT_LEN).map(fingers).collect())
        .collect();
    let mut stages = Vec::with_capacity(s as usize);
    for k in 0..s {
        let (shape, times) = r.floats(&format!("stage{k}_times"), &[None])?;
        let (_, states) = r.floats(
            &format!("stage{k}_states"),
            &[Some(shape[0]), Some(p), Some(5), Some(STATE_LEN as u64)],
        )?;
        let states = states
            .chunks_exact(p as usize * 5 * STATE_LEN)
            .map(|sample| {
                sample
                    .chunks_exact(5 * STATE_LEN)
                    .map(|part| {
                        std::array::from_fn(|f| {
                            let v = &part[f * STATE_LEN..(f + 1) * STATE_LEN];
                            FingerState {
                                start: embedding_from(&v[..EMBEDDING_LEN]),
                                end: embedding_from(&v[EMBEDDING_LEN..2 * EMBEDDING_LEN]),
                                contact: v[2 * EMBEDDING_LEN],
                                near: v[2 * EMBEDDING_LEN + 1],
                            }
                        })
                    })
                    .collect()
            })
            .collect();
        stages.push(StagePlan { times, states });
    }
    let record = DemoRecord {
        meta,
        object,
        trajectory: ObjectTrajectory {
            fps,
            stage_end_frames,
            states: object_states,
        },
        hand_params,
        keypoints,
        plan: CamsPlan {
            num_parts: p as usize,
            contacts,
            stages,
        },
        part_points,
    };
    record.check().map_err(|m| Error::invalid(path, "demonstration", m))?;
    Ok(record)
}

#[cfg(test)]
mod tests {
    use super::*;
    use cams_core::hand::Hand;
    use cams_core::plan::FingerEmbedding;

    fn record(category: Category) -> DemoRecord {
        let object = cams_shapes::generate(category, 3, &cams_shapes::Overrides::default());
        let hand = Hand::open();
        let frames = 7;
        let mut states = Vec::new();
        let mut hand_params = Vec::new();
        for f in 0..frames {
            let mut state = object.rest_state(Rigid::new(
                glam::DQuat::from_rotation_y(0.1 * f as f64),
                DVec3::new(0.01 * f as f64, 0.0, 0.3),
            ));
            state.joint_values.iter_mut().for_each(|v| *v = 0.05 * f as f64);
            states.push(state);
            let mut params = HandParams::flat(DVec3::new(0.1, 0.2 + 0.01 * f as f64, 0.0));
            params.set_joint(0, DVec3::new(0.3, -0.2, 0.1 * f as f64));
            params.set_joint(4, DVec3::new(0.0, 0.0, 0.4));
            hand_params.push(params);
        }
        let p = object.parts.len();
        // Irrational-looking numbers and an unnormalized direction: exactness must not
        // depend on values that survive any rounding.
        let embedding = |x: f64| FingerEmbedding {
            tip_offset: DVec3::new(x / 7.0, -x / 3.0, 1e-17),
            directions: [
                DVec3::new(0.6, 0.8, 1e-9),
                DVec3::X,
                DVec3::new(0.1, 0.2, 0.3),
                DVec3::ZERO,
            ],
        };
        let contact = ContactTarget {
            npcs: DVec3::new(0.1, 1.0 / 3.0, 0.9),
            normal_npcs: DVec3::new(0.0, 0.6, 0.8000000000000002),
        };
        let stages = [2usize, frames - 1]
            .iter()
            .map(|_| StagePlan {
                times: vec![0.0, 0.37, 1.0],
                states: (0..3)
                    .map(|k| {
                        (0..p)
                            .map(|part| {
                                std::array::from_fn(|f| FingerState {
                                    start: embedding((k + part + f) as f64),
                                    end: embedding(0.5),
                                    contact: f as f64 / 4.0,
                                    near: 1.0 / 3.0,
                                })
                            })
                            .collect()
                    })
                    .collect(),
            })
            .collect();
        let mut contacts = vec![vec![[None; 5]; p]; 2];
        contacts[1][p - 1][1] = Some(contact);
        DemoRecord {
            meta: DemoMeta {
                category,
                instance_seed: Some(u64::MAX - 5),
                variation_seed: Some(12),
                style: "fingertips under the front edge".into(),
                penetration_percent: 0.123,
                contact_movement: 0.987,
                articulation: 1.0 / 3.0,
            },

            keypoints: hand_params.iter().map(|h| hand.pose(h).keypoints()).collect(),
            hand_params,
            trajectory: ObjectTrajectory {
                fps: 30.0,
                stage_end_frames: vec![2, frames - 1],
                states,
            },
            plan: CamsPlan {
                num_parts: p,
                contacts,
                stages,
            },
            part_points: object
                .parts
                .iter()
                .enumerate()
                .map(|(k, part)| cams_core::object::npcs_point_cloud(&part.mesh, 64, k as u64))
                .collect(),
            object,
        }
    }

    #[test]
    fn a_demonstration_reads_back_exactly_and_writes_the_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        for category in [Category::Laptop, Category::Kettle] {
            let original = record(category);
            let path = dir.path().join(format!("{}.npz", category.name()));
            write_demo(&path, &original).unwrap();
            let back = read_demo(&path).unwrap();
            assert_eq!(back, original);
            let again = dir.path().join("again.npz");
            write_demo(&again, &back).unwrap();
            assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&again).unwrap());
        }
    }

    #[test]
    fn the_arrays_have_the_documented_shapes_and_meaning() {
        let dir = tempfile::tempdir().unwrap();
        let original = record(Category::Laptop);
        let path = dir.path().join("d.npz");
        write_demo(&path, &original).unwrap();
        let mut archive = open_npz(&path).unwrap();
        let shape = |archive: &mut zip::ZipArchive<_>, key: &str| read_array(archive, &path, key).unwrap().unwrap();
        assert_eq!(shape(&mut archive, "contacts").shape, [2, 2, 5, 7]);
        assert_eq!(shape(&mut archive, "stage1_states").shape, [3, 2, 5, 32]);
        assert_eq!(shape(&mut archive, "part1_points").shape, [64, 6]);
        let poses = shape(&mut archive, "part_poses");
        assert_eq!(poses.shape, [7, 2, 7]);
        // The lid's pose on frame 3 is the object's, as translation + quaternion xyzw.
        let lid = original.object.part_poses(&original.trajectory.states[3])[1];
        assert_eq!(floats(poses)[(3 * 2 + 1) * 7..(3 * 2 + 2) * 7], rigid_to_array(&lid));
        // Control: the frame-0 hand seen from each part; putting it back in the world
        // gives the frame-0 keypoints.
        let control = floats(shape(&mut archive, "control"));
        let hand = Hand::open();
        for (k, pose) in original
            .object
            .part_poses(&original.trajectory.states[0])
            .iter()
            .enumerate()
        {
            let local = HandParams::from_array(control[k * 51..(k + 1) * 51].try_into().unwrap());
            let world = ride_with(&local, &Rigid::IDENTITY, pose);
            let a = hand.pose(&world).keypoints();
            for (x, y) in a.iter().zip(&original.keypoints[0]) {
                assert!((*x - *y).length() < 1e-12);
            }
        }
        // The contact row of the lid's index finger at the second transition.
        let rows = floats(shape(&mut archive, "contacts"));
        let at = ((2 + 1) * 5 + 1) * 7;
        assert_eq!(rows[at], 1.0);
        assert_eq!(rows[at + 2], 1.0 / 3.0);
    }

    #[test]
    fn a_wrong_file_names_the_array() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.npz");
        let mut original = record(Category::Laptop);
        write_demo(&path, &original).unwrap();
        // Drop one array by rewriting the archive without it.
        let mut archive = open_npz(&path).unwrap();
        let mut entries = Vec::new();
        for i in 0..archive.len() {
            let mut f = archive.by_index(i).unwrap();
            let name = f.name().unwrap().trim_end_matches(".npy").to_string();
            let mut bytes = Vec::new();
            f.read_to_end(&mut bytes).unwrap();
            if name != "stage1_times" {
                entries.push((name, bytes));
            }
        }
        let broken = dir.path().join("broken.npz");
        write_npz(&broken, entries).unwrap();
        let err = read_demo(&broken).unwrap_err();
        assert!(
            err.is_input_error() && err.to_string().contains("`stage1_times`: is missing"),
            "{err}"
        );
        // A record whose pieces disagree is refused before anything is written.
        original.keypoints.pop();
        let err = write_demo(&dir.path().join("bad.npz"), &original).unwrap_err();
        assert!(err.to_string().contains("keypoint frames"), "{err}");
        assert!(!dir.path().join("bad.npz").exists());
    }

    #[test]
    fn numbers_no_motion_could_have_are_refused_naming_the_array() {
        let original = record(Category::Laptop);
        assert_eq!(original.check(), Ok(()));
        type Edit = fn(&mut DemoRecord);
        let cases: [(Edit, &str); 6] = [
            (
                |r| r.hand_params[3].pose[4] = f64::NAN,
                "`hand_pose` / `hand_trans`, frame 3: holds",
            ),
            (|r| r.hand_params[2].pose[3] = 1e300, "frame 2: joint 1 turns"),
            (|r| r.hand_params[1].wrist.x = 1e30, "frame 1: [1e30"),
            (|r| r.trajectory.fps = 0.0, "`fps` is 0e0"),
            (|r| r.trajectory.states[5].joint_values[0] = 100.0, "outside its limits"),
            (|r| r.part_points[0][0][2] = f64::NAN, "`part0_points`"),
        ];
        for (edit, needle) in cases {
            let mut r = original.clone();
            edit(&mut r);
            let e = r.check().unwrap_err();
            assert!(e.contains(needle), "`{needle}` not in {e}");
        }
    }
}
