//! NPCS: a part's normalized coordinate space (paper 4.1.1, after Wang et al.).
//!
//! A part in its category-canonical orientation is mapped into the unit cube by its
//! bounding box, per axis as the reference implementation does: `(p - min) / (max - min)`.
//! The map scales axes differently, so normals map by the inverse transpose.

use glam::DVec3;

use crate::mesh::TriMesh;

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

#[cfg(test)]
mod tests {
    use super::*;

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
