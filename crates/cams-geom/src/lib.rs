//! `cams-geom`: BVH queries on a triangle mesh in its own frame (for an object, the part
//! frame): closest point, signed distance, inside test, winding number and ray casts,
//! single and batched.
//!
//! ```
//! use cams_core::mesh::TriMesh;
//! use cams_geom::MeshBvh;
//! use glam::DVec3;
//!
//! // A unit tetrahedron, outward-facing.
//! let mesh = TriMesh::new(
//!     vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
//!     vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
//! );
//! let bvh = MeshBvh::new(&mesh);
//! assert!(bvh.contains_point(DVec3::splat(0.1)));
//! assert!((bvh.signed_distance(DVec3::new(0.2, 0.2, -0.5)) - 0.5).abs() < 1e-12);
//! let hit = bvh.cast_ray(DVec3::new(0.2, 0.2, 2.0), -DVec3::Z, 10.0).unwrap();
//! assert_eq!(hit.triangle, 3);
//! ```
//!
//! # The solid a mesh stands for
//!
//! A part mesh is a union of shells that may overlap (a kettle's spout enters its body).
//! At build time the mesh is split into connected shells (vertices at exactly the same
//! position are welded for this). A shell that is closed (every edge in two triangles,
//! traversed in opposite directions), manifold at its vertices and encloses a volume is
//! *solid* (positive volume) or a *cavity* (negative volume: inward-facing, e.g. the inner
//! wall of a hollow ball). Everything else (holes, non-manifold edges, flipped
//! triangles, sheets) is gathered into one *open group*.
//!
//! The winding number of a point is the sum over shells: a closed shell adds 1 (solid)
//! or -1 (cavity) when the point is inside it, decided exactly by the angle-weighted
//! pseudo-normal at the shell's closest point (Baerentzen and Aanaes), and only shells
//! whose bounding box holds the point are asked; the open group adds its generalized
//! winding number (Jacobson et al.), evaluated hierarchically (Barill et al.: exact solid
//! angles near the point, a dipole per far BVH node, `|p - centre| > 3 radius`). A point
//! is inside when the winding number is at least 1/2, so overlapping solids form their
//! union, a torus-like shell is right in its hole, and a mesh with a few triangles
//! missing still classifies points away from the holes. The open group's cost is one
//! hierarchical traversal per query (roughly its triangles near the point plus a
//! logarithmic number of far nodes); meshes without an open group never pay it.
//!
//! An inside test on a mesh of closed shells first counts one ray's signed crossings
//! (out through the nearest face of the mesh's box, tilted off the axis): exits minus
//! entries is the same winding number, and the ray meets far fewer nodes than the
//! nearest-point search, whose radius grows with the point's distance from the surface.
//! A crossing within a relative 1e-7 of an edge or vertex, a ray nearly in a triangle's
//! plane, or a point on the surface leaves the count undecided, and the test falls back
//! to the pseudo-normals.
//!
//! [`MeshBvh::signed_distance`] is the distance to the nearest surface point outside,
//! and minus the *depth* inside: the largest distance from the point to the surface of
//! any one solid shell (or the open group) that contains it, capped by the distance to
//! any cavity. That is the depth below the union's boundary wherever the deepest shell's
//! nearest surface point is not itself covered by another shell; where it is (near a
//! junction such as spout and body) the true depth is larger, so the value never
//! overstates penetration.
//!
//! # Precision
//!
//! Traversal and per-triangle distance estimates run in f32 SIMD in a frame centred on
//! the mesh, with a conservative bound on their rounding error (the margin); every
//! candidate within the margin of the best
//! is then evaluated exactly in f64. The margin is about 2e-6 times the mesh radius
//! plus the point's distance from the mesh centre (1e-6 m for a 0.3 m part); only
//! near-ties (shared edges and vertices) fall within it, except from kilometres away,
//! where everything does (still exact, but slow). Distances, closest points and
//! barycentric coordinates are therefore those of an f64 brute force; among exact ties
//! the lowest triangle index wins, so single and batched queries agree bit for bit.
//!
//! # Certified single searches
//!
//! On a [`BuildQuality::Best`] tree, a single closest-point or signed-distance search in
//! a part of space asked about often first walks across edges, from the seed grid's
//! triangle to the one whose plane the point's foot falls in. Where the foot lies well
//! inside that triangle and the point's height above it is below the triangle's
//! certificate, that triangle is the strict nearest and the tree is not searched. The
//! certificate holds lower bounds, per side of the triangle, on the height at which any
//! other triangle could be as near: from each edge's neighbours by their fold angle, from
//! each vertex's other triangles by how far they rise and turn away, and from every other
//! triangle within reach by how near it comes to the triangle moved along its normal.
//! They hold on any mesh (open, non-manifold, self-touching), are rounded toward the safe
//! side with a relative slack of 1e-4, and a triangle exactly repeated never certifies, so
//! the answer is the search's, bit for bit. A walk that would step back across the edge it
//! just crossed (outside a convex edge) gives up at once; one whose certificate fails only
//! on an edge neighbour's bound tries that neighbour's.
//!
//! Triangles that refer to missing vertices, have non-finite vertices, repeat a vertex or
//! are (nearly) collinear are ignored; an empty mesh gives no closest point, an infinite
//! signed distance and no hits.

mod batch;
mod build;
mod cert;
mod exact;
mod query;

use cams_core::mesh::TriMesh;
use glam::{DVec3, Vec4};

pub use batch::QueryScratch;

/// Where a tracked point's last nearest triangle was, for its next search
/// ([`MeshBvh::closest_points_tracked`]) to start from. Only a hint: a stale seed, or one
/// from another tree, changes no answer, only what the search costs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Seed(u32);

impl Seed {
    /// No seed yet.
    pub const NONE: Seed = Seed(refs::EMPTY);
}

impl Default for Seed {
    fn default() -> Self {
        Self::NONE
    }
}

/// The closest point on triangle `abc` to `p`, exactly as the BVH's queries compute it: for
/// a handful of triangles, or one pass over a set, where building a BVH would not pay.
pub fn closest_point_on_triangle(p: DVec3, a: DVec3, b: DVec3, c: DVec3) -> DVec3 {
    exact::closest_on_triangle(p, a, b, c).point
}

/// A mesh with its BVH, built once per part mesh and shared between threads for queries.
#[derive(Clone, Debug)]
pub struct MeshBvh {
    /// Centre of the f32 frame (the mesh's bounding box centre).
    origin: DVec3,
    /// Largest distance of a vertex from `origin`.
    radius: f64,
    /// Bounding box of the valid triangles.
    lo: DVec3,
    hi: DVec3,
    nodes: Vec<Node4>,
    /// Per node, its children's oriented boxes (for nearest-point searches); empty where
    /// every box is axis-aligned (a [`BuildQuality::Fast`] tree), whose nearest-point
    /// searches read `nodes`, the same boxes.
    oriented: Vec<OrientedNode>,
    packs: Vec<Pack>,
    /// Four per pack (unused lanes have `triangle == u32::MAX`).
    slots: Vec<Slot>,
    normals: Vec<SlotNormals>,
    shells: Vec<Shell>,
    /// Reference to the top of the tree (a node over shells, a shell, or `EMPTY`).
    root: u32,
    single_solid: bool,
    cavities: Vec<u32>,
    open: Option<u32>,
    /// Per node: the dipole of its subtree (only for the open group's nodes).
    dipoles: Vec<Dipole>,
    /// Where single searches start (built at [`BuildQuality::Best`] for larger meshes).
    seeds: Option<query::SeedGrid>,
    /// Stack entries for the traversal over shell boxes, and for the other traversals of
    /// the whole tree (3 per level and 4).
    top_stack: usize,
    stack: usize,
    /// Stack groups for a nearest search: one per level, and `DUAL_GROUPS` and 3 for its
    /// second cursor (see `query::DUAL_GROUPS`).
    groups: usize,
    triangles: usize,
    ignored: usize,
}

/// The nearest surface point to a query point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosestPoint {
    /// The point on the surface, in the mesh's frame.
    pub point: DVec3,
    /// Its distance from the query point, metres.
    pub distance: f64,
    /// The index of its triangle in the mesh.
    pub triangle: u32,
    /// Its barycentric coordinates in that triangle, in the triangle's vertex order.
    pub barycentric: [f64; 3],
    /// The outward unit normal there: the face normal inside a face, the angle-weighted
    /// pseudo-normal on an edge or at a vertex (over exactly coincident vertices).
    pub normal: DVec3,
}

/// Where a ray first meets the surface.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// The ray parameter: the hit is at `origin + t * dir`.
    pub t: f64,
    /// The hit point.
    pub point: DVec3,
    /// The index of the triangle hit.
    pub triangle: u32,
    /// That triangle's outward unit face normal (whichever side the ray came from).
    pub normal: DVec3,
}

/// What a mesh turned out to be made of, for reports.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct MeshSummary {
    /// Triangles used.
    pub triangles: usize,
    /// Triangles ignored as degenerate or invalid.
    pub ignored_triangles: usize,
    /// Closed, outward-facing shells.
    pub solid_shells: usize,
    /// Closed, inward-facing shells (cavities).
    pub cavity_shells: usize,
    /// Triangles in the open group (0 for a mesh of closed shells: no winding-number
    /// fallback).
    pub open_triangles: usize,
}

/// How much a BVH build invests in the tree's quality (its query speed).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BuildQuality {
    /// The tree that answers fastest (obvhs' very slow preset: many reinsertion passes),
    /// for meshes queried millions of times. From 1,024 triangles also a grid of 32^3
    /// cells (256 KB) where single closest-point and signed-distance searches start, each
    /// cell's starting triangle found on its first use, and per triangle 128 bytes for
    /// walking across edges to the triangle under a point and certifying it the nearest
    /// without a tree search (see the crate docs): a cell's searches walk once it has been
    /// asked 8 times, and a triangle's certificate is found (about a tenth of a
    /// millisecond) once 32 walks have ended on it.
    #[default]
    Best,
    /// A tree built with under a third of the work whose single queries take about 11 %
    /// longer (obvhs' medium preset without its reinsertion passes; measured on the
    /// laptop's, kettle's and bucket's parts): for meshes queried a few times per
    /// triangle, as a scoring does with each part.
    Balanced,
    /// The cheapest tree: obvhs' fastest preset, nodes bounded by axis-aligned boxes only;
    /// for meshes queried a few thousand times in all.
    Fast,
}

impl MeshBvh {
    /// Builds the BVH at [`BuildQuality::Best`] (never panics; degenerate and invalid
    /// triangles are ignored): build once per part mesh and keep it.
    pub fn new(mesh: &TriMesh) -> Self {
        Self::with_quality(mesh, BuildQuality::Best)
    }

    /// Builds the BVH at the given quality; every quality answers every query the same
    /// (up to which of equally near triangles is named).
    pub fn with_quality(mesh: &TriMesh, quality: BuildQuality) -> Self {
        build::build(mesh, quality)
    }

    /// What the mesh is made of.
    pub fn summary(&self) -> MeshSummary {
        let count = |k: ShellKind| self.shells.iter().filter(|s| s.kind == k).count();
        MeshSummary {
            triangles: self.triangles,
            ignored_triangles: self.ignored,
            solid_shells: count(ShellKind::Solid),
            cavity_shells: count(ShellKind::Cavity),
            open_triangles: self.open.map_or(0, |o| self.shells[o as usize].triangles),
        }
    }

    /// Bounding box `(min, max)` of the triangles used (zeros for an empty mesh).
    pub fn bounds(&self) -> (DVec3, DVec3) {
        (self.lo, self.hi)
    }

    /// The nearest surface point; `None` only for an empty mesh or a non-finite point.
    pub fn closest_point(&self, p: DVec3) -> Option<ClosestPoint> {
        self.closest_point_within(p, f64::INFINITY)
    }

    /// The nearest surface point if it is at most `max_distance` away (the search stops
    /// early beyond that radius, so a small radius makes misses cheap).
    pub fn closest_point_within(&self, p: DVec3, max_distance: f64) -> Option<ClosestPoint> {
        self.with_stack(|_, g| self.closest_impl(p, max_distance, g))
    }

    /// Signed distance: positive outside, negative inside (see the crate docs for what
    /// the depth inside is); `+inf` for an empty mesh, NaN for a non-finite point.
    pub fn signed_distance(&self, p: DVec3) -> f64 {
        self.with_stack(|s, g| self.signed_impl(p, s, g))
    }

    /// Whether the point is inside the solid (winding number at least 1/2).
    pub fn contains_point(&self, p: DVec3) -> bool {
        self.with_stack(|s, g| self.contains_impl(p, s, g))
    }

    /// The winding number: per closed shell holding the point 1 (solid) or -1 (cavity),
    /// plus the open group's generalized winding number (see the crate docs).
    pub fn winding_number(&self, p: DVec3) -> f64 {
        self.with_stack(|s, g| self.winding_impl(p, s, g))
    }

    /// The first hit of the ray `origin + t * dir` with `0 <= t <= max_t`, from either
    /// side; `None` for a zero or non-finite ray or a miss.
    pub fn cast_ray(&self, origin: DVec3, dir: DVec3, max_t: f64) -> Option<RayHit> {
        self.with_stack(|s, _| self.ray_impl(origin, dir, max_t, s))
    }

    /// [`signed_distance`](Self::signed_distance) of every point into `out`. Points are
    /// visited in Morton order (coherent memory access), each search starting from the
    /// leaf of the previous answer; nothing is allocated once `scratch` has grown.
    ///
    /// # Panics
    /// If `out` and `points` differ in length.
    pub fn signed_distances(&self, points: &[DVec3], scratch: &mut QueryScratch, out: &mut [f64]) {
        assert_eq!(points.len(), out.len(), "one output per point");
        self.batch_signed(points, scratch, out);
    }

    /// [`contains_point`](Self::contains_point) of every point into `out`, with one
    /// reusable stack (nothing is allocated once `scratch` has grown).
    ///
    /// # Panics
    /// If `out` and `points` differ in length.
    pub fn contains_points(&self, points: &[DVec3], scratch: &mut QueryScratch, out: &mut [bool]) {
        assert_eq!(points.len(), out.len(), "one output per point");
        self.batch_contains(points, scratch, out);
    }

    /// [`closest_point_within`](Self::closest_point_within) of every point into `out`
    /// (`f64::INFINITY` for no limit), visited like
    /// [`signed_distances`](Self::signed_distances).
    ///
    /// # Panics
    /// If `out` and `points` differ in length.
    pub fn closest_points(
        &self,
        points: &[DVec3],
        max_distance: f64,
        scratch: &mut QueryScratch,
        out: &mut [Option<ClosestPoint>],
    ) {
        self.batch_closest(points, max_distance, false, scratch, out);
    }

    /// [`closest_points`](Self::closest_points), visiting the points in the order given:
    /// for points already neighbours in that order (a mesh region's vertices, say), whose
    /// searches then start from the previous one's answer at no sorting cost. The same
    /// answers either way.
    ///
    /// # Panics
    /// If `out` and `points` differ in length.
    pub fn closest_points_in_order(
        &self,
        points: &[DVec3],
        max_distance: f64,
        scratch: &mut QueryScratch,
        out: &mut [Option<ClosestPoint>],
    ) {
        self.batch_closest(points, max_distance, true, scratch, out);
    }

    /// [`closest_points_in_order`](Self::closest_points_in_order) for points tracked over
    /// time (a hand's vertices, frame after frame): each search starts from the point's
    /// seed where it has one, else from the previous point's answer, and `seeds` gets
    /// each answer's (unchanged where there is none). The same answers either way.
    ///
    /// # Panics
    /// If `out`, `seeds` and `points` differ in length.
    pub fn closest_points_tracked(
        &self,
        points: &[DVec3],
        max_distance: f64,
        scratch: &mut QueryScratch,
        seeds: &mut [Seed],
        out: &mut [Option<ClosestPoint>],
    ) {
        assert_eq!(points.len(), out.len(), "one output per point");
        assert_eq!(points.len(), seeds.len(), "one seed per point");
        self.batch_closest_tracked(points, max_distance, scratch, seeds, out);
    }

    /// The leaf a seed names, if it is one of this tree's (its pack, with as many
    /// triangles as that pack holds: a leaf of another tree could count lanes unused here).
    fn seed_leaf(&self, seed: Seed) -> Option<u32> {
        let pack = refs::leaf_parts(seed.0).0;
        (seed != Seed::NONE && pack < self.packs.len() && self.leaf_of(4 * pack) == seed.0).then_some(seed.0)
    }
}

/// Reference encoding in node children: a node index, a pack (leaf) or a shell.
pub(crate) mod refs {
    /// An unused child slot.
    pub const EMPTY: u32 = u32::MAX;
    /// A leaf: bits 26-29 hold its triangle count minus one (at most 3: one pack), the
    /// low bits its pack (slots `4 * pack ..`).
    pub const PACK: u32 = 1 << 31;
    /// A shell (only in the tree over shells): the low bits hold its index.
    pub const SHELL: u32 = 1 << 30;
    pub const INDEX: u32 = (1 << 26) - 1;

    pub fn leaf(pack: u32, triangles: usize) -> u32 {
        debug_assert!(pack <= INDEX && (1..=4).contains(&triangles));
        PACK | ((triangles as u32 - 1) << 26) | pack
    }
    /// `(pack, triangles)`.
    pub fn leaf_parts(r: u32) -> (usize, usize) {
        ((r & INDEX) as usize, ((r >> 26) & 15) as usize + 1)
    }
    pub fn is_node(r: u32) -> bool {
        r & (PACK | SHELL) == 0
    }
}

/// Four child boxes (f32, local frame, rounded outward; unused slots inverted) and
/// their references.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct Node4 {
    pub lo: [Vec4; 3],
    pub hi: [Vec4; 3],
    pub child: [u32; 4],
}

/// Four triangles' data for the SIMD distance estimate, structure of arrays, local frame:
/// vertex a, edges ab and ac, unit normal (from f64, so edge tests stay well
/// conditioned on slivers), inverse squared edge lengths. 256 bytes.
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct Pack {
    pub a: [Vec4; 3],
    pub ab: [Vec4; 3],
    pub ac: [Vec4; 3],
    pub n: [Vec4; 3],
    pub inv_ab2: Vec4,
    pub inv_ac2: Vec4,
    pub inv_bc2: Vec4,
}

/// The nearest-point traversal's view of a [`Node4`]: per child an oriented box (f32,
/// local frame): `axis[k][c]` is component `c` of axis `k`, `lo[k]..hi[k]` the interval
/// of the child's projection on it, rounded outward (unused slots inverted).
#[derive(Clone, Copy, Debug)]
#[repr(C, align(64))]
pub(crate) struct OrientedNode {
    pub axis: [[Vec4; 3]; 3],
    pub lo: [Vec4; 3],
    pub hi: [Vec4; 3],
    pub child: [u32; 4],
}

/// One triangle in leaf order, exact.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Slot {
    pub v: [DVec3; 3],
    pub triangle: u32,
    pub shell: u32,
}

/// Outward unit pseudo-normals of a triangle's edges (from vertex k to k + 1) and
/// vertices. Its face's is computed from its vertices when needed (`exact::face_normal`):
/// they are at hand then, and a stored one was a cache miss of its own.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct SlotNormals {
    pub edge: [DVec3; 3],
    pub vertex: [DVec3; 3],
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum ShellKind {
    Solid,
    Cavity,
    Open,
}

#[derive(Clone, Copy, Debug)]
pub(crate) struct Shell {
    pub kind: ShellKind,
    /// Its subtree (a node or a pack).
    pub root: u32,
    pub lo: DVec3,
    pub hi: DVec3,
    pub triangles: usize,
}

/// First-order summary of a subtree for the far-field winding number.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Dipole {
    /// Sum of area times unit normal.
    pub vector_area: DVec3,
    /// Area-weighted centroid.
    pub centre: DVec3,
    /// Radius of a ball about `centre` holding the subtree.
    pub radius: f64,
    pub area: f64,
}
