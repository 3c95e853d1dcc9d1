//! What to draw: a pure function of (sequence, frame, overlays).
//!
//! [`SceneInputs`] holds one opened sequence with what is derived from it once (the
//! shaped hand, a BVH per part, the per-frame series for the plots); [`scene`] turns it,
//! a frame and the [`Overlays`] into a [`Scene`] in world space: triangle meshes with
//! per-vertex colours, and line segments, each in the world layer (depth-tested with the
//! meshes) or the overlay layer (drawn over them, so a skeleton inside the hand shows).

use cams_core::hand::{Finger, Hand, HandModel};
use cams_core::mesh::vertex_normals;
use cams_core::object::{JointKind, Npcs, Rigid, stage_of_frame};
use cams_core::plan::CamsPlan;
use cams_core::sequence::ManipulationSequence;
use cams_geom::MeshBvh;
use glam::{DVec3, Vec3};

use crate::ViewerError;
use crate::camera::box_corners;

/// A hand vertex this close outside a part (metres) counts as touching it; the
/// project's metrics use the same 2 mm (cams-eval's contact threshold).
pub const CONTACT_DISTANCE_M: f64 = 0.002;
/// The penetration depth (metres) at which the red of a penetrating vertex saturates;
/// cams-eval counts a vertex as penetrating beyond this depth for Pen.
pub const PENETRATION_DEPTH_M: f64 = 0.005;

/// Linear RGBA colours of the scene.
pub mod colors {
    /// The hand's skin (the .glb's hand material).
    pub const SKIN: [f32; 4] = cams_io::HAND_COLOR;
    /// A hand vertex within [`super::CONTACT_DISTANCE_M`] outside the object.
    pub const CONTACT: [f32; 4] = [0.10, 0.75, 0.20, 1.0];
    /// A hand vertex just inside the object (depth near 0).
    pub const PENETRATION_SHALLOW: [f32; 4] = [1.0, 0.55, 0.55, 1.0];
    /// A hand vertex [`super::PENETRATION_DEPTH_M`] or more inside the object.
    pub const PENETRATION_DEEP: [f32; 4] = [0.85, 0.0, 0.0, 1.0];
    /// Object parts, by part index (cycled): blue-greys that read apart from each other.
    pub const PARTS: [[f32; 4]; 4] = [
        [0.45, 0.55, 0.68, 1.0],
        [0.60, 0.66, 0.78, 1.0],
        [0.40, 0.62, 0.62, 1.0],
        [0.55, 0.52, 0.70, 1.0],
    ];
    /// The ground grid.
    pub const GRID: [f32; 4] = [0.55, 0.57, 0.60, 1.0];
    /// A joint's axis.
    pub const JOINT_AXIS: [f32; 4] = [1.0, 0.55, 0.0, 1.0];
    /// A plan contact point and its normal.
    pub const PLAN_CONTACT: [f32; 4] = [0.95, 0.1, 0.85, 1.0];
    /// The skeleton's bones and keypoints, per finger (thumb first).
    pub const FINGERS: [[f32; 4]; 5] = [
        [0.90, 0.20, 0.20, 1.0],
        [0.95, 0.65, 0.10, 1.0],
        [0.20, 0.70, 0.25, 1.0],
        [0.15, 0.45, 0.90, 1.0],
        [0.60, 0.25, 0.85, 1.0],
    ];
    /// The wrist keypoint.
    pub const WRIST: [f32; 4] = [0.15, 0.15, 0.15, 1.0];
    /// Part frame axes x, y, z.
    pub const AXES: [[f32; 4]; 3] = [[0.9, 0.1, 0.1, 1.0], [0.1, 0.75, 0.1, 1.0], [0.1, 0.25, 0.95, 1.0]];
}

/// Which overlays to draw.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Overlays {
    /// The ground grid on y = 0.
    pub grid: bool,
    /// The 21 keypoints (of the posed hand) joined into a skeleton.
    pub skeleton: bool,
    /// Hand vertices touching the object in green, penetrating in red by depth.
    pub contacts: bool,
    /// The plan's contact points and normals (when the inputs carry a plan).
    pub plan_contacts: bool,
    /// Every joint's axis (revolute: the hinge line; prismatic: the slide direction).
    pub joint_axes: bool,
    /// Every part's frame as red, green, blue axes.
    pub part_frames: bool,
}

impl Default for Overlays {
    /// The grid, contact highlighting and joint axes: what the motion is judged by.
    fn default() -> Self {
        Self {
            grid: true,
            skeleton: false,
            contacts: true,
            plan_contacts: true,
            joint_axes: true,
            part_frames: false,
        }
    }
}

/// One overlay, by name (for the command line and the UI's toggles).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Overlay {
    /// [`Overlays::grid`].
    Grid,
    /// [`Overlays::skeleton`].
    Skeleton,
    /// [`Overlays::contacts`].
    Contacts,
    /// [`Overlays::plan_contacts`].
    PlanContacts,
    /// [`Overlays::joint_axes`].
    JointAxes,
    /// [`Overlays::part_frames`].
    PartFrames,
}

impl Overlay {
    /// Every overlay, in the UI's order.
    pub const ALL: [Overlay; 6] = [
        Overlay::Grid,
        Overlay::Skeleton,
        Overlay::Contacts,
        Overlay::PlanContacts,
        Overlay::JointAxes,
        Overlay::PartFrames,
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Overlay::Grid => "grid",
            Overlay::Skeleton => "skeleton",
            Overlay::Contacts => "contacts",
            Overlay::PlanContacts => "plan",
            Overlay::JointAxes => "axes",
            Overlay::PartFrames => "frames",
        }
    }

    /// The overlay with a command-line name.
    pub fn from_name(name: &str) -> Option<Overlay> {
        Overlay::ALL.into_iter().find(|o| o.name() == name)
    }

    /// A label for the UI.
    pub fn label(self) -> &'static str {
        match self {
            Overlay::Grid => "Ground grid",
            Overlay::Skeleton => "Hand skeleton (21 keypoints)",
            Overlay::Contacts => "Contact (green) / penetration (red)",
            Overlay::PlanContacts => "Plan contact points and normals",
            Overlay::JointAxes => "Joint axes",
            Overlay::PartFrames => "Part frames",
        }
    }
}

impl Overlays {
    /// Nothing at all: only the hand and the object.
    pub const NONE: Overlays = Overlays {
        grid: false,
        skeleton: false,
        contacts: false,
        plan_contacts: false,
        joint_axes: false,
        part_frames: false,
    };

    /// Whether an overlay is on.
    pub fn get(&self, overlay: Overlay) -> bool {
        match overlay {
            Overlay::Grid => self.grid,
            Overlay::Skeleton => self.skeleton,
            Overlay::Contacts => self.contacts,
            Overlay::PlanContacts => self.plan_contacts,
            Overlay::JointAxes => self.joint_axes,
            Overlay::PartFrames => self.part_frames,
        }
    }

    /// Turns an overlay on or off.
    pub fn set(&mut self, overlay: Overlay, on: bool) {
        let flag = match overlay {
            Overlay::Grid => &mut self.grid,
            Overlay::Skeleton => &mut self.skeleton,
            Overlay::Contacts => &mut self.contacts,
            Overlay::PlanContacts => &mut self.plan_contacts,
            Overlay::JointAxes => &mut self.joint_axes,
            Overlay::PartFrames => &mut self.part_frames,
        };
        *flag = on;
    }
}

/// A contact target of the CAMS plan on one frame: where a finger should touch the
/// object, and the surface normal there (world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanContact {
    /// The finger that makes the contact.
    pub finger: Finger,
    /// The contact point, world, metres.
    pub position: DVec3,
    /// The object's outward unit normal at the point, world.
    pub normal: DVec3,
}

/// Where a hand vertex is relative to the object.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum VertexContact {
    /// Farther than [`CONTACT_DISTANCE_M`] from every part.
    Free,
    /// Outside, within [`CONTACT_DISTANCE_M`] of a part.
    Touching,
    /// Inside a part, this deep (metres, positive).
    Penetrating(f64),
}

/// Per-frame numbers for the side panel's plots.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameSeries {
    /// The deepest hand vertex inside the object, millimetres (0 when none is inside).
    pub max_penetration_mm: Vec<f64>,
    /// Hand vertices inside the object.
    pub penetrating_vertices: Vec<usize>,
    /// Hand vertices touching the object (outside, within 2 mm).
    pub contact_vertices: Vec<usize>,
    /// Each joint's value per frame (degrees for revolute joints, millimetres for
    /// prismatic ones), with the joint's name and unit.
    pub joint_values: Vec<(String, &'static str, Vec<f64>)>,
}

/// One opened sequence and what is derived from it once: the shaped hand, a BVH per
/// part, and the plan's contacts when a plan is attached.
pub struct SceneInputs {
    sequence: ManipulationSequence,
    hand: Hand,
    part_bvhs: Vec<MeshBvh>,
    /// Each part's bounding box in its frame, grown by [`CONTACT_DISTANCE_M`]: hand
    /// vertices outside it are neither touching nor inside, so they skip the BVH.
    part_bounds: Vec<(DVec3, DVec3)>,
    /// The box (world) that holds the object on every frame.
    object_bounds: (Vec3, Vec3),
    /// [`Self::object_bounds`] grown to hold the hand on the first frame.
    framed_bounds: (Vec3, Vec3),
    plan_contacts: Option<Vec<Vec<PlanContact>>>,
}

/// The plan's contacts in use on each frame, in the world: a finger whose contact flag
/// holds there, at its stage's end contact (else its start's), as the synthesizer uses them.
fn plan_contacts_per_frame(sequence: &ManipulationSequence, plan: &CamsPlan) -> Vec<Vec<PlanContact>> {
    let npcs: Vec<Npcs> = sequence.object.parts.iter().map(|p| Npcs::of_mesh(&p.mesh)).collect();
    (0..sequence.num_frames())
        .map(|f| {
            let (stage, t) = stage_of_frame(&sequence.stage_end_frames, f);
            let poses = sequence.part_poses(f);
            let mut out = Vec::new();
            for (p, fingers) in plan.sample(stage, t).iter().enumerate() {
                let (start, end) = plan.stage_contacts(stage, p);
                for (i, state) in fingers.iter().enumerate() {
                    if state.contact <= 0.5 {
                        continue;
                    }
                    if let Some(c) = end[i].or(start[i]) {
                        out.push(PlanContact {
                            finger: Finger::ALL[i],
                            position: poses[p].transform_point(c.point_in_part(&npcs[p])),
                            normal: poses[p].transform_vector(c.normal_in_part(&npcs[p])),
                        });
                    }
                }
            }
            out
        })
        .collect()
}

impl SceneInputs {
    /// The inputs for a sequence, with the hand model it was made with (the open hand
    /// or the MANO model; the sequence's betas shape it).
    pub fn new(sequence: ManipulationSequence, model: &HandModel) -> Result<Self, ViewerError> {
        if sequence.hand.kind != model.kind() {
            let name = |kind: cams_core::hand::HandKind| match kind {
                cams_core::hand::HandKind::Open => "the open hand",
                cams_core::hand::HandKind::Mano => "a MANO model",
            };
            return Err(ViewerError::Input(format!(
                "the sequence was made with {}, but {} was given{}",
                name(sequence.hand.kind),
                name(model.kind()),
                if model.kind() == cams_core::hand::HandKind::Open {
                    " (pass the MANO model with --mano)"
                } else {
                    " (drop --mano)"
                }
            )));
        }
        let hand = model
            .shaped(&sequence.hand.betas)
            .map_err(|e| ViewerError::Input(e.to_string()))?;
        let part_bvhs = sequence.object.parts.iter().map(|p| MeshBvh::new(&p.mesh)).collect();
        let part_bounds = sequence
            .object
            .parts
            .iter()
            .map(|p| {
                let (lo, hi) = p.mesh.bounds();
                (
                    lo - DVec3::splat(CONTACT_DISTANCE_M),
                    hi + DVec3::splat(CONTACT_DISTANCE_M),
                )
            })
            .collect();
        let object_bounds = swept_bounds(&sequence);
        // The keypoints lie inside the hand; its flesh reaches about 1.5 cm beyond.
        let flesh = Vec3::splat(0.015);
        let framed_bounds = sequence.keypoints[0].iter().fold(object_bounds, |(lo, hi), k| {
            (lo.min(k.as_vec3() - flesh), hi.max(k.as_vec3() + flesh))
        });
        let plan_contacts = sequence
            .plan
            .as_ref()
            .map(|plan| plan_contacts_per_frame(&sequence, plan));
        Ok(Self {
            sequence,
            hand,
            part_bvhs,
            part_bounds,
            object_bounds,
            framed_bounds,
            plan_contacts,
        })
    }

    /// The sequence.
    pub fn sequence(&self) -> &ManipulationSequence {
        &self.sequence
    }

    /// The shaped hand the sequence is posed on.
    pub fn hand(&self) -> &Hand {
        &self.hand
    }

    /// The plan's contacts, when attached.
    pub fn plan_contacts(&self) -> Option<&[Vec<PlanContact>]> {
        self.plan_contacts.as_deref()
    }

    /// The hook for the CAMS plan: attaches its contact targets, one list per frame,
    /// which the [`Overlays::plan_contacts`] overlay then draws. Refused unless there is
    /// one list per frame.
    pub fn set_plan_contacts(&mut self, per_frame: Vec<Vec<PlanContact>>) -> Result<(), ViewerError> {
        if per_frame.len() != self.sequence.num_frames() {
            return Err(ViewerError::Input(format!(
                "plan contacts for {} frames, the sequence has {}",
                per_frame.len(),
                self.sequence.num_frames()
            )));
        }
        self.plan_contacts = Some(per_frame);
        Ok(())
    }

    /// Where each hand vertex (world) is relative to the object on `frame`.
    pub fn vertex_contacts(&self, frame: usize, world_vertices: &[DVec3]) -> Vec<VertexContact> {
        let part_from_world: Vec<Rigid> = self.sequence.part_poses(frame).iter().map(Rigid::inverse).collect();
        world_vertices
            .iter()
            .map(|&p| {
                let mut nearest = f64::INFINITY;
                for ((bvh, (lo, hi)), inv) in self.part_bvhs.iter().zip(&self.part_bounds).zip(&part_from_world) {
                    let q = inv.transform_point(p);
                    if q.cmpge(*lo).all() && q.cmple(*hi).all() {
                        nearest = nearest.min(bvh.signed_distance(q));
                    }
                }
                if nearest < 0.0 {
                    VertexContact::Penetrating(-nearest)
                } else if nearest <= CONTACT_DISTANCE_M {
                    VertexContact::Touching
                } else {
                    VertexContact::Free
                }
            })
            .collect()
    }

    /// The per-frame series for the plots (poses the hand on every frame).
    pub fn frame_series(&self) -> FrameSeries {
        let n = self.sequence.num_frames();
        let mut series = FrameSeries {
            max_penetration_mm: Vec::with_capacity(n),
            penetrating_vertices: Vec::with_capacity(n),
            contact_vertices: Vec::with_capacity(n),
            joint_values: Vec::new(),
        };
        for (frame, params) in self.sequence.hand_params.iter().enumerate() {
            let contacts = self.vertex_contacts(frame, &self.hand.pose(params).vertices());
            let mut deepest = 0.0f64;
            let (mut inside, mut touching) = (0, 0);
            for c in contacts {
                match c {
                    VertexContact::Penetrating(d) => {
                        inside += 1;
                        deepest = deepest.max(d);
                    }
                    VertexContact::Touching => touching += 1,
                    VertexContact::Free => {}
                }
            }
            series.max_penetration_mm.push(deepest * 1000.0);
            series.penetrating_vertices.push(inside);
            series.contact_vertices.push(touching);
        }
        for (j, joint) in self.sequence.object.joints.iter().enumerate() {
            let (unit, scale) = match joint.kind {
                JointKind::Revolute { .. } => ("deg", 180.0 / std::f64::consts::PI),
                JointKind::Prismatic { .. } => ("mm", 1000.0),
                JointKind::Fixed => continue,
            };
            let values = self
                .sequence
                .object_states
                .iter()
                .map(|s| s.joint_values[j] * scale)
                .collect();
            series.joint_values.push((joint.name.clone(), unit, values));
        }
        series
    }

    /// The box (world) that holds the object on every frame (the grid spans it).
    pub fn object_bounds(&self) -> (Vec3, Vec3) {
        self.object_bounds
    }

    /// The box (world) that holds the object on every frame and the hand where it
    /// starts: what the camera frames.
    pub fn framed_bounds(&self) -> (Vec3, Vec3) {
        self.framed_bounds
    }
}

/// The world box of every part's bounding box corners over all frames.
fn swept_bounds(seq: &ManipulationSequence) -> (Vec3, Vec3) {
    let mut lo = Vec3::INFINITY;
    let mut hi = Vec3::NEG_INFINITY;
    for frame in 0..seq.num_frames() {
        for (pose, part) in seq.part_poses(frame).iter().zip(&seq.object.parts) {
            let (a, b) = part.mesh.bounds();
            for corner in box_corners(a.as_vec3(), b.as_vec3()) {
                let w = pose.transform_point(corner.as_dvec3()).as_vec3();
                lo = lo.min(w);
                hi = hi.max(w);
            }
        }
    }
    (lo, hi)
}

/// What a mesh of the scene is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MeshKind {
    /// The hand.
    Hand,
    /// An object part, by index.
    Part(usize),
    /// Small markers (keypoints, contact points), drawn in the overlay layer.
    Markers,
    /// The hand's triangles at penetrating vertices, drawn again in the overlay layer
    /// so that what is inside the object shows through it.
    Penetration,
}

/// A vertex of a scene mesh, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneVertex {
    /// Position, metres.
    pub position: Vec3,
    /// Unit normal, or zero to shade the triangle flat (hard-edged parts, markers).
    pub normal: Vec3,
    /// Linear RGBA.
    pub color: [f32; 4],
}

/// A triangle mesh to draw.
#[derive(Clone, Debug, PartialEq)]
pub struct SceneMesh {
    /// What it is.
    pub kind: MeshKind,
    /// Its vertices.
    pub vertices: Vec<SceneVertex>,
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: Vec<[u32; 3]>,
}

/// Which layer a line is drawn in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Layer {
    /// Depth-tested against the meshes (the grid).
    World,
    /// Over the meshes (skeleton, axes, normals), depth-tested only among overlays.
    Overlay,
}

/// A line segment to draw, world frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SceneLine {
    /// Start, metres.
    pub a: Vec3,
    /// End, metres.
    pub b: Vec3,
    /// Linear RGBA.
    pub color: [f32; 4],
    /// Its layer.
    pub layer: Layer,
}

/// Everything to draw for one frame of one sequence, world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// The frame drawn (clamped into the sequence).
    pub frame: usize,
    /// The hand, the parts, and overlay markers.
    pub meshes: Vec<SceneMesh>,
    /// Grid, skeleton, axes, normals.
    pub lines: Vec<SceneLine>,
}

impl Scene {
    /// The mesh of a kind, if drawn.
    pub fn mesh(&self, kind: MeshKind) -> Option<&SceneMesh> {
        self.meshes.iter().find(|m| m.kind == kind)
    }
}

/// The scene of `frame` (clamped into the sequence) with `overlays`.
pub fn scene(inputs: &SceneInputs, frame: usize, overlays: &Overlays) -> Scene {
    let seq = &inputs.sequence;
    let frame = frame.min(seq.num_frames() - 1);
    let part_poses = seq.part_poses(frame);
    let mut meshes = Vec::with_capacity(seq.object.parts.len() + 2);
    let mut lines = Vec::new();

    let posed = inputs.hand.pose(&seq.hand_params[frame]);
    let hand_world = posed.vertices();
    let faces = inputs.hand.model().faces();
    let normals = vertex_normals(&hand_world, faces);
    let contacts = overlays.contacts.then(|| inputs.vertex_contacts(frame, &hand_world));
    let hand_vertices: Vec<SceneVertex> = hand_world
        .iter()
        .zip(&normals)
        .enumerate()
        .map(|(i, (p, n))| SceneVertex {
            position: p.as_vec3(),
            normal: n.as_vec3(),
            color: contacts.as_ref().map_or(colors::SKIN, |c| contact_color(c[i])),
        })
        .collect();
    if let Some(contacts) = &contacts {
        // What is inside the object is hidden by it: the triangles touching a
        // penetrating vertex are drawn again in the overlay layer, over the object.
        let inside = |i: u32| matches!(contacts[i as usize], VertexContact::Penetrating(_));
        let triangles: Vec<[u32; 3]> = faces.iter().filter(|t| t.iter().any(|&i| inside(i))).copied().collect();
        if !triangles.is_empty() {
            meshes.push(SceneMesh {
                kind: MeshKind::Penetration,
                vertices: hand_vertices.clone(),
                triangles,
            });
        }
    }
    meshes.push(SceneMesh {
        kind: MeshKind::Hand,
        vertices: hand_vertices,
        triangles: faces.to_vec(),
    });

    for (i, (part, pose)) in seq.object.parts.iter().zip(&part_poses).enumerate() {
        let color = colors::PARTS[i % colors::PARTS.len()];
        meshes.push(SceneMesh {
            kind: MeshKind::Part(i),
            vertices: part
                .mesh
                .vertices
                .iter()
                .map(|v| SceneVertex {
                    position: pose.transform_point(*v).as_vec3(),
                    normal: Vec3::ZERO,
                    color,
                })
                .collect(),
            triangles: part.mesh.triangles.clone(),
        });
    }

    let (lo, hi) = inputs.object_bounds();
    let size = (hi - lo).max_element().max(0.05);
    let mut markers = Markers::default();
    if overlays.grid {
        grid_lines(lo, hi, &mut lines);
    }
    if overlays.skeleton {
        // Posed with the mesh drawn, so the two always agree.
        let keypoints = posed.keypoints();
        markers.add(keypoints[0].as_vec3(), 0.004, colors::WRIST);
        // Finger i owns keypoints 4i+1 ..= 4i+4 (tip last), chained from the wrist.
        for (finger, chain) in keypoints[1..].chunks(4).enumerate() {
            let color = colors::FINGERS[finger];
            let mut prev = keypoints[0];
            for k in chain {
                lines.push(overlay_line(prev, *k, color));
                markers.add(k.as_vec3(), 0.003, color);
                prev = *k;
            }
        }
    }
    if overlays.plan_contacts
        && let Some(plan) = &inputs.plan_contacts
    {
        for c in &plan[frame] {
            markers.add(c.position.as_vec3(), 0.004, colors::PLAN_CONTACT);
            lines.push(overlay_line(
                c.position,
                c.position + c.normal * 0.03,
                colors::PLAN_CONTACT,
            ));
        }
    }
    if overlays.joint_axes {
        for joint in &seq.object.joints {
            let parent = &part_poses[joint.parent];
            let (from, to) = match joint.kind {
                JointKind::Revolute { axis, pivot, .. } => {
                    // The hinge line, as long as the object so it reads as an axis.
                    let half = 0.6 * size as f64;
                    (pivot - axis * half, pivot + axis * half)
                }
                JointKind::Prismatic { axis, .. } => {
                    let origin = joint.parent_from_child_rest.translation;
                    (origin, origin + axis * (0.5 * size as f64))
                }
                JointKind::Fixed => continue,
            };
            lines.push(overlay_line(
                parent.transform_point(from),
                parent.transform_point(to),
                colors::JOINT_AXIS,
            ));
        }
    }
    if overlays.part_frames {
        let length = 0.25 * size as f64;
        for pose in &part_poses {
            for (axis, color) in [DVec3::X, DVec3::Y, DVec3::Z].into_iter().zip(colors::AXES) {
                lines.push(overlay_line(
                    pose.translation,
                    pose.transform_point(axis * length),
                    color,
                ));
            }
        }
    }
    if !markers.mesh.vertices.is_empty() {
        meshes.push(markers.mesh);
    }
    Scene { frame, meshes, lines }
}

/// A hand vertex's colour under the contact overlay.
pub fn contact_color(contact: VertexContact) -> [f32; 4] {
    match contact {
        VertexContact::Free => colors::SKIN,
        VertexContact::Touching => colors::CONTACT,
        VertexContact::Penetrating(depth) => {
            let t = (depth / PENETRATION_DEPTH_M).clamp(0.0, 1.0) as f32;
            let [a, b] = [colors::PENETRATION_SHALLOW, colors::PENETRATION_DEEP];
            [0, 1, 2, 3].map(|i| a[i] + (b[i] - a[i]) * t)
        }
    }
}

fn overlay_line(a: DVec3, b: DVec3, color: [f32; 4]) -> SceneLine {
    SceneLine {
        a: a.as_vec3(),
        b: b.as_vec3(),
        color,
        layer: Layer::Overlay,
    }
}

/// At most this many grid lines run across each axis: a stray vertex kilometres out
/// coarsens the grid instead of asking for millions of lines.
const MAX_GRID_LINES: f32 = 200.0;

/// Grid lines on y = 0 around the object's footprint: 1 cm spacing for small objects,
/// 5 cm for larger ones (coarser, at 1, 2 or 5 times a power of ten, where that would
/// take more than [`MAX_GRID_LINES`]), with a margin of half the object's size; none for
/// a footprint too large for f32.
fn grid_lines(lo: Vec3, hi: Vec3, lines: &mut Vec<SceneLine>) {
    let size = (hi - lo).max_element().max(0.05);
    let margin = 0.5 * size;
    let span = size + 2.0 * margin;
    if !span.is_finite() {
        return;
    }
    let mut step = if size < 0.15 { 0.01 } else { 0.05 };
    if span / step > MAX_GRID_LINES {
        let wanted = span / MAX_GRID_LINES;
        let decade = 10f32.powf(wanted.log10().floor());
        step = [1.0, 2.0, 5.0, 10.0]
            .into_iter()
            .map(|k| k * decade)
            .find(|s| *s >= wanted)
            .unwrap_or(10.0 * decade);
    }
    let x0 = ((lo.x - margin) / step).floor() * step;
    let x1 = ((hi.x + margin) / step).ceil() * step;
    let z0 = ((lo.z - margin) / step).floor() * step;
    let z1 = ((hi.z + margin) / step).ceil() * step;
    let line = |a: Vec3, b: Vec3| SceneLine {
        a,
        b,
        color: colors::GRID,
        layer: Layer::World,
    };
    let nx = ((x1 - x0) / step).round() as i32;
    let nz = ((z1 - z0) / step).round() as i32;
    for i in 0..=nx {
        let x = x0 + i as f32 * step;
        lines.push(line(Vec3::new(x, 0.0, z0), Vec3::new(x, 0.0, z1)));
    }
    for i in 0..=nz {
        let z = z0 + i as f32 * step;
        lines.push(line(Vec3::new(x0, 0.0, z), Vec3::new(x1, 0.0, z)));
    }
}

/// Small octahedra for points, gathered into one mesh.
#[derive(Default)]
struct Markers {
    mesh: SceneMesh,
}

impl Default for SceneMesh {
    fn default() -> Self {
        Self {
            kind: MeshKind::Markers,
            vertices: Vec::new(),
            triangles: Vec::new(),
        }
    }
}

impl Markers {
    fn add(&mut self, centre: Vec3, radius: f32, color: [f32; 4]) {
        let base = self.mesh.vertices.len() as u32;
        let dirs = [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        self.mesh.vertices.extend(dirs.iter().map(|d| SceneVertex {
            position: centre + *d * radius,
            normal: Vec3::ZERO,
            color,
        }));
        // +x, -x, +y, -y, +z, -z; each face joins one of +-x, one of +-y, one of +-z,
        // ordered so that it faces outward.
        for (x, y, z) in [
            (0, 2, 4),
            (2, 1, 4),
            (1, 3, 4),
            (3, 0, 4),
            (2, 0, 5),
            (1, 2, 5),
            (3, 1, 5),
            (0, 3, 5),
        ] {
            self.mesh.triangles.push([base + x, base + y, base + z]);
        }
    }
}

#[cfg(test)]
mod tests {
    use cams_core::hand::{Hand, HandKind, HandParams};
    use cams_core::object::{Category, ObjectState};

    use super::*;

    /// A laptop whose lid opens over three frames, with a flat hand posed so that its
    /// vertex `VERTEX` sits at `at` (world) on every frame.
    fn laptop_with_hand_vertex_at(at: DVec3) -> ManipulationSequence {
        let object = cams_shapes::generate(Category::Laptop, 0, &cams_shapes::Overrides::default());
        let states: Vec<ObjectState> = [0.0, 0.5, 1.0]
            .map(|angle| ObjectState {
                world_from_root: Rigid::IDENTITY,
                joint_values: vec![angle],
            })
            .into();
        let hand = Hand::open();
        let mut params = HandParams::flat(DVec3::ZERO);
        params.wrist += at - hand.pose(&params).vertex(VERTEX);
        let stages = vec![("approach".to_string(), 1), ("open".to_string(), 2)];
        ManipulationSequence::new(
            30.0,
            Some(Category::Laptop),
            &hand,
            Vec::new(),
            vec![params; 3],
            object,
            states,
            stages,
        )
        .unwrap()
    }

    const VERTEX: usize = 100;

    /// The base's top centre (world; the base does not move).
    fn base_top(seq: &ManipulationSequence) -> DVec3 {
        let (lo, hi) = seq.object.parts[0].mesh.bounds();
        DVec3::new(0.5 * (lo.x + hi.x), hi.y, 0.5 * (lo.z + hi.z))
    }

    fn inputs(seq: ManipulationSequence) -> SceneInputs {
        SceneInputs::new(seq, &HandModel::open()).unwrap()
    }

    fn far_away() -> SceneInputs {
        inputs(laptop_with_hand_vertex_at(DVec3::new(0.0, 1.0, 0.0)))
    }

    #[test]
    fn the_hand_and_the_parts_are_drawn_where_the_sequence_puts_them() {
        let inputs = far_away();
        let seq = inputs.sequence();
        for frame in [0, 2] {
            let s = scene(&inputs, frame, &Overlays::NONE);
            let hand = s.mesh(MeshKind::Hand).unwrap();
            let posed = inputs.hand().pose(&seq.hand_params[frame]).vertices();
            assert_eq!(hand.vertices.len(), posed.len());
            assert_eq!(hand.triangles, inputs.hand().model().faces());
            assert!((hand.vertices[7].position - posed[7].as_vec3()).length() < 1e-6);
            assert!(hand.vertices.iter().all(|v| (v.normal.length() - 1.0).abs() < 1e-3));
            for (i, pose) in seq.part_poses(frame).iter().enumerate() {
                let part = s.mesh(MeshKind::Part(i)).unwrap();
                let expected = pose.transform_point(seq.object.parts[i].mesh.vertices[3]).as_vec3();
                assert!((part.vertices[3].position - expected).length() < 1e-6);
                assert_eq!(part.triangles, seq.object.parts[i].mesh.triangles);
            }
            assert!(s.lines.is_empty(), "no overlays, no lines");
            assert_eq!(s.meshes.len(), 1 + seq.object.parts.len());
        }
        // The lid moves between frames; the base does not.
        let (a, b) = (scene(&inputs, 0, &Overlays::NONE), scene(&inputs, 2, &Overlays::NONE));
        assert_ne!(a.mesh(MeshKind::Part(1)), b.mesh(MeshKind::Part(1)));
        assert_eq!(a.mesh(MeshKind::Part(0)), b.mesh(MeshKind::Part(0)));
        assert_eq!(scene(&inputs, 99, &Overlays::NONE), b, "frames clamp to the last");
    }

    #[test]
    fn penetrating_vertices_turn_red_and_show_through_only_with_the_overlay() {
        let seq = laptop_with_hand_vertex_at(DVec3::ZERO);
        let centre = base_top(&seq) - DVec3::new(0.0, 0.01, 0.0);
        let inputs = inputs(laptop_with_hand_vertex_at(centre));
        let on = scene(
            &inputs,
            0,
            &Overlays {
                contacts: true,
                ..Overlays::NONE
            },
        );
        let hand = on.mesh(MeshKind::Hand).unwrap();
        let color = hand.vertices[VERTEX].color;
        assert!(
            color[0] > 0.8 && color[1] < 0.3,
            "a vertex 1 cm deep is deep red: {color:?}"
        );
        let xray = on
            .mesh(MeshKind::Penetration)
            .expect("the inside part is drawn over the object");
        // Exactly the triangles at a penetrating vertex.
        let posed = inputs.hand().pose(&inputs.sequence().hand_params[0]).vertices();
        let contacts = inputs.vertex_contacts(0, &posed);
        let inside = |t: &&[u32; 3]| {
            t.iter()
                .any(|&i| matches!(contacts[i as usize], VertexContact::Penetrating(_)))
        };
        let expected: Vec<[u32; 3]> = hand.triangles.iter().filter(inside).copied().collect();
        assert_eq!(xray.triangles, expected);
        assert!(xray.triangles.iter().any(|t| t.contains(&(VERTEX as u32))));
        let off = scene(&inputs, 0, &Overlays::NONE);
        assert!(
            off.mesh(MeshKind::Hand)
                .unwrap()
                .vertices
                .iter()
                .all(|v| v.color == colors::SKIN)
        );
        assert!(off.mesh(MeshKind::Penetration).is_none());
        // A hand far away is skin-coloured everywhere, with the overlay on.
        let far = scene(&far_away(), 0, &Overlays::default());
        assert!(
            far.mesh(MeshKind::Hand)
                .unwrap()
                .vertices
                .iter()
                .all(|v| v.color == colors::SKIN)
        );
        assert!(far.mesh(MeshKind::Penetration).is_none());
    }

    #[test]
    fn a_vertex_just_above_the_surface_touches_and_colours_ramp_with_depth() {
        let seq = laptop_with_hand_vertex_at(DVec3::ZERO);
        let above = base_top(&seq) + DVec3::new(0.0, 0.001, 0.0);
        let inputs = inputs(laptop_with_hand_vertex_at(above));
        // On frame 2 the lid is open, away from the base's centre.
        let posed = inputs.hand().pose(&inputs.sequence().hand_params[2]).vertices();
        assert_eq!(inputs.vertex_contacts(2, &posed)[VERTEX], VertexContact::Touching);
        let s = scene(&inputs, 2, &Overlays::default());
        assert_eq!(s.mesh(MeshKind::Hand).unwrap().vertices[VERTEX].color, colors::CONTACT);
        // Red by depth: greener near the surface, saturating at the eval's 5 mm.
        let g = |d: f64| contact_color(VertexContact::Penetrating(d))[1];
        assert!(g(0.0) > g(0.002) && g(0.002) > g(0.004));
        assert_eq!(
            contact_color(VertexContact::Penetrating(0.005)),
            colors::PENETRATION_DEEP
        );
        assert_eq!(
            contact_color(VertexContact::Penetrating(0.05)),
            colors::PENETRATION_DEEP
        );
    }

    #[test]
    fn the_skeleton_joins_the_21_keypoints_in_the_overlay_layer() {
        let inputs = far_away();
        let s = scene(
            &inputs,
            1,
            &Overlays {
                skeleton: true,
                ..Overlays::NONE
            },
        );
        assert_eq!(s.lines.len(), 20);
        assert!(s.lines.iter().all(|l| l.layer == Layer::Overlay));
        let markers = s.mesh(MeshKind::Markers).unwrap();
        assert_eq!(markers.vertices.len(), 21 * 6);
        let keypoints = inputs.hand().pose(&inputs.sequence().hand_params[1]).keypoints();
        // Each finger's chain starts at the wrist and ends at its tip.
        for finger in 0..5 {
            let first = &s.lines[4 * finger];
            let last = &s.lines[4 * finger + 3];
            assert!((first.a - keypoints[0].as_vec3()).length() < 1e-6);
            assert!((last.b - keypoints[4 * finger + 4].as_vec3()).length() < 1e-6);
        }
    }

    #[test]
    fn a_sequence_with_a_plan_brings_its_contacts_moving_with_the_part() {
        use cams_core::plan::{ContactTarget, FingerState, StagePlan};
        let mut seq = laptop_with_hand_vertex_at(DVec3::new(0.0, 1.0, 0.0));
        let touching = FingerState {
            contact: 1.0,
            near: 1.0,
            ..FingerState::default()
        };
        let mut fingers = [FingerState::default(); 5];
        fingers[1] = touching;
        let on_lid = ContactTarget {
            npcs: DVec3::new(0.5, 1.0, 0.9),
            normal_npcs: DVec3::Y,
        };
        let mut contacts = [None; 5];
        contacts[1] = Some(on_lid);
        seq.plan = Some(CamsPlan {
            num_parts: 2,
            contacts: vec![vec![[None; 5], contacts]; 2],
            stages: vec![
                StagePlan {
                    times: vec![0.0, 1.0],
                    states: vec![vec![[FingerState::default(); 5], fingers]; 2],
                };
                2
            ],
        });
        let inputs = inputs(seq);
        let per_frame = inputs.plan_contacts().expect("the plan's contacts are attached");
        assert_eq!(per_frame.len(), 3);
        assert!(per_frame.iter().all(|c| c.len() == 1 && c[0].finger == Finger::Index));
        // The contact rides on the opening lid.
        assert!((per_frame[0][0].position - per_frame[2][0].position).length() > 0.01);
        let lid = inputs.sequence().part_poses(2)[1];
        let npcs = Npcs::of_mesh(&inputs.sequence().object.parts[1].mesh);
        let expected = lid.transform_point(on_lid.point_in_part(&npcs));
        assert!((per_frame[2][0].position - expected).length() < 1e-12);
    }

    #[test]
    fn plan_contacts_are_drawn_once_attached_and_when_on() {
        let mut inputs = far_away();
        let on = Overlays {
            plan_contacts: true,
            ..Overlays::NONE
        };
        assert!(scene(&inputs, 0, &on).lines.is_empty(), "no plan, nothing to draw");
        assert!(
            inputs.set_plan_contacts(vec![Vec::new(); 2]).is_err(),
            "one list per frame"
        );
        let contact = PlanContact {
            finger: Finger::Index,
            position: DVec3::new(0.0, 0.03, 0.0),
            normal: DVec3::Y,
        };
        inputs
            .set_plan_contacts(vec![vec![], vec![contact, contact], vec![]])
            .unwrap();
        assert!(scene(&inputs, 0, &on).lines.is_empty(), "frame 0 has no contacts");
        let s = scene(&inputs, 1, &on);
        assert_eq!(s.lines.len(), 2);
        assert!(s.lines.iter().all(|l| l.color == colors::PLAN_CONTACT && l.b.y > l.a.y));
        assert_eq!(s.mesh(MeshKind::Markers).unwrap().vertices.len(), 2 * 6);
        assert!(scene(&inputs, 1, &Overlays::NONE).lines.is_empty(), "toggled off");
    }

    #[test]
    fn the_joint_axis_runs_through_the_hinge_and_part_frames_follow_the_parts() {
        let inputs = far_away();
        let seq = inputs.sequence();
        let s = scene(
            &inputs,
            2,
            &Overlays {
                joint_axes: true,
                ..Overlays::NONE
            },
        );
        assert_eq!(s.lines.len(), 1);
        let JointKind::Revolute { axis, pivot, .. } = seq.object.joints[0].kind else {
            panic!("the laptop's hinge is revolute");
        };
        let parent = seq.part_poses(2)[seq.object.joints[0].parent];
        let line = s.lines[0];
        let mid = 0.5 * (line.a + line.b);
        assert!((mid - parent.transform_point(pivot).as_vec3()).length() < 1e-5);
        assert!(
            (line.b - line.a)
                .normalize()
                .dot(parent.transform_vector(axis).as_vec3())
                > 0.9999
        );

        let s = scene(
            &inputs,
            2,
            &Overlays {
                part_frames: true,
                ..Overlays::NONE
            },
        );
        assert_eq!(s.lines.len(), 3 * seq.object.parts.len());
        let lid = seq.part_poses(2)[1];
        let x_axis = s.lines[3];
        assert!((x_axis.a - lid.translation.as_vec3()).length() < 1e-6);
        assert!(
            (x_axis.b - x_axis.a)
                .normalize()
                .dot(lid.transform_vector(DVec3::X).as_vec3())
                > 0.9999
        );
    }

    #[test]
    fn the_grid_lies_on_the_ground_under_the_object() {
        let inputs = far_away();
        let s = scene(
            &inputs,
            0,
            &Overlays {
                grid: true,
                ..Overlays::NONE
            },
        );
        assert!(s.lines.len() > 10);
        assert!(
            s.lines
                .iter()
                .all(|l| l.layer == Layer::World && l.a.y == 0.0 && l.b.y == 0.0)
        );
        let (lo, hi) = inputs.object_bounds();
        let min_x = s.lines.iter().map(|l| l.a.x.min(l.b.x)).fold(f32::INFINITY, f32::min);
        let max_z = s
            .lines
            .iter()
            .map(|l| l.a.z.max(l.b.z))
            .fold(f32::NEG_INFINITY, f32::max);
        assert!(min_x < lo.x && max_z > hi.z);
    }

    #[test]
    fn a_huge_footprint_gets_a_coarse_grid_not_millions_of_lines() {
        let mut lines = Vec::new();
        grid_lines(Vec3::new(-0.2, 0.0, -0.1), Vec3::new(1e30, 0.3, 0.2), &mut lines);
        // Two axes, each at most the cap plus the lines rounding outward adds.
        assert!(
            !lines.is_empty() && lines.len() <= 2 * (MAX_GRID_LINES as usize + 3),
            "{}",
            lines.len()
        );
        let mut normal = Vec::new();
        grid_lines(Vec3::new(-0.2, 0.0, -0.1), Vec3::new(0.2, 0.3, 0.2), &mut normal);
        // A 0.4 m footprint keeps its 5 cm grid: 0.8 m across x with the margins.
        let xs: Vec<f32> = normal.iter().filter(|l| l.a.x == l.b.x).map(|l| l.a.x).collect();
        assert!((xs[1] - xs[0] - 0.05).abs() < 1e-6 && xs.len() == 17, "{xs:?}");
        let mut none = Vec::new();
        grid_lines(Vec3::splat(-f32::MAX), Vec3::splat(f32::MAX), &mut none);
        assert!(none.is_empty());
    }

    #[test]
    fn the_bounds_cover_every_frame() {
        let inputs = far_away();
        let (lo, hi) = inputs.object_bounds();
        let (flo, fhi) = inputs.framed_bounds();
        assert!(flo.cmple(lo).all() && fhi.cmpge(hi).all());
        let wrist = inputs.sequence().keypoints[0][0].as_vec3();
        assert!(wrist.cmpge(flo).all() && wrist.cmple(fhi).all() && wrist.y > hi.y);
        for frame in 0..3 {
            for mesh in scene(&inputs, frame, &Overlays::NONE)
                .meshes
                .iter()
                .filter(|m| m.kind != MeshKind::Hand)
            {
                for v in &mesh.vertices {
                    assert!(v.position.cmpge(lo - 1e-6).all() && v.position.cmple(hi + 1e-6).all());
                }
            }
        }
    }

    #[test]
    fn frame_series_count_penetration_and_joint_angles() {
        let seq = laptop_with_hand_vertex_at(DVec3::ZERO);
        let centre = base_top(&seq) - DVec3::new(0.0, 0.004, 0.0);
        let series = inputs(laptop_with_hand_vertex_at(centre)).frame_series();
        assert!(
            series.max_penetration_mm.iter().all(|d| (4.0..20.0).contains(d)),
            "{series:?}"
        );
        assert!(series.penetrating_vertices.iter().all(|n| *n > 0));
        let (name, unit, values) = &series.joint_values[0];
        assert_eq!((name.as_str(), *unit), ("hinge", "deg"));
        assert!((values[2] - 1.0f64.to_degrees()).abs() < 1e-9);
        let far = far_away().frame_series();
        assert_eq!(far.penetrating_vertices, vec![0; 3]);
        assert_eq!(far.contact_vertices, vec![0; 3]);
        assert_eq!(far.max_penetration_mm, vec![0.0; 3]);
    }

    #[test]
    fn a_mano_sequence_is_refused_with_the_open_hand() {
        let mut seq = laptop_with_hand_vertex_at(DVec3::ZERO);
        seq.hand.kind = HandKind::Mano;
        let err = SceneInputs::new(seq, &HandModel::open()).err().unwrap();
        assert!(err.is_input_error() && err.to_string().contains("--mano"), "{err}");
    }

    #[test]
    fn overlays_round_trip_through_their_names() {
        let mut overlays = Overlays::NONE;
        for o in Overlay::ALL {
            assert_eq!(Overlay::from_name(o.name()), Some(o));
            overlays.set(o, true);
            assert!(overlays.get(o));
        }
        assert_eq!(Overlay::from_name("bones"), None);
    }
}
