//! Pen, Mov and Art (paper 5.2; details in the reference implementation).

use cams_core::hand::Hand;
use cams_core::object::{ArticulatedObject, JointKind, ObjectState, Rigid};
use cams_core::sequence::{ManipulationSequence, SUMMARY_METRICS};
use cams_core::so3;
use std::borrow::Cow;

use cams_geom::{BuildQuality, MeshBvh};
use glam::{DMat3, DVec3};

use crate::nnls::{Columns, nnls};

/// The metrics' settings; the defaults are the reference implementation's.
#[derive(Clone, Debug, PartialEq)]
pub struct EvalConfig {
    /// A hand vertex deeper than this inside a part penetrates, metres (5 mm).
    pub penetration_depth_m: f64,
    /// A hand vertex within this of a part (or inside it) touches it, metres (2 mm).
    pub contact_distance_m: f64,
    /// Friction coefficient of the cone edges (0.35).
    pub friction: f64,
    /// Object points within this above the frame-0 lowest height rest on the table (5 mm).
    pub table_margin_m: f64,
    /// Points along a hinge carrying free force pairs (11).
    pub hinge_points: usize,
    /// A Mov frame passes when the relative residual is below this (0.01).
    pub mov_residual: f64,
    /// An Art frame passes when both parts' normalised torque exceeds this (0.3).
    pub art_threshold: f64,
    /// Gravity, m/s^2.
    pub gravity: DVec3,
    /// A joint moving less than this per frame (radians or metres) is at rest.
    pub motion_epsilon: f64,
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            penetration_depth_m: 0.005,
            contact_distance_m: 0.002,
            friction: 0.35,
            table_margin_m: 0.005,
            hinge_points: 11,
            mov_residual: 0.01,
            art_threshold: 0.3,
            gravity: DVec3::new(0.0, -9.81, 0.0),
            motion_epsilon: 1e-5,
        }
    }
}

/// One frame's numbers.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct FrameReport {
    /// Percentage of hand vertices deeper than the threshold inside any part.
    pub penetration_percent: f64,
    /// The deepest hand vertex, metres (0 when none is inside).
    pub max_depth_m: f64,
    /// Hand vertices touching the object.
    pub contacts: usize,
    /// Percentage of hand vertices deeper than the threshold below the table (the
    /// object's lowest point at frame 0), which Pen does not count.
    pub table_penetration_percent: f64,
    /// The deepest hand vertex below the table, metres (0 when none is).
    pub table_depth_m: f64,
    /// Mov's relative residual, for the frames Mov judges (all but the first and last).
    pub mov_residual: Option<f64>,
    /// Whether Mov passes on this frame.
    pub mov_pass: Option<bool>,
    /// Whether Art passes on this frame (only frames where a joint moves).
    pub art_pass: Option<bool>,
}

/// A sequence's metrics: the summary and the per-frame series.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize))]
pub struct Report {
    /// Number of frames.
    pub frames: usize,
    /// Pen: penetrating hand vertices, percent, averaged over frames. Lower is better.
    pub penetration_percent: f64,
    /// The deepest penetration over the sequence, metres.
    pub max_penetration_m: f64,
    /// Mov: fraction of judged frames whose motion the contacts can explain. Higher is better.
    pub contact_movement: f64,
    /// Art: fraction of moving frames whose contacts drive the joint. 1 for rigid objects.
    pub articulation: f64,
    /// Not one of the paper's metrics: hand vertices deeper than the threshold below the
    /// table, percent, averaged over frames (Pen counts only the parts).
    pub table_penetration_percent: f64,
    /// The deepest hand vertex below the table over the sequence, metres.
    pub max_table_depth_m: f64,
    /// Per frame.
    pub per_frame: Vec<FrameReport>,
}

impl Report {
    /// A plain-text table: the summary, then one line per frame.
    pub fn to_table(&self) -> String {
        let mut s = format!(
            "frames {}  Pen {:.3} %  max depth {:.2} mm  Mov {:.3}  Art {:.3}  (below the table {:.3} %, {:.2} mm)\n",
            self.frames,
            self.penetration_percent,
            self.max_penetration_m * 1e3,
            self.contact_movement,
            self.articulation,
            self.table_penetration_percent,
            self.max_table_depth_m * 1e3
        );
        s.push_str("frame    pen %  depth mm  contacts  mov residual  mov  art\n");
        let flag = |b: Option<bool>| match b {
            Some(true) => "yes",
            Some(false) => "no",
            None => "-",
        };
        for (i, f) in self.per_frame.iter().enumerate() {
            s.push_str(&format!(
                "{i:>5} {:>8.3} {:>9.2} {:>9} {:>13} {:>4} {:>4}\n",
                f.penetration_percent,
                f.max_depth_m * 1e3,
                f.contacts,
                f.mov_residual.map_or("-".to_string(), |r| format!("{r:.2e}")),
                flag(f.mov_pass),
                flag(f.art_pass)
            ));
        }
        s
    }

    /// Stores the report in the sequence it scores, replacing what it held: the summary
    /// ([`SUMMARY_METRICS`]) and the per-frame `penetration_percent` (the viewer draws depths and contacts from
    /// the geometry itself). A written sequence then carries its scores.
    pub fn store_in(&self, seq: &mut ManipulationSequence) {
        let values = [
            self.penetration_percent,
            self.max_penetration_m,
            self.contact_movement,
            self.articulation,
            self.table_penetration_percent,
            self.max_table_depth_m,
        ];
        seq.summary_metrics = SUMMARY_METRICS
            .iter()
            .zip(values)
            .map(|(name, value)| (name.to_string(), value))
            .collect();
        let pen = self.per_frame.iter().map(|f| f.penetration_percent).collect();
        seq.frame_metrics = [("penetration_percent".to_string(), pen)].into_iter().collect();
    }
}

/// A part's geometry and mass properties (the reference's: unit mass per mesh vertex).
struct PartModel<'a> {
    bvh: Cow<'a, MeshBvh>,
    mass: f64,
    /// Centre of mass, part frame.
    com: DVec3,
    /// Inertia about the centre of mass, part frame.
    inertia: DMat3,
    /// Radius of gyration: scales torques to the units of forces.
    length: f64,
}

impl<'a> PartModel<'a> {
    fn new(mesh: &cams_core::mesh::TriMesh, bvh: Cow<'a, MeshBvh>) -> Self {
        let n = mesh.vertices.len().max(1) as f64;
        let com = mesh.vertices.iter().copied().sum::<DVec3>() / n;
        let mut inertia = DMat3::ZERO;
        for v in &mesh.vertices {
            let r = *v - com;
            inertia += DMat3::from_diagonal(DVec3::splat(r.length_squared())) - outer(r, r);
        }
        let length = (inertia.x_axis.x + inertia.y_axis.y + inertia.z_axis.z)
            .max(1e-12)
            .sqrt()
            / n.sqrt();
        Self {
            bvh,
            mass: n,
            com,
            inertia,
            length: length.max(1e-3),
        }
    }
}

fn outer(a: DVec3, b: DVec3) -> DMat3 {
    DMat3::from_cols(a * b.x, a * b.y, a * b.z)
}

/// Two unit tangents of a normal.
fn tangents(n: DVec3) -> (DVec3, DVec3) {
    let helper = if n.x.abs() < 0.9 { DVec3::X } else { DVec3::Y };
    let t1 = n.cross(helper).normalize();
    (t1, n.cross(t1))
}

/// A hand vertex touching a part: where and with which outward normal (world).
#[derive(Clone, Copy, Debug)]
struct Contact {
    part: usize,
    point: DVec3,
    normal: DVec3,
}

/// Reusable buffers of [`frame_contacts`]: the vertices near a part, in its frame, and
/// their indices.
#[derive(Default)]
struct FrameScratch {
    local: Vec<DVec3>,
    index: Vec<usize>,
}

/// Per frame: penetration numbers and contacts.
fn frame_contacts(
    parts: &[PartModel<'_>],
    poses: &[Rigid],
    hand: &[DVec3],
    config: &EvalConfig,
    scratch: &mut FrameScratch,
) -> (FrameReport, Vec<Contact>) {
    // Per vertex, its deepest signed distance into any part; only depths and distances
    // under the contact distance matter, so a vertex outside a part and beyond that
    // distance keeps infinity there (its exact distance would change nothing).
    let mut deepest = vec![f64::INFINITY; hand.len()];
    let mut contacts = Vec::new();
    let FrameScratch { local, index } = scratch;
    let contact_m = config.contact_distance_m.max(0.0);
    let margin = DVec3::splat(contact_m);
    for (k, (part, pose)) in parts.iter().zip(poses).enumerate() {
        let part_from_world = pose.inverse();
        let (lo, hi) = part.bvh.bounds();
        let (lo, hi) = (lo - margin, hi + margin);
        local.clear();
        index.clear();
        for (i, v) in hand.iter().enumerate() {
            let p = part_from_world.transform_point(*v);
            // Beyond the part's box by more than the contact distance a vertex is outside
            // the part and touches nothing: no query (most of the hand, most frames).
            if p.cmpge(lo).all() && p.cmple(hi).all() {
                local.push(p);
                index.push(i);
            }
        }
        for (&i, p) in index.iter().zip(local.iter()) {
            // Inside: the signed distance (its depth); outside: the distance when near.
            // (Single bounded searches: most miss, and a miss gains nothing from a batch's
            // seeding.)
            let d = if part.bvh.contains_point(*p) {
                part.bvh.signed_distance(*p)
            } else if let Some(hit) = part.bvh.closest_point_within(*p, contact_m) {
                hit.distance
            } else {
                continue;
            };
            deepest[i] = deepest[i].min(d);
            if d < config.contact_distance_m
                && let Some(cp) = part.bvh.closest_point(*p)
            {
                contacts.push(Contact {
                    part: k,
                    point: pose.transform_point(cp.point),
                    normal: pose.transform_vector(cp.normal).normalize_or_zero(),
                });
            }
        }
    }
    let penetrating = deepest.iter().filter(|d| **d < -config.penetration_depth_m).count();
    let max_depth = deepest.iter().fold(0.0f64, |m, d| m.max(-d));
    (
        FrameReport {
            penetration_percent: 100.0 * penetrating as f64 / hand.len().max(1) as f64,
            max_depth_m: max_depth,
            contacts: contacts.len(),
            // Set by the caller, which knows the table.
            table_penetration_percent: 0.0,
            table_depth_m: 0.0,
            mov_residual: None,
            mov_pass: None,
            art_pass: None,
        },
        contacts,
    )
}

/// Where one part rests on another: vertices of part `l` within the contact distance of
/// part `k` (k < l), with `k`'s outward normal. A closed lid lies on its base this way.
#[derive(Clone, Copy, Debug)]
struct PartContact {
    lower: usize,
    upper: usize,
    point: DVec3,
    normal: DVec3,
}

fn part_contacts(
    object: &ArticulatedObject,
    parts: &[PartModel<'_>],
    poses: &[Rigid],
    config: &EvalConfig,
) -> Vec<PartContact> {
    let mut out = Vec::new();
    for k in 0..parts.len() {
        let k_from_world = poses[k].inverse();
        for l in k + 1..parts.len() {
            for v in part_vertices(object, l) {
                let p = k_from_world.transform_point(poses[l].transform_point(*v));
                if let Some(cp) = parts[k].bvh.closest_point_within(p, config.contact_distance_m) {
                    out.push(PartContact {
                        lower: k,
                        upper: l,
                        point: poses[k].transform_point(cp.point),
                        normal: poses[k].transform_vector(cp.normal).normalize_or_zero(),
                    });
                }
            }
        }
    }
    out
}

/// Linear and angular acceleration of each part at frame `f` (central differences).
fn required_wrench(parts: &[PartModel<'_>], poses: [&[Rigid]; 3], fps: f64, k: usize) -> (DVec3, DVec3) {
    let [prev, now, next] = poses;
    let c = |p: &Rigid| p.transform_point(parts[k].com);
    let a = (c(&next[k]) - 2.0 * c(&now[k]) + c(&prev[k])) * fps * fps;
    let omega = |a: &Rigid, b: &Rigid| so3::log(b.rotation_matrix() * a.rotation_matrix().transpose()) * fps;
    let w0 = omega(&prev[k], &now[k]);
    let w1 = omega(&now[k], &next[k]);
    let alpha = (w1 - w0) * fps;
    let w = (w0 + w1) * 0.5;
    let r = now[k].rotation_matrix();
    let inertia = r * parts[k].inertia * r.transpose();
    (a, inertia * alpha + w.cross(inertia * w))
}

/// The Mov test of one frame: the relative residual of the best non-negative
/// combination of contact, table and hinge forces against the parts' motion.
#[allow(clippy::too_many_arguments)]
fn mov_frame(
    object: &ArticulatedObject,
    parts: &[PartModel<'_>],
    poses: [&[Rigid]; 3],
    contacts: &[Contact],
    resting: &[PartContact],
    table_height: f64,
    fps: f64,
    config: &EvalConfig,
) -> f64 {
    let now = poses[1];
    let rows = 6 * parts.len();
    let mut a = Columns::new(rows);
    let mut column = vec![0.0; rows];
    // A force `d` at world point `p` on part `k` (added into `column`).
    let add = |column: &mut [f64], k: usize, p: DVec3, d: DVec3| {
        let part = &parts[k];
        let com = now[k].transform_point(part.com);
        let torque = (p - com).cross(d);
        for i in 0..3 {
            column[6 * k + i] += d[i] / part.mass;
            column[6 * k + 3 + i] += torque[i] / (part.mass * part.length);
        }
    };
    let mu = config.friction;
    let mut push_cone = |a: &mut Columns, k: usize, p: DVec3, push: DVec3| {
        let (t1, t2) = tangents(push);
        for d in [push + t1 * mu, push - t1 * mu, push + t2 * mu, push - t2 * mu] {
            column.iter_mut().for_each(|c| *c = 0.0);
            add(&mut column, k, p, d);
            a.push(&column);
        }
    };
    for c in contacts {
        push_cone(&mut a, c.part, c.point, -c.normal);
    }
    // Parts resting on each other: a friction cone on the upper part along the lower
    // part's normal, and the opposite force on the lower part.
    for c in resting {
        let (t1, t2) = tangents(c.normal);
        for d in [
            c.normal + t1 * mu,
            c.normal - t1 * mu,
            c.normal + t2 * mu,
            c.normal - t2 * mu,
        ] {
            let mut col = vec![0.0; rows];
            add(&mut col, c.upper, c.point, d);
            add(&mut col, c.lower, c.point, -d);
            a.push(&col);
        }
    }
    for (k, pose) in now.iter().enumerate() {
        for v in part_vertices(object, k) {
            let w = pose.transform_point(*v);
            if w.y <= table_height + config.table_margin_m {
                push_cone(&mut a, k, w, DVec3::Y);
            }
        }
    }
    // Free force pairs along each hinge: +d on the child, -d on the parent.
    for joint in &object.joints {
        let (axis, pivot) = match &joint.kind {
            JointKind::Revolute { axis, pivot, .. } => (*axis, *pivot),
            _ => continue,
        };
        let world_axis = now[joint.parent].transform_vector(axis);
        let world_pivot = now[joint.parent].transform_point(pivot);
        let (lo, hi) = extent_along(object, now, joint.child, world_pivot, world_axis);
        for s in 0..config.hinge_points {
            let t = lo + (hi - lo) * s as f64 / (config.hinge_points.max(2) - 1) as f64;
            let p = world_pivot + world_axis * t;
            for d in [DVec3::X, DVec3::NEG_X, DVec3::Y, DVec3::NEG_Y, DVec3::Z, DVec3::NEG_Z] {
                let mut col = vec![0.0; rows];
                add(&mut col, joint.child, p, d);
                add(&mut col, joint.parent, p, -d);
                a.push(&col);
            }
        }
    }
    let mut b = vec![0.0; rows];
    for (k, part) in parts.iter().enumerate() {
        let (acc, torque) = required_wrench(parts, poses, fps, k);
        let force = acc - config.gravity;
        let torque = torque / (part.mass * part.length);
        for i in 0..3 {
            b[6 * k + i] = force[i];
            b[6 * k + 3 + i] = torque[i];
        }
    }
    let norm = b.iter().map(|v| v * v).sum::<f64>().sqrt().max(1e-12);
    if a.is_empty() {
        return 1.0;
    }
    nnls(&a, &b, 1e-10).residual / norm
}

fn part_vertices(object: &ArticulatedObject, k: usize) -> &[DVec3] {
    &object.parts[k].mesh.vertices
}

/// The span of a part's vertices along a world line (pivot + t axis).
fn extent_along(object: &ArticulatedObject, poses: &[Rigid], k: usize, pivot: DVec3, axis: DVec3) -> (f64, f64) {
    part_vertices(object, k)
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
            let t = (poses[k].transform_point(*v) - pivot).dot(axis);
            (lo.min(t), hi.max(t))
        })
}

/// The Art test of one moving frame for the revolute joint `ji`.
#[allow(clippy::too_many_arguments)]
fn art_frame(
    object: &ArticulatedObject,
    parts: &[PartModel<'_>],
    poses: &[Rigid],
    ji: usize,
    direction: f64,
    contacts: &[Contact],
    table_height: f64,
    config: &EvalConfig,
) -> bool {
    let joint = &object.joints[ji];
    let JointKind::Revolute { axis, pivot, .. } = &joint.kind else {
        return true;
    };
    let u = poses[joint.parent].transform_vector(*axis);
    let h = poses[joint.parent].transform_point(*pivot);
    let torque = |p: DVec3, f: DVec3| (p - h).cross(f).dot(u);
    // The child turns with `direction` relative to the parent; the parent the other way.
    [(joint.child, direction), (joint.parent, -direction)]
        .iter()
        .all(|&(k, sign)| {
            let vertices = part_vertices(object, k);
            let mean_distance = vertices
                .iter()
                .map(|v| {
                    let r = poses[k].transform_point(*v) - h;
                    (r - u * r.dot(u)).length()
                })
                .sum::<f64>()
                / vertices.len().max(1) as f64;
            let com = poses[k].transform_point(parts[k].com);
            let mut best = torque(com, config.gravity.normalize()) * sign;
            for c in contacts.iter().filter(|c| c.part == k) {
                best = best.max(torque(c.point, -c.normal) * sign);
            }
            for v in vertices {
                let w = poses[k].transform_point(*v);
                if w.y <= table_height + config.table_margin_m {
                    best = best.max(torque(w, DVec3::Y) * sign);
                }
            }
            best / mean_distance.max(1e-9) > config.art_threshold
        })
}

/// The metrics of an object motion with hand vertices given per frame (world, metres).
///
/// # Panics
/// As [`Evaluator::evaluate_vertices`].
pub fn evaluate_vertices(
    object: &ArticulatedObject,
    states: &[ObjectState],
    fps: f64,
    hand_vertices: &[Vec<DVec3>],
    config: &EvalConfig,
) -> Report {
    Evaluator::new(object).evaluate_vertices(states, fps, hand_vertices, config)
}

/// The metrics of a sequence, posing `hand` (the model it was made with) on every frame.
///
/// # Panics
/// As [`Evaluator::evaluate`].
pub fn evaluate(seq: &ManipulationSequence, hand: &Hand, config: &EvalConfig) -> Report {
    Evaluator::new(&seq.object).evaluate(seq, hand, config)
}

/// An object prepared for its metrics (each part's BVH and mass properties): prepared
/// once, it evaluates any number of motions of that object.
pub struct Evaluator<'a> {
    object: &'a ArticulatedObject,
    parts: Vec<PartModel<'a>>,
}

impl<'a> Evaluator<'a> {
    /// Prepares `object`, building a BVH per part ([`BuildQuality::Balanced`]: a scoring
    /// asks each part a few queries per triangle).
    pub fn new(object: &'a ArticulatedObject) -> Self {
        Self::with_parts(
            object,
            object
                .parts
                .iter()
                .map(|p| Cow::Owned(MeshBvh::with_quality(&p.mesh, BuildQuality::Balanced)))
                .collect(),
        )
    }

    /// Prepares `object` with its parts' BVHs already built (one per part, in order,
    /// each built from that part's mesh, at any [`BuildQuality`]), to share them with
    /// other work.
    ///
    /// # Panics
    /// If there is not one BVH per part.
    pub fn with_bvhs(object: &'a ArticulatedObject, bvhs: &[&'a MeshBvh]) -> Self {
        assert_eq!(bvhs.len(), object.parts.len(), "one BVH per part");
        Self::with_parts(object, bvhs.iter().map(|b| Cow::Borrowed(*b)).collect())
    }

    fn with_parts(object: &'a ArticulatedObject, bvhs: Vec<Cow<'a, MeshBvh>>) -> Self {
        let parts = object
            .parts
            .iter()
            .zip(bvhs)
            .map(|(p, bvh)| PartModel::new(&p.mesh, bvh))
            .collect();
        Self { object, parts }
    }

    /// The metrics of a sequence of this object, posing `hand` (the model it was made
    /// with) on every frame.
    ///
    /// # Panics
    /// As [`Self::evaluate_vertices`], for a sequence that fails
    /// [`ManipulationSequence::check`].
    pub fn evaluate(&self, seq: &ManipulationSequence, hand: &Hand, config: &EvalConfig) -> Report {
        let vertices: Vec<Vec<DVec3>> = seq.hand_params.iter().map(|p| hand.pose(p).vertices()).collect();
        self.evaluate_vertices(&seq.object_states, seq.fps, &vertices, config)
    }

    /// The metrics of a motion of this object with hand vertices given per frame
    /// (world, metres).
    ///
    /// # Panics
    /// If `states` and `hand_vertices` differ in length, `fps` is not positive and
    /// finite, or a state has fewer joint values than the object has joints.
    pub fn evaluate_vertices(
        &self,
        states: &[ObjectState],
        fps: f64,
        hand_vertices: &[Vec<DVec3>],
        config: &EvalConfig,
    ) -> Report {
        assert_eq!(states.len(), hand_vertices.len(), "one set of hand vertices per state");
        assert!(fps.is_finite() && fps > 0.0, "fps must be positive, found {fps}");
        let (object, parts) = (self.object, self.parts.as_slice());
        let poses: Vec<Vec<Rigid>> = states.iter().map(|s| object.part_poses(s)).collect();
        let n = states.len().min(hand_vertices.len());
        // The table is where the object's lowest point is at frame 0.
        let table_height = states.first().map_or(0.0, |first| object.lowest_point_y(first));
        let mut scratch = FrameScratch::default();
        let mut frames = Vec::with_capacity(n);
        let mut all_contacts = Vec::with_capacity(n);
        for f in 0..n {
            let hand = &hand_vertices[f];
            let (mut report, contacts) = frame_contacts(parts, &poses[f], hand, config, &mut scratch);
            let below = hand
                .iter()
                .filter(|v| table_height - v.y > config.penetration_depth_m)
                .count();
            report.table_penetration_percent = 100.0 * below as f64 / hand.len().max(1) as f64;
            report.table_depth_m = hand.iter().fold(0.0, |m, v| m.max(table_height - v.y));
            frames.push(report);
            all_contacts.push(contacts);
        }
        for f in 1..n.saturating_sub(1) {
            let residual = mov_frame(
                object,
                parts,
                [&poses[f - 1], &poses[f], &poses[f + 1]],
                &all_contacts[f],
                &part_contacts(object, parts, &poses[f], config),
                table_height,
                fps,
                config,
            );
            frames[f].mov_residual = Some(residual);
            frames[f].mov_pass = Some(residual < config.mov_residual);
            for (ji, joint) in object.joints.iter().enumerate() {
                if !matches!(joint.kind, JointKind::Revolute { .. }) {
                    continue;
                }
                let delta = states[f + 1].joint_values[ji] - states[f].joint_values[ji];
                if delta.abs() > config.motion_epsilon {
                    let pass = art_frame(
                        object,
                        parts,
                        &poses[f],
                        ji,
                        delta.signum(),
                        &all_contacts[f],
                        table_height,
                        config,
                    );
                    let previous = frames[f].art_pass.unwrap_or(true);
                    frames[f].art_pass = Some(previous && pass);
                }
            }
        }
        let fraction = |values: Vec<bool>| {
            if values.is_empty() {
                1.0
            } else {
                values.iter().filter(|v| **v).count() as f64 / values.len() as f64
            }
        };
        Report {
            frames: n,
            penetration_percent: frames.iter().map(|f| f.penetration_percent).sum::<f64>() / n.max(1) as f64,
            max_penetration_m: frames.iter().fold(0.0, |m, f| m.max(f.max_depth_m)),
            contact_movement: fraction(frames.iter().filter_map(|f| f.mov_pass).collect()),
            articulation: fraction(frames.iter().filter_map(|f| f.art_pass).collect()),
            table_penetration_percent: frames.iter().map(|f| f.table_penetration_percent).sum::<f64>()
                / n.max(1) as f64,
            max_table_depth_m: frames.iter().fold(0.0, |m, f| m.max(f.table_depth_m)),
            per_frame: frames,
        }
    }
}
