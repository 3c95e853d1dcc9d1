//! Signed distances against trimesh (tools/check_penetration.py), an independent
//! implementation. Skipped with a note when python3, numpy, scipy, trimesh or rtree are
//! missing, except under `CAMS_REQUIRE_CROSSCHECKS=1` (as in CI), where they must exist.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use cams_core::mesh::TriMesh;
use cams_core::object::Category;
use cams_geom::MeshBvh;
use common::*;

fn tools() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools")
}

fn have_trimesh() -> bool {
    let present = Command::new("python3")
        .args(["-c", "import numpy, scipy, trimesh, rtree"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !present {
        assert!(
            std::env::var("CAMS_REQUIRE_CROSSCHECKS").as_deref() != Ok("1"),
            "python3 with numpy, scipy, trimesh and rtree is required (CAMS_REQUIRE_CROSSCHECKS=1)"
        );
        eprintln!("note: python3 with numpy, scipy, trimesh and rtree not installed; skipping the trimesh cross-check");
    }
    present
}

/// Single closed shells only: trimesh signs a point by the face normal of its nearest
/// triangle (or by ray parity), which is not the union's answer where shells overlap
/// (inside the kettle body near the spout's inner wall). So: the laptop lid (one
/// shell), the kettle's body shell alone, and a scissors finger loop (a torus).
fn meshes() -> Vec<(String, TriMesh)> {
    let lid = cams_shapes::generate(Category::Laptop, 4, &cams_shapes::Overrides::default()).parts[1]
        .mesh
        .clone();
    let kettle = &cams_shapes::generate(Category::Kettle, 2, &cams_shapes::Overrides::default()).parts[0].mesh;
    let body = components(kettle).into_iter().max_by_key(|c| c.len()).unwrap();
    let scissors = &cams_shapes::generate(Category::Scissors, 1, &cams_shapes::Overrides::default()).parts[0].mesh;
    let rings: Vec<TriMesh> = components(scissors)
        .iter()
        .map(|c| scissors.submesh(c))
        .filter(|m| m.topology().euler_characteristic() == 0)
        .collect();
    assert!(!rings.is_empty(), "the scissors have a ring-like loop");
    vec![
        ("laptop lid".to_string(), lid),
        ("kettle body".to_string(), kettle.submesh(&body)),
        ("scissors loop".to_string(), rings[0].clone()),
    ]
}

#[test]
fn signed_distances_agree_with_trimesh() {
    if !have_trimesh() {
        return;
    }
    let dir = std::env::temp_dir().join(format!("cams-geom-trimesh-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, mesh) in meshes() {
        let bvh = MeshBvh::new(&mesh);
        assert_eq!(bvh.summary().solid_shells, 1, "{name}");
        let mut rng = Rng::new(11);
        let (lo, hi) = mesh.bounds();
        let mut points = Vec::new();
        while points.len() < 300 {
            let p = match points.len() % 3 {
                0 => {
                    let (s, n) = surface_point(&mesh, &mut rng);
                    s + n * rng.range(-0.02, 0.02)
                }
                1 => {
                    let (s, n) = surface_point(&mesh, &mut rng);
                    s - n * rng.range(1e-4, 2e-3)
                }
                _ => lo.lerp(hi, rng.f64()) + rng.direction() * 0.01,
            };
            // Away from the surface, where the sign is unambiguous.
            if bvh.signed_distance(p).abs() > 1e-5 {
                points.push(p);
            }
        }
        let obj = dir.join("mesh.obj");
        let txt = dir.join("points.txt");
        std::fs::write(&obj, obj_text(&mesh)).unwrap();
        let lines: String = points
            .iter()
            .map(|p| format!("{:.17e} {:.17e} {:.17e}\n", p.x, p.y, p.z))
            .collect();
        std::fs::write(&txt, lines).unwrap();
        let out = Command::new("python3")
            .arg(tools().join("check_penetration.py"))
            .args([&obj, &txt])
            .output()
            .unwrap();
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        let theirs: Vec<f64> = String::from_utf8(out.stdout)
            .unwrap()
            .lines()
            .map(|l| l.trim().parse().unwrap())
            .collect();
        assert_eq!(theirs.len(), points.len(), "{name}");
        let mut inside = 0;
        let mut worst: f64 = 0.0;
        for (p, t) in points.iter().zip(&theirs) {
            let ours = bvh.signed_distance(*p);
            // trimesh is positive inside. Its closest point is not always exact (up to
            // 2e-5 m off brute force on these meshes), hence the 0.1 mm tolerance.
            assert!(
                (ours + t).abs() < 1e-4,
                "{name}: {p:?}: cams-geom {ours}, trimesh {}",
                -t
            );
            worst = worst.max((ours + t).abs());
            inside += usize::from(ours < 0.0);
        }
        assert!(inside >= 50, "{name}: only {inside} points inside");
        eprintln!(
            "{name}: {} points, {inside} inside, largest difference {worst:.1e} m",
            points.len()
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}
