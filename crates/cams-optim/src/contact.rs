//! Contact analysis: finger regions of the hand, contact patches on a part's surface
//! (contact matching), and the extraction of a CAMS plan from a hand-object motion.

use std::sync::Arc;

use cams_core::hand::{Finger, Hand, HandParams, HandPart, NUM_KEYPOINTS};
use cams_core::mesh::TriMesh;
use cams_core::object::{ArticulatedObject, Npcs, ObjectState, Rigid, stage_of_frame};
use cams_core::plan::{CamsPlan, ContactTarget, FingerEmbedding, FingerState, StagePlan};
use cams_geom::{BuildQuality, MeshBvh, closest_point_on_triangle};
use glam::DVec3;

/// The hand's vertices by finger segment.
#[derive(Clone, Debug)]
pub struct HandRegions {
    /// `segments[finger][segment]`: vertex ids; segment 0 proximal, 2 distal.
    pub segments: [[Vec<u32>; 3]; 5],
}

impl HandRegions {
    /// The regions of a hand, from its vertices' dominant bones.
    pub fn new(hand: &Hand) -> Self {
        let mut segments: [[Vec<u32>; 3]; 5] = Default::default();
        for (i, part) in hand.model().part_labels().iter().enumerate() {
            if let HandPart::Finger { finger, segment } = part {
                segments[finger.index()][*segment as usize].push(i as u32);
            }
        }
        Self { segments }
    }

    /// The vertices of a finger's distal segment (the one carrying the tip).
    pub fn distal(&self, finger: Finger) -> &[u32] {
        &self.segments[finger.index()][2]
    }

    /// The first `count` (at most all) of a finger's distal vertices in farthest-point
    /// order on `hand`'s rest vertices, starting at its tip (or the segment's first vertex
    /// where the tip lies outside it): each next vertex is the one farthest from those
    /// before it (the first such on ties), so any prefix spreads evenly over the segment.
    pub fn distal_by_spread(&self, hand: &Hand, finger: Finger, count: usize) -> Vec<u32> {
        let ids = self.distal(finger);
        let count = count.min(ids.len());
        let rest = hand.rest_vertices();
        let tip = hand.model().tip_vertices()[finger.index()];
        let Some(first) = ids.iter().position(|&i| i == tip).or((!ids.is_empty()).then_some(0)) else {
            return Vec::new();
        };
        // The segment's coordinates side by side, one array per axis (the loop below runs
        // over them often, and so it vectorizes).
        let axis = |a: usize| -> Vec<f64> { ids.iter().map(|&i| rest[i as usize][a]).collect() };
        let (xs, ys, zs) = (axis(0), axis(1), axis(2));
        let mut order = Vec::with_capacity(count);
        // Squared distance of every vertex to the nearest chosen one; chosen ones hold -1,
        // which every later minimum keeps.
        let mut gap = vec![f64::INFINITY; ids.len()];
        let mut next = first;
        while order.len() < count {
            let (cx, cy, cz) = (xs[next], ys[next], zs[next]);
            order.push(ids[next]);
            gap[next] = -1.0;
            // Update the gaps, then find the farthest (the first on ties).
            for (((g, x), y), z) in gap.iter_mut().zip(&xs).zip(&ys).zip(&zs) {
                let (dx, dy, dz) = (x - cx, y - cy, z - cz);
                *g = g.min(dx * dx + dy * dy + dz * dz);
            }
            let mut farthest = (0, f64::NEG_INFINITY);
            for (k, g) in gap.iter().enumerate() {
                if *g > farthest.1 {
                    farthest = (k, *g);
                }
            }
            next = farthest.0;
        }
        order
    }
}

/// A part's surface with what contact queries need: its BVH, face normals, edge adjacency
/// and NPCS. Built once per part and shared by every query.
#[derive(Debug)]
pub struct PartSurface {
    /// The part's mesh, in its own frame.
    pub mesh: TriMesh,
    /// The BVH over the whole mesh.
    pub bvh: MeshBvh,
    /// The part's NPCS.
    pub npcs: Npcs,
    /// The mesh's bounding box, part frame.
    pub bounds: (DVec3, DVec3),
    face_normals: Vec<DVec3>,
    /// Triangles sharing an edge with each triangle, increasing: triangle `t`'s are
    /// `neighbours[neighbour_starts[t]..neighbour_starts[t + 1]]`.
    neighbour_starts: Vec<usize>,
    neighbours: Vec<u32>,
}

impl PartSurface {
    /// Prepares a part mesh (given in its canonical frame) for one synthesis, which asks it
    /// a few thousand questions: its BVH is built at [`BuildQuality::Fast`], the build
    /// being most of the cost.
    ///
    /// # Panics
    /// If a triangle refers past the vertices (which
    /// [`ArticulatedObject::validate`](cams_core::object::ArticulatedObject::validate) refuses).
    pub fn new(mesh: &TriMesh) -> Self {
        Self::with_quality(mesh, BuildQuality::Fast)
    }

    /// [`new`](Self::new) with the BVH at `quality`: [`BuildQuality::Balanced`] for
    /// surfaces shared with a plan extraction or a scoring (hundreds of thousands of
    /// queries).
    ///
    /// # Panics
    /// As [`new`](Self::new).
    pub fn with_quality(mesh: &TriMesh, quality: BuildQuality) -> Self {
        let face_normals = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|i| mesh.vertices[i as usize]);
                (b - a).cross(c - a).normalize_or_zero()
            })
            .collect();
        let (neighbour_starts, neighbours) = edge_neighbours(mesh);
        Self {
            bvh: MeshBvh::with_quality(mesh, quality),
            npcs: Npcs::of_mesh(mesh),
            bounds: mesh.bounds(),
            mesh: mesh.clone(),
            face_normals,
            neighbour_starts,
            neighbours,
        }
    }

    /// Whether a part-frame point lies within `margin` of the bounding box.
    pub fn near_bounds(&self, p: DVec3, margin: f64) -> bool {
        p.cmpge(self.bounds.0 - margin).all() && p.cmple(self.bounds.1 + margin).all()
    }
}

/// Per triangle, the other triangles with an edge (an unordered pair of vertex indices)
/// in common, increasing and without repeats, as offsets into one list: from the
/// triangles around each vertex (a counting sort), no map of lists.
fn edge_neighbours(mesh: &TriMesh) -> (Vec<usize>, Vec<u32>) {
    let mut around = vec![0usize; mesh.vertices.len() + 1];
    for t in &mesh.triangles {
        for &v in t {
            around[v as usize + 1] += 1;
        }
    }
    for v in 0..mesh.vertices.len() {
        around[v + 1] += around[v];
    }
    // Increasing triangle indices per vertex (a triangle that repeats a vertex is there
    // twice in a row).
    let mut incident = vec![0u32; around[mesh.vertices.len()]];
    let mut fill = around.clone();
    for (ti, t) in mesh.triangles.iter().enumerate() {
        for &v in t {
            incident[fill[v as usize]] = ti as u32;
            fill[v as usize] += 1;
        }
    }
    let of = |v: u32| &incident[around[v as usize]..around[v as usize + 1]];
    let mut starts = Vec::with_capacity(mesh.triangles.len() + 1);
    starts.push(0);
    let mut list = Vec::with_capacity(3 * mesh.triangles.len());
    let mut mine = Vec::new();
    for (ti, t) in mesh.triangles.iter().enumerate() {
        let ti = ti as u32;
        mine.clear();
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if a == b {
                // A degenerate edge (a, a): the other triangles that repeat a.
                mine.extend(of(a).windows(2).filter(|w| w[0] == w[1] && w[0] != ti).map(|w| w[0]));
                continue;
            }
            // Triangles around both ends: both sorted, so one merge.
            let (mut i, mut j, la, lb) = (0, 0, of(a), of(b));
            while i < la.len() && j < lb.len() {
                match la[i].cmp(&lb[j]) {
                    std::cmp::Ordering::Less => i += 1,
                    std::cmp::Ordering::Greater => j += 1,
                    std::cmp::Ordering::Equal => {
                        if la[i] != ti {
                            mine.push(la[i]);
                        }
                        i += 1;
                        j += 1;
                    }
                }
            }
        }
        mine.sort_unstable();
        mine.dedup();
        list.extend_from_slice(&mine);
        starts.push(list.len());
    }
    (starts, list)
}

/// A contact target matched to the real surface: the connected patch whose normals lie
/// within the cone of the predicted normal, nearest to the predicted point.
pub struct ContactPatch {
    /// The patch's triangles as a mesh, with its own BVH (part frame); shared by the
    /// patches of one [`PatchTrees`] with the same triangles.
    pub bvh: Arc<MeshBvh>,
    /// The patch point nearest the predicted point, part frame.
    pub point: DVec3,
    /// The surface normal there, part frame.
    pub normal: DVec3,
    /// Triangles in the patch.
    pub triangles: usize,
}

/// The patch trees built so far on one surface, by their triangles: targets of several
/// fingers and transitions often flood the same patch (a lid's face), whose tree is then
/// built once.
#[derive(Default)]
pub struct PatchTrees(Vec<(Vec<usize>, Arc<MeshBvh>)>);

impl ContactPatch {
    /// Matches a predicted contact (part-frame point and unit normal) to the surface;
    /// `None` when no triangle faces within `max_angle` (radians) of the normal.
    pub fn match_target(surface: &PartSurface, point: DVec3, normal: DVec3, max_angle: f64) -> Option<ContactPatch> {
        Self::match_target_in(surface, point, normal, max_angle, &mut PatchTrees::default())
    }

    /// [`match_target`](Self::match_target), reusing (and adding to) the trees of
    /// `trees`, which must all be of `surface`.
    pub fn match_target_in(
        surface: &PartSurface,
        point: DVec3,
        normal: DVec3,
        max_angle: f64,
        trees: &mut PatchTrees,
    ) -> Option<ContactPatch> {
        let cos = max_angle.cos();
        let normal = normal.normalize_or_zero();
        let candidates: Vec<usize> = (0..surface.face_normals.len())
            .filter(|&t| surface.face_normals[t].dot(normal) >= cos)
            .collect();
        if candidates.is_empty() {
            return None;
        }
        // One pass over the candidates (a BVH over them would cost more to build than it
        // saves on one query); the lowest index wins ties, as in the BVH's queries.
        let mut seed = None;
        let mut best = f64::INFINITY;
        for &t in &candidates {
            let [a, b, c] = surface.mesh.triangles[t].map(|i| surface.mesh.vertices[i as usize]);
            let d = closest_point_on_triangle(point, a, b, c).distance_squared(point);
            if d < best {
                (best, seed) = (d, Some(t));
            }
        }
        let seed = seed?;
        // Flood fill over edge neighbours that also face the right way.
        let mut in_patch = vec![false; surface.face_normals.len()];
        in_patch[seed] = true;
        let mut patch = vec![seed];
        let mut next = 0;
        while next < patch.len() {
            let t = patch[next];
            next += 1;
            for &nb in &surface.neighbours[surface.neighbour_starts[t]..surface.neighbour_starts[t + 1]] {
                let nb = nb as usize;
                if !in_patch[nb] && surface.face_normals[nb].dot(normal) >= cos {
                    in_patch[nb] = true;
                    patch.push(nb);
                }
            }
        }
        patch.sort_unstable();
        let bvh = match trees.0.iter().find(|(triangles, _)| *triangles == patch) {
            Some((_, bvh)) => Arc::clone(bvh),
            None => {
                // At the cheapest build, as the part's own: a patch is asked a few
                // thousand questions, which a better tree answers faster by less than
                // its build costs more (Balanced: about twice the build).
                let bvh = Arc::new(MeshBvh::with_quality(&surface.mesh.submesh(&patch), BuildQuality::Fast));
                trees.0.push((patch.clone(), Arc::clone(&bvh)));
                bvh
            }
        };
        let nearest = bvh.closest_point(point)?;
        Some(ContactPatch {
            point: nearest.point,
            normal: nearest.normal,
            triangles: patch.len(),
            bvh,
        })
    }
}

/// The contact analysis' distances (the reference's).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExtractSettings {
    /// A finger touches a part when a segment is within this, metres (1 cm).
    pub contact_m: f64,
    /// A finger is near a part when a segment is within this, metres (10 cm).
    pub near_m: f64,
}

impl Default for ExtractSettings {
    fn default() -> Self {
        Self {
            contact_m: 0.01,
            near_m: 0.10,
        }
    }
}

/// The smallest distance from a set of world points to a part, capped at `cap`.
fn min_distance(surface: &PartSurface, part_from_world: &Rigid, points: impl Iterator<Item = DVec3>, cap: f64) -> f64 {
    let mut best = cap;
    for p in points {
        let local = part_from_world.transform_point(p);
        if !surface.near_bounds(local, best) {
            continue;
        }
        if let Some(c) = surface.bvh.closest_point_within(local, best) {
            best = best.min(c.distance);
        }
    }
    best
}

/// The contact of a finger's distal segment with a part (the reference's analysis): the
/// surface points within `contact_m` of the segment's vertices; of those, the one with the
/// smallest summed distance to the segment's vertices, with its normal (part frame).
fn distal_contact(surface: &PartSurface, distal_in_part: &[DVec3], contact_m: f64) -> Option<(DVec3, DVec3)> {
    let candidates: Vec<(DVec3, DVec3)> = distal_in_part
        .iter()
        .filter(|p| surface.near_bounds(**p, contact_m))
        .filter_map(|p| surface.bvh.closest_point_within(*p, contact_m))
        .map(|c| (c.point, c.normal))
        .collect();
    candidates
        .iter()
        .map(|(c, n)| (distal_in_part.iter().map(|v| (*v - *c).length()).sum::<f64>(), *c, *n))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, c, n)| (c, n))
}

/// One frame of a hand-object motion, prepared for the analysis.
struct FrameView {
    vertices: Vec<DVec3>,
    keypoints: [DVec3; NUM_KEYPOINTS],
    part_from_world: Vec<Rigid>,
}

/// Extracts the CAMS plan of a hand-object motion: contact targets at each stage's end
/// frame, and per stage frame the finger embeddings relative to the stage's two contacts
/// and the contact / near flags (paper 4.1, the reference's contact analysis).
///
/// # Panics
/// If `stage_end_frames` is empty or its last end is not a frame of both `hand_params`
/// and `states` (`cams_core::object::check_stage_ends` checks ends read from a file).
pub fn extract_plan(
    hand: &Hand,
    hand_params: &[HandParams],
    object: &ArticulatedObject,
    states: &[ObjectState],
    stage_end_frames: &[usize],
    settings: &ExtractSettings,
) -> CamsPlan {
    let surfaces: Vec<PartSurface> = object
        .parts
        .iter()
        .map(|p| PartSurface::with_quality(&p.mesh, BuildQuality::Balanced))
        .collect();
    extract_plan_with(hand, &surfaces, hand_params, object, states, stage_end_frames, settings)
}

/// [`extract_plan`] with the parts' surfaces already prepared.
pub fn extract_plan_with(
    hand: &Hand,
    surfaces: &[PartSurface],
    hand_params: &[HandParams],
    object: &ArticulatedObject,
    states: &[ObjectState],
    stage_end_frames: &[usize],
    settings: &ExtractSettings,
) -> CamsPlan {
    let regions = HandRegions::new(hand);
    let num_parts = object.parts.len();
    let view = |f: usize| {
        let posed = hand.pose(&hand_params[f]);
        FrameView {
            vertices: posed.vertices(),
            keypoints: posed.keypoints(),
            part_from_world: object.part_poses(&states[f]).iter().map(Rigid::inverse).collect(),
        }
    };
    let contacts: Vec<Vec<[Option<ContactTarget>; 5]>> = stage_end_frames
        .iter()
        .map(|&end| {
            let v = view(end);
            (0..num_parts)
                .map(|p| {
                    std::array::from_fn(|fi| {
                        let distal: Vec<DVec3> = regions
                            .distal(Finger::ALL[fi])
                            .iter()
                            .map(|i| v.part_from_world[p].transform_point(v.vertices[*i as usize]))
                            .collect();
                        distal_contact(&surfaces[p], &distal, settings.contact_m)
                            .map(|(c, n)| ContactTarget::from_part(&surfaces[p].npcs, c, n))
                    })
                })
                .collect()
        })
        .collect();
    // Contact points in each part's frame, per transition, part and finger.
    let contact_points: Vec<Vec<[Option<DVec3>; 5]>> = contacts
        .iter()
        .map(|parts| {
            parts
                .iter()
                .zip(surfaces)
                .map(|(fingers, s)| fingers.map(|c| c.map(|c| c.point_in_part(&s.npcs))))
                .collect()
        })
        .collect();
    let mut stages: Vec<StagePlan> = stage_end_frames
        .iter()
        .map(|_| StagePlan {
            times: Vec::new(),
            states: Vec::new(),
        })
        .collect();
    let last = *stage_end_frames.last().expect("at least one stage");
    for f in 0..=last.min(hand_params.len() - 1) {
        let v = view(f);
        let (stage, t) = stage_of_frame(stage_end_frames, f);
        // A boundary frame ends its stage and also starts the next one.
        let mut slots = vec![(stage, t)];
        if f > 0 && t == 1.0 && stage + 1 < stage_end_frames.len() {
            slots.push((stage + 1, 0.0));
        }
        let keypoints: Vec<[DVec3; NUM_KEYPOINTS]> = v
            .part_from_world
            .iter()
            .map(|to_part| v.keypoints.map(|k| to_part.transform_point(k)))
            .collect();
        // Per part and finger: the distance of the nearest segment, capped at `near_m`.
        let distances: Vec<[f64; 5]> = (0..num_parts)
            .map(|p| {
                std::array::from_fn(|fi| {
                    (0..3).fold(settings.near_m, |best, s| {
                        let points = regions.segments[fi][s].iter().map(|i| v.vertices[*i as usize]);
                        best.min(min_distance(&surfaces[p], &v.part_from_world[p], points, best))
                    })
                })
            })
            .collect();
        for (s, time) in slots {
            let states = (0..num_parts)
                .map(|p| {
                    std::array::from_fn(|fi| {
                        let finger = Finger::ALL[fi];
                        let embed = |c: Option<DVec3>| {
                            c.map_or_else(FingerEmbedding::default, |c| {
                                FingerEmbedding::from_keypoints(finger, &keypoints[p], c)
                            })
                        };
                        let start = if s == 0 { None } else { contact_points[s - 1][p][fi] };
                        FingerState {
                            start: embed(start),
                            end: embed(contact_points[s][p][fi]),
                            contact: f64::from(u8::from(distances[p][fi] < settings.contact_m)),
                            near: f64::from(u8::from(distances[p][fi] < settings.near_m)),
                        }
                    })
                })
                .collect();
            stages[s].times.push(time);
            stages[s].states.push(states);
        }
    }
    CamsPlan {
        num_parts,
        contacts,
        stages,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distal_vertices_by_spread_follow_the_farthest_point_rule() {
        let hand = Hand::open();
        let regions = HandRegions::new(&hand);
        let rest = hand.rest_vertices();
        for finger in Finger::ALL {
            let order = regions.distal_by_spread(&hand, finger, usize::MAX);
            // Fewer asked for: the same order's prefix.
            for count in [0, 1, 34, order.len() - 1] {
                assert_eq!(
                    regions.distal_by_spread(&hand, finger, count),
                    order[..count],
                    "{finger:?}, {count}"
                );
            }
            let mut sorted = order.clone();
            sorted.sort_unstable();
            assert_eq!(
                sorted,
                regions.distal(finger),
                "{finger:?}: a permutation of the segment"
            );
            assert_eq!(
                order[0],
                hand.model().tip_vertices()[finger.index()],
                "{finger:?} starts at its tip"
            );
            // Each next vertex is the first (in segment order) of those farthest from the
            // ones before it.
            for k in 1..order.len() {
                let gap = |i: u32| {
                    order[..k]
                        .iter()
                        .map(|&c| (rest[i as usize] - rest[c as usize]).length_squared())
                        .fold(f64::INFINITY, f64::min)
                };
                let rest_ids: Vec<u32> = regions
                    .distal(finger)
                    .iter()
                    .copied()
                    .filter(|i| !order[..k].contains(i))
                    .collect();
                let best = rest_ids.iter().copied().map(gap).fold(f64::NEG_INFINITY, f64::max);
                let expected = rest_ids.iter().copied().find(|&i| gap(i) == best).unwrap();
                assert_eq!(order[k], expected, "{finger:?}, vertex {k}");
            }
            // So a quarter of the vertices covers the segment evenly: every vertex lies
            // within a quarter of the segment's reach from the tip (5.7 mm on the thumb)
            // of the nearest of them.
            let quarter = &order[..order.len() / 4];
            let nearest = |i: u32, of: &[u32]| {
                of.iter()
                    .map(|&c| (rest[i as usize] - rest[c as usize]).length())
                    .fold(f64::INFINITY, f64::min)
            };
            let distal = regions.distal(finger);
            let cover = distal.iter().map(|&i| nearest(i, quarter)).fold(0.0, f64::max);
            let reach = distal.iter().map(|&i| nearest(i, &order[..1])).fold(0.0, f64::max);
            assert!(cover < 0.25 * reach, "{finger:?}: {cover} of {reach}");
        }
    }

    #[test]
    fn edge_neighbours_are_the_triangles_with_an_edge_in_common() {
        // A strip of quads, a triangle repeating a vertex, a point triangle and a
        // duplicate: every kind of edge a user's mesh may have.
        let mut triangles = Vec::new();
        for i in 0..6u32 {
            triangles.push([i, i + 1, i + 8]);
            triangles.push([i + 1, i + 9, i + 8]);
        }
        triangles.extend([
            [2, 2, 3],
            [3, 2, 2],
            [5, 5, 5],
            [0, 1, 8],
            [7, 15, 14],
            [9, 9, 10],
            [9, 12, 9],
        ]);
        let mesh = TriMesh {
            vertices: (0..16)
                .map(|i| DVec3::new(f64::from(i % 8), f64::from(i / 8), 0.0))
                .collect(),
            triangles,
        };
        let edges = |t: &[u32; 3]| -> Vec<(u32, u32)> {
            (0..3)
                .map(|k| (t[k].min(t[(k + 1) % 3]), t[k].max(t[(k + 1) % 3])))
                .collect()
        };
        let (starts, list) = edge_neighbours(&mesh);
        for (a, ta) in mesh.triangles.iter().enumerate() {
            let expected: Vec<u32> = (0..mesh.triangles.len())
                .filter(|&b| b != a && edges(ta).iter().any(|e| edges(&mesh.triangles[b]).contains(e)))
                .map(|b| b as u32)
                .collect();
            assert_eq!(&list[starts[a]..starts[a + 1]], expected.as_slice(), "triangle {a}");
        }
    }
}
