//! What the signed distance means for unions, cavities and odd input.

mod common;

use cams_core::mesh::TriMesh;
use cams_geom::{MeshBvh, QueryScratch};
use common::*;
use glam::DVec3;

fn sphere(centre: DVec3, radius: f64) -> TriMesh {
    bumpy_sphere(centre, radius, 40, 80, 0.0)
}

#[test]
fn overlapping_shells_form_their_union() {
    // A "body" and a "spout" that enters it.
    let mut mesh = sphere(DVec3::ZERO, 0.1);
    mesh.append(&sphere(DVec3::new(0.1, 0.0, 0.0), 0.04));
    let bvh = MeshBvh::new(&mesh);
    assert_eq!(bvh.summary().solid_shells, 2);
    // Inside the body, 5 mm from the spout's wall that lies inside the body: inside,
    // and the depth is the body's (the spout's wall is not the union's boundary).
    let p = DVec3::new(0.055, 0.0, 0.0);
    assert!(bvh.contains_point(p));
    assert!((bvh.closest_point(p).unwrap().distance - 0.005).abs() < 2e-4);
    let body_depth = 0.1 - 0.055;
    assert!(
        (bvh.signed_distance(p) + body_depth).abs() < 2e-4,
        "{}",
        bvh.signed_distance(p)
    );
    assert!((bvh.winding_number(p) - 1.0).abs() < 1e-12);
    // Inside both: winding 2, depth the larger of the two (0.01 below the body's
    // surface, 0.03 below the spout's; the true depth is larger still, since the spout's
    // nearest wall point lies inside the body: the value never overstates).
    let q = DVec3::new(0.09, 0.0, 0.0);
    assert!((bvh.winding_number(q) - 2.0).abs() < 1e-12);
    assert!(
        (bvh.signed_distance(q) + 0.03).abs() < 2e-4,
        "{}",
        bvh.signed_distance(q)
    );
    // Inside the spout only, outside the body.
    let r = DVec3::new(0.125, 0.0, 0.0);
    assert!(bvh.contains_point(r));
    assert!((bvh.signed_distance(r) + 0.015).abs() < 2e-4);
    // Outside both.
    let s = DVec3::new(0.2, 0.0, 0.0);
    assert!((bvh.signed_distance(s) - 0.06).abs() < 2e-4);
}

#[test]
fn inward_shells_are_cavities() {
    // A hollow ball: outer wall r = 0.1, cavity r = 0.06.
    let mut mesh = sphere(DVec3::ZERO, 0.1);
    let mut cavity = sphere(DVec3::ZERO, 0.06);
    cavity.triangles.iter_mut().for_each(|t| t.swap(1, 2));
    mesh.append(&cavity);
    let bvh = MeshBvh::new(&mesh);
    let s = bvh.summary();
    assert_eq!((s.solid_shells, s.cavity_shells), (1, 1));
    let wall = DVec3::new(0.07, 0.0, 0.0);
    assert!(bvh.contains_point(wall));
    assert!(
        (bvh.signed_distance(wall) + 0.01).abs() < 2e-4,
        "{}",
        bvh.signed_distance(wall)
    );
    let hollow = DVec3::new(0.02, 0.0, 0.0);
    assert!(!bvh.contains_point(hollow));
    assert!((bvh.signed_distance(hollow) - 0.04).abs() < 2e-4);
    assert!(bvh.winding_number(hollow).abs() < 1e-12);
}

#[test]
fn odd_inputs_do_not_panic() {
    let bvh = MeshBvh::new(&sphere(DVec3::ZERO, 0.1));
    let nan = DVec3::new(f64::NAN, 0.0, 0.0);
    assert!(bvh.closest_point(nan).is_none());
    assert!(bvh.signed_distance(nan).is_nan());
    assert!(!bvh.contains_point(nan));
    assert!(bvh.closest_point_within(DVec3::ZERO, -1.0).is_none());
    assert!(bvh.closest_point_within(DVec3::ZERO, 0.05).is_none());
    // Far away every triangle ties within the f32 margin; still exact (slowly).
    let p = DVec3::splat(1e4);
    let far = bvh.closest_point(p).unwrap();
    let mesh = sphere(DVec3::ZERO, 0.1);
    assert_eq!(far.distance, brute_distance(&mesh, 0..mesh.triangles.len(), p));
    let mut scratch = QueryScratch::default();
    let mut out = vec![0.0; 3];
    bvh.signed_distances(&[nan, DVec3::ZERO, DVec3::X], &mut scratch, &mut out);
    assert!(out[0].is_nan() && out[1] < 0.0 && out[2] > 0.0);

    let empty = MeshBvh::new(&TriMesh::default());
    assert!(empty.closest_point(DVec3::ZERO).is_none());
    assert_eq!(empty.signed_distance(DVec3::ZERO), f64::INFINITY);
    assert!(!empty.contains_point(DVec3::ZERO));
    assert_eq!(empty.winding_number(DVec3::ZERO), 0.0);
    assert!(empty.cast_ray(DVec3::ZERO, DVec3::X, 1.0).is_none());
    empty.signed_distances(&[DVec3::ZERO], &mut scratch, &mut out[..1]);
    assert_eq!(out[0], f64::INFINITY);
    let mut cps = vec![None; 2];
    empty.closest_points(&[DVec3::ZERO, DVec3::X], 1.0, &mut scratch, &mut cps);
    assert_eq!(cps, vec![None, None]);

    // A lone triangle: an open group, winding number from its solid angle.
    let one = MeshBvh::new(&TriMesh::new(vec![DVec3::ZERO, DVec3::X, DVec3::Y], vec![[0, 1, 2]]));
    assert_eq!(one.summary().open_triangles, 1);
    assert!(!one.contains_point(DVec3::new(0.2, 0.2, 0.1)));
    assert!((one.signed_distance(DVec3::new(0.2, 0.2, -0.1)) - 0.1).abs() < 1e-12);
}

#[test]
fn the_bvh_is_shared_between_threads() {
    fn shareable<T: Send + Sync>() {}
    shareable::<MeshBvh>();
    shareable::<QueryScratch>();
    let bvh = std::sync::Arc::new(MeshBvh::new(&sphere(DVec3::ZERO, 0.1)));
    let handles: Vec<_> = (0..2)
        .map(|i| {
            let bvh = bvh.clone();
            std::thread::spawn(move || bvh.signed_distance(DVec3::new(0.05 * i as f64, 0.0, 0.0)))
        })
        .collect();
    let d: Vec<f64> = handles.into_iter().map(|h| h.join().unwrap()).collect();
    assert!(d[0] < -0.09 && d[1] < -0.04);
}

#[test]
fn many_tied_triangles_at_a_pole() {
    // 200 triangles meet at each pole: more ties than the exact finish keeps. Above the
    // pole (outside a convex mesh) the nearest point is the pole itself.
    let mesh = bumpy_sphere(DVec3::ZERO, 0.1, 20, 200, 0.0);
    let bvh = MeshBvh::new(&mesh);
    let pole = mesh.vertices[0];
    let points: Vec<DVec3> = (1..100).map(|i| pole * (1.0 + 0.01 * i as f64)).collect();
    let mut scratch = QueryScratch::default();
    let mut out = vec![None; points.len()];
    bvh.closest_points(&points, f64::INFINITY, &mut scratch, &mut out);
    for (p, c) in points.iter().zip(&out) {
        let single = bvh.closest_point(*p);
        assert_eq!(*c, single);
        let c = single.unwrap();
        assert!((c.distance - p.distance(pole)).abs() < 1e-15, "{p:?}");
        assert!(c.point.distance(pole) < 1e-15);
        assert!(
            (c.normal - DVec3::Y).length() < 1e-9,
            "vertex pseudo-normal {:?}",
            c.normal
        );
        assert!(bvh.signed_distance(*p) > 0.0);
    }
}
