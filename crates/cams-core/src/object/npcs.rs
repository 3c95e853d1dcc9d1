//! NPCS: a part's normalized coordinate space (paper 4.1.1, after Wang et al.).
//!
//! A part in its category-canonical orientation is mapped into the unit cube by its
//! bounding box, per axis as the reference implementation does: `(p - min) / (max - min)`.
//! The map scales axes differently, so normals map by the inverse transpose.

use glam::DVec3;

use crate::mesh::TriMesh;
use crate::rng::Rng;

/// The smallest box side used for the normalization, metres: keeps a flat part (a thin
/// lid) from dividing by zero.
const MIN_EXTENT: f64 = 1e-4;

/// The map between a part's frame and its NPCS cube.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Npcs {
    /// The bounding box's low corner in the part frame, metres.
    pub min: DVec3,
    /// The bounding box's sides, metres (each at least 0.1 mm).
    pub extent: DVec3,
}

impl Npcs {
    /// The NPCS of a part mesh given in its canonical frame.
    pub fn of_mesh(mesh: &TriMesh) -> Self {
        let (lo, hi) = mesh.bounds();
        Self {
            min: lo,
            extent: (hi - lo).max(DVec3::splat(MIN_EXTENT)),
        }
    }

    /// A part-frame point in NPCS (inside the unit cube for points of the part).
    pub fn npcs_from_part_point(&self, p: DVec3) -> DVec3 {
        (p - self.min) / self.extent
    }

    /// An NPCS point in the part frame.
    pub fn part_from_npcs_point(&self, q: DVec3) -> DVec3 {
        self.min + q * self.extent
    }

    /// A part-frame unit normal as an NPCS unit normal.
    pub fn npcs_from_part_normal(&self, n: DVec3) -> DVec3 {
        (n * self.extent).normalize_or_zero()
    }

    /// An NPCS unit normal as a part-frame unit normal.
    pub fn part_from_npcs_normal(&self, n: DVec3) -> DVec3 {
        (n / self.extent).normalize_or_zero()
    }
}

/// `count` points drawn uniformly by area on `mesh` (part frame), each as
/// `[x, y, z, nx, ny, nz]` in the part's NPCS ([`Npcs::of_mesh`]): the point mapped into
/// the unit box and its face's unit normal mapped by [`Npcs::npcs_from_part_normal`].
/// The same mesh, count and seed give the same points. A mesh without area gives none.
pub fn npcs_point_cloud(mesh: &TriMesh, count: usize, seed: u64) -> Vec<[f64; 6]> {
    let npcs = Npcs::of_mesh(mesh);
    let corners = |t: &[u32; 3]| t.map(|i| mesh.vertices[i as usize]);
    // Running sums of twice the triangle areas: a uniform draw below the total picks a
    // triangle with probability proportional to its area.
    let mut cumulative = Vec::with_capacity(mesh.triangles.len());
    let mut total = 0.0;
    for t in &mesh.triangles {
        let [a, b, c] = corners(t);
        total += (b - a).cross(c - a).length();
        cumulative.push(total);
    }
    if total.is_nan() || total <= 0.0 {
        return Vec::new();
    }
    let mut rng = Rng::new(seed ^ 0x9017_C10D_0000_0000);
    (0..count)
        .map(|_| {
            let pick = rng.unit() * total;
            let face = cumulative.partition_point(|c| *c <= pick).min(cumulative.len() - 1);
            let [a, b, c] = corners(&mesh.triangles[face]);
            // Uniform on the triangle: fold the unit square's upper half back inside.
            let (mut u, mut v) = (rng.unit(), rng.unit());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            let p = a + (b - a) * u + (c - a) * v;
            let n = (b - a).cross(c - a).normalize_or(DVec3::Y);
            let q = npcs.npcs_from_part_point(p);
            let m = npcs.npcs_from_part_normal(n);
            [q.x, q.y, q.z, m.x, m.y, m.z]
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cube(half: f64) -> TriMesh {
        let v = |x: f64, y: f64, z: f64| DVec3::new(x, y, z) * half;
        let vertices = vec![
            v(-1., -1., -1.),
            v(1., -1., -1.),
            v(1., 1., -1.),
            v(-1., 1., -1.),
            v(-1., -1., 1.),
            v(1., -1., 1.),
            v(1., 1., 1.),
            v(-1., 1., 1.),
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2],
            [4, 5, 6],
            [4, 6, 7],
            [0, 1, 5],
            [0, 5, 4],
            [2, 3, 7],
            [2, 7, 6],
            [1, 2, 6],
            [1, 6, 5],
            [0, 4, 7],
            [0, 7, 3],
        ];
        TriMesh::new(vertices, triangles)
    }

    #[test]
    fn point_clouds_lie_on_the_npcs_box_by_area_with_outward_normals_and_follow_the_seed() {
        let mesh = cube(0.05);
        let points = npcs_point_cloud(&mesh, 600, 1);
        for p in &points {
            let q = DVec3::new(p[0], p[1], p[2]);
            let n = DVec3::new(p[3], p[4], p[5]);
            // On a cube face: one coordinate at 0 or 1, and the normal points out of it.
            let on_face = (0..3).any(|i| {
                let out = if q[i] < 0.5 { -1.0 } else { 1.0 };
                (q[i] - 0.5).abs() > 0.5 - 1e-9 && (n - DVec3::AXES[i] * out).length() < 1e-9
            });
            assert!(on_face, "{q} {n}");
        }
        // Uniform by area: the six equal faces get about a sixth each.
        let top = points.iter().filter(|p| p[1] > 1.0 - 1e-9).count();
        assert!((70..=130).contains(&top), "{top} of 600 on the top face");
        assert_eq!(points, npcs_point_cloud(&mesh, 600, 1));
        assert_ne!(points, npcs_point_cloud(&mesh, 600, 2));
        assert!(npcs_point_cloud(&TriMesh::default(), 5, 1).is_empty());
    }

    #[test]
    fn points_and_normals_round_trip_and_normals_stay_normal() {
        let mesh = TriMesh::new(
            vec![
                DVec3::new(-0.1, 0.0, -0.2),
                DVec3::new(0.3, 0.01, 0.05),
                DVec3::new(0.0, 0.005, 0.1),
            ],
            vec![[0, 1, 2]],
        );
        let npcs = Npcs::of_mesh(&mesh);
        for v in &mesh.vertices {
            let q = npcs.npcs_from_part_point(*v);
            assert!(q.cmpge(DVec3::splat(-1e-12)).all() && q.cmple(DVec3::splat(1.0 + 1e-12)).all());
            assert!((npcs.part_from_npcs_point(q) - *v).length() < 1e-12);
        }
        // A normal stays perpendicular to a tangent after the (anisotropic) map.
        let (a, b, c) = (mesh.vertices[0], mesh.vertices[1], mesh.vertices[2]);
        let n = (b - a).cross(c - a).normalize();
        let nq = npcs.npcs_from_part_normal(n);
        let tq = npcs.npcs_from_part_point(b) - npcs.npcs_from_part_point(a);
        assert!(nq.dot(tq).abs() < 1e-12);
        assert!((npcs.part_from_npcs_normal(nq) - n).length() < 1e-12);
    }
}
