//! Point clouds on part surfaces, the planner's view of an object: points drawn
//! uniformly by area, expressed in the part's NPCS with NPCS normals.

use cams_core::mesh::TriMesh;
use cams_core::object::Npcs;
use glam::DVec3;

use crate::rng::Rng;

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

    #[test]
    fn points_lie_on_the_box_faces_by_area_and_repeat_with_the_seed() {
        // A 2 x 1 x 1 box: the two 1 x 1 ends hold 2 / 10 of the area.
        let square = [(0.0, 0.0), (2.0, 0.0), (2.0, 1.0), (0.0, 1.0)].map(|(x, z)| glam::DVec2::new(x, z));
        let mesh = crate::primitives::extrude(&square, 0.0, 1.0);
        let points = npcs_point_cloud(&mesh, 4000, 3);
        assert_eq!(points, npcs_point_cloud(&mesh, 4000, 3));
        assert_ne!(points, npcs_point_cloud(&mesh, 4000, 4));
        let mut ends = 0;
        for p in &points {
            assert!(p[..3].iter().all(|x| (-1e-12..=1.0 + 1e-12).contains(x)), "{p:?}");
            // On a face: one coordinate at 0 or 1, the normal along that axis, outward.
            let axis = (0..3)
                .find(|&k| p[k].abs() < 1e-9 || (p[k] - 1.0).abs() < 1e-9)
                .unwrap();
            let outward = if p[axis] < 0.5 { -1.0 } else { 1.0 };
            assert!((p[3 + axis] - outward).abs() < 1e-9, "{p:?}");
            ends += usize::from(axis == 0);
        }
        let share = ends as f64 / points.len() as f64;
        assert!((share - 0.2).abs() < 0.03, "{share}");
    }
}
