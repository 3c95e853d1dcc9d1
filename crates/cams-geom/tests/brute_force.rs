//! Every query against brute force over all triangles, on every generated category's
//! part meshes (unions of overlapping closed shells, torus-like loops, thin blades and
//! lids), and on synthetic meshes with degenerate triangles and holes.

mod common;

use cams_core::mesh::TriMesh;
use cams_core::object::Category;
use cams_geom::{BuildQuality, MeshBvh, QueryScratch, Seed};
use common::*;
use glam::DVec3;

/// Brute-force facts about one point: nearest distance, winding number, and per shell
/// (component) the distance and winding number.
struct Brute {
    distance: f64,
    winding: f64,
    depth: Option<f64>,
}

fn brute(mesh: &TriMesh, shells: &[Vec<usize>], p: DVec3) -> Brute {
    let mut distance = f64::INFINITY;
    let mut winding = 0.0;
    let mut depth: Option<f64> = None;
    for shell in shells {
        let d = brute_distance(mesh, shell.iter().copied(), p);
        let w = brute_winding(mesh, shell.iter().copied(), p);
        distance = distance.min(d);
        winding += w;
        if w >= 0.5 {
            depth = Some(depth.unwrap_or(0.0).max(d));
        }
    }
    Brute {
        distance,
        winding,
        depth,
    }
}

/// Query points of every kind the tests need, with labels for messages.
fn query_points(mesh: &TriMesh, rng: &mut Rng) -> Vec<(DVec3, &'static str)> {
    let (lo, hi) = mesh.bounds();
    let centre = 0.5 * (lo + hi);
    let mut out = Vec::new();
    for _ in 0..25 {
        out.push((surface_point(mesh, rng).0, "on the surface"));
    }
    for _ in 0..12 {
        out.push((mesh.vertices[rng.index(mesh.vertices.len())], "at a vertex"));
    }
    for _ in 0..12 {
        let t = mesh.triangles[rng.index(mesh.triangles.len())];
        let (a, b) = (mesh.vertices[t[0] as usize], mesh.vertices[t[1] as usize]);
        out.push((a.lerp(b, rng.f64()), "on an edge"));
    }
    for _ in 0..10 {
        out.push((centre + rng.direction() * 1.0, "1 m away"));
    }
    for _ in 0..50 {
        let (s, n) = surface_point(mesh, rng);
        out.push((
            s + n * rng.range(-0.02, 0.02) + rng.direction() * rng.range(0.0, 0.002),
            "within 2 cm",
        ));
    }
    for _ in 0..30 {
        let (s, n) = surface_point(mesh, rng);
        out.push((s - n * rng.range(1e-4, 1.5e-3), "just inside a wall"));
    }
    out
}

#[test]
fn every_category_part_matches_brute_force() {
    for category in Category::ALL {
        for seed in 0..3 {
            let object = cams_shapes::generate(category, seed, &cams_shapes::Overrides::default());
            for part in &object.parts {
                let what = format!("{} seed {seed} {}", category.name(), part.name);
                check_mesh(&part.mesh, &what, seed * 31 + category as u64);
            }
        }
    }
}

fn check_mesh(mesh: &TriMesh, what: &str, seed: u64) {
    // Every build quality answers alike.
    let bvhs =
        [BuildQuality::Best, BuildQuality::Balanced, BuildQuality::Fast].map(|q| (q, MeshBvh::with_quality(mesh, q)));
    let summary = bvhs[0].1.summary();
    assert_eq!(
        summary.open_triangles, 0,
        "{what}: generated shells are closed: {summary:?}"
    );
    assert_eq!(summary.ignored_triangles, 0, "{what}: {summary:?}");
    let shells = components(mesh);
    let (lo, hi) = mesh.bounds();
    let tol = 1e-9 * (hi - lo).length();
    let mut rng = Rng::new(seed ^ 0x5eed);
    let mut inside_seen = 0;
    for (p, kind) in query_points(mesh, &mut rng) {
        let b = brute(mesh, &shells, p);
        for (quality, bvh) in &bvhs {
            let c = bvh.closest_point(p).unwrap();
            let at = format!("{what} ({quality:?}): {kind} {p:?}");
            assert!(
                (c.distance - b.distance).abs() <= tol,
                "{at}: {} vs {}",
                c.distance,
                b.distance
            );
            // The reported point is on the reported triangle, where the barycentrics say.
            let [ta, tb, tc] = tri(mesh, c.triangle as usize);
            let [u, v, w] = c.barycentric;
            assert!(
                (u + v + w - 1.0).abs() < 1e-12 && u >= -1e-12 && v >= -1e-12 && w >= -1e-12,
                "{at}"
            );
            assert!((u * ta + v * tb + w * tc).distance(c.point) < 1e-12, "{at}");
            assert!((p.distance(c.point) - c.distance).abs() < 1e-12, "{at}");
            assert!((c.normal.length() - 1.0).abs() < 1e-9, "{at}");

            let inside = b.winding >= 0.5;
            let sd = bvh.signed_distance(p);
            if b.distance > 1e-7 {
                assert_eq!(bvh.contains_point(p), inside, "{at}: winding {}", b.winding);
                assert_eq!(sd < 0.0, inside, "{at}: {sd}");
                assert!((bvh.winding_number(p) - b.winding).abs() < 1e-6, "{at}: {}", b.winding);
            }
            if sd < 0.0 && inside {
                inside_seen += usize::from(*quality == BuildQuality::Best);
                let depth = b.depth.unwrap_or(b.distance);
                assert!((-sd - depth).abs() <= tol, "{at}: {sd} vs depth {depth}");
            } else if sd >= 0.0 {
                assert!((sd - b.distance).abs() <= tol, "{at}: {sd} vs {}", b.distance);
            }
            // The early-out radius: a hit within it is the same hit, none beyond it.
            let r = 0.5 * b.distance;
            if b.distance > 1e-9 {
                assert!(bvh.closest_point_within(p, r).is_none(), "{at}");
            }
            assert_eq!(bvh.closest_point_within(p, 2.0 * b.distance + 1e-9), Some(c), "{at}");
        }
    }
    assert!(inside_seen >= 20, "{what}: only {inside_seen} inside points");
}

#[test]
fn rays_match_brute_force() {
    for category in Category::ALL {
        let object = cams_shapes::generate(category, 3, &cams_shapes::Overrides::default());
        for part in &object.parts {
            let mesh = &part.mesh;
            let bvh = MeshBvh::new(mesh);
            let (lo, hi) = mesh.bounds();
            let scale = (hi - lo).length();
            let mut rng = Rng::new(category as u64 + 99);
            for k in 0..60 {
                let origin = lo.lerp(hi, rng.f64()) + rng.direction() * scale * rng.f64();
                let (dir, max_t) = match k % 3 {
                    // Aimed at a surface point, unit and non-unit directions.
                    0 => ((surface_point(mesh, &mut rng).0 - origin).normalize(), 10.0),
                    1 => ((surface_point(mesh, &mut rng).0 - origin) * 3.0, 0.9 / 3.0),
                    _ => (rng.direction(), rng.range(0.0, scale)),
                };
                let at = format!("{} {}: ray {origin:?} {dir:?}", category.name(), part.name);
                let got = bvh.cast_ray(origin, dir, max_t);
                match brute_ray(mesh, origin, dir, max_t) {
                    None => assert!(got.is_none(), "{at}: {got:?}"),
                    Some((t, i)) => {
                        let h = got.unwrap_or_else(|| panic!("{at}: missed t = {t}"));
                        assert!((h.t - t).abs() <= 1e-12 * (1.0 + t), "{at}: {} vs {t}", h.t);
                        assert!(h.triangle as usize == i || (h.t - t).abs() < 1e-15, "{at}");
                        assert!((origin + h.t * dir).distance(h.point) < 1e-9 * scale, "{at}");
                    }
                }
            }
            assert!(bvh.cast_ray(lo, DVec3::ZERO, 1.0).is_none());
            assert!(bvh.cast_ray(lo, DVec3::X, f64::NAN).is_none());
        }
    }
}

#[test]
fn single_queries_asked_again_and_again_equal_batched_ones() {
    // Asked often enough about the same spots, single searches end at triangles whose
    // certificates prove them nearest (no tree search); batched ones always search the
    // tree. Both must give the same answers, to the bit, and brute force's distances.
    let mut meshes = vec![bumpy_sphere(DVec3::new(0.02, 0.15, -0.01), 0.15, 50, 100, 0.1)];
    let kettle = cams_shapes::generate(Category::Kettle, 4, &cams_shapes::Overrides::default());
    meshes.extend(kettle.parts.into_iter().map(|part| part.mesh));
    let mut scratch = QueryScratch::default();
    for (m, mesh) in meshes.iter().enumerate() {
        let bvh = MeshBvh::new(mesh);
        let mut rng = Rng::new(40 + m as u64);
        // Three spots, 2 cm around each, either side of the surface.
        let spots: Vec<DVec3> = (0..3).map(|_| surface_point(mesh, &mut rng).0).collect();
        let mut points = Vec::new();
        while points.len() < 600 {
            let (s, n) = surface_point(mesh, &mut rng);
            if spots.iter().any(|c| c.distance(s) < 0.02) {
                points.push(s + n * rng.range(-0.02, 0.02));
            }
        }
        for _ in 0..40 {
            for p in &points {
                std::hint::black_box(bvh.closest_point(*p));
            }
        }
        let mut batched = vec![None; points.len()];
        bvh.closest_points(&points, f64::INFINITY, &mut scratch, &mut batched);
        let mut signed = vec![0.0; points.len()];
        bvh.signed_distances(&points, &mut scratch, &mut signed);
        let shells = components(mesh);
        for ((p, c), sd) in points.iter().zip(&batched).zip(&signed) {
            assert_eq!(bvh.closest_point(*p), *c, "mesh {m}: {p:?}");
            assert_eq!(bvh.signed_distance(*p), *sd, "mesh {m}: {p:?}");
            let d = shells
                .iter()
                .map(|s| brute_distance(mesh, s.iter().copied(), *p))
                .fold(f64::INFINITY, f64::min);
            assert!((c.unwrap().distance - d).abs() < 1e-12, "mesh {m}: {p:?}");
        }
    }
}

#[test]
fn batched_queries_equal_single_ones() {
    let mut scratch = QueryScratch::default();
    let mut meshes = vec![(bumpy_sphere(DVec3::new(0.02, 0.15, -0.01), 0.15, 30, 60, 0.1), 3)];
    for (category, seed) in [(Category::Kettle, 1), (Category::Laptop, 2), (Category::Scissors, 0)] {
        let object = cams_shapes::generate(category, seed, &cams_shapes::Overrides::default());
        meshes.extend(object.parts.into_iter().map(|part| (part.mesh, seed)));
    }
    for (m, (mesh, seed)) in meshes.iter().enumerate() {
        let bvh = MeshBvh::new(mesh);
        let mut rng = Rng::new(*seed);
        let points: Vec<DVec3> = (0..3000)
            .map(|i| match i % 3 {
                0 => query_points(mesh, &mut rng)[0].0,
                _ => {
                    let (s, n) = surface_point(mesh, &mut rng);
                    s + n * rng.range(-0.02, 0.02)
                }
            })
            .collect();
        let mut sd = vec![0.0; points.len()];
        bvh.signed_distances(&points, &mut scratch, &mut sd);
        for (p, d) in points.iter().zip(&sd) {
            assert_eq!(*d, bvh.signed_distance(*p), "{p:?}");
        }
        let mut inside = vec![false; points.len()];
        bvh.contains_points(&points, &mut scratch, &mut inside);
        for (p, c) in points.iter().zip(&inside) {
            assert_eq!(*c, bvh.contains_point(*p), "{p:?}");
        }
        for radius in [f64::INFINITY, 0.005] {
            let mut out = vec![None; points.len()];
            bvh.closest_points(&points, radius, &mut scratch, &mut out);
            for (p, c) in points.iter().zip(&out) {
                assert_eq!(*c, bvh.closest_point_within(*p, radius), "{p:?}");
            }
            // Visited in the given order (here random), the same answers.
            let mut in_order = vec![None; points.len()];
            bvh.closest_points_in_order(&points, radius, &mut scratch, &mut in_order);
            assert_eq!(in_order, out);
            // Tracked: without seeds, then from the seeds of the points 3 mm off (the
            // next frame's), of other points altogether, and of another mesh's tree.
            let mut seeds = vec![Seed::NONE; points.len()];
            let mut tracked = vec![None; points.len()];
            bvh.closest_points_tracked(&points, radius, &mut scratch, &mut seeds, &mut tracked);
            assert_eq!(tracked, out);
            assert!(seeds.iter().zip(&out).all(|(s, c)| (*s != Seed::NONE) == c.is_some()));
            let moved: Vec<DVec3> = points.iter().map(|p| *p + DVec3::new(0.003, -0.001, 0.002)).collect();
            let mut expected = vec![None; points.len()];
            bvh.closest_points(&moved, radius, &mut scratch, &mut expected);
            bvh.closest_points_tracked(&moved, radius, &mut scratch, &mut seeds, &mut tracked);
            assert_eq!(tracked, expected);
            seeds.reverse();
            bvh.closest_points_tracked(&points, radius, &mut scratch, &mut seeds, &mut tracked);
            assert_eq!(tracked, out);
            // (The next mesh's: another tree, larger or smaller.)
            let other = MeshBvh::new(&meshes[(m + 1) % meshes.len()].0);
            let mut foreign = vec![Seed::NONE; points.len()];
            other.closest_points_tracked(&points, f64::INFINITY, &mut scratch, &mut foreign, &mut expected);
            bvh.closest_points_tracked(&points, radius, &mut scratch, &mut foreign, &mut tracked);
            assert_eq!(tracked, out);
        }
        // Small batches are not reordered, and must agree too.
        let mut few = vec![0.0; 10];
        bvh.signed_distances(&points[..10], &mut scratch, &mut few);
        assert_eq!(few, sd[..10]);
    }
}

/// A closed sphere with degenerate triangles mixed in: repeated indices, collinear and
/// coincident vertices, missing and non-finite vertices.
#[test]
fn degenerate_triangles_are_ignored() {
    let clean = bumpy_sphere(DVec3::new(0.1, 0.2, 0.3), 0.1, 12, 24, 0.1);
    let mut mesh = clean.clone();
    let n = mesh.vertices.len() as u32;
    let [a, b] = [mesh.vertices[5], mesh.vertices[6]];
    mesh.vertices.push(a.lerp(b, 0.5)); // n: on the segment a-b
    mesh.vertices.push(a); // n + 1: a duplicate of vertex 5
    mesh.vertices.push(DVec3::new(f64::NAN, 0.0, 0.0)); // n + 2
    let extra = [
        [5, 6, n],
        [5, 5, 7],
        [7, 7, 7],
        [5, n + 1, 6],
        [1, 2, n + 2],
        [1, 2, n + 3],
        [n, 6, 5],
    ];
    for (i, t) in extra.iter().enumerate() {
        mesh.triangles.insert(3 * i + 1, *t);
    }
    let bvh = MeshBvh::new(&mesh);
    let s = bvh.summary();
    assert_eq!(s.ignored_triangles, extra.len(), "{s:?}");
    assert_eq!((s.solid_shells, s.open_triangles), (1, 0), "{s:?}");
    let all = 0..clean.triangles.len();
    let mut rng = Rng::new(3);
    for _ in 0..300 {
        let (q, nrm) = surface_point(&clean, &mut rng);
        let p = q + nrm * rng.range(-0.03, 0.03);
        let d = brute_distance(&clean, all.clone(), p);
        let c = bvh.closest_point(p).unwrap();
        assert!((c.distance - d).abs() < 1e-12, "{p:?}");
        assert!(c.point.is_finite() && c.normal.is_finite());
        let valid = mesh.triangles[c.triangle as usize];
        assert!(!extra.contains(&valid), "reported a degenerate triangle");
        let sd = bvh.signed_distance(p);
        assert!(sd.is_finite());
        if d > 1e-7 {
            assert_eq!(sd < 0.0, brute_winding(&clean, all.clone(), p) >= 0.5, "{p:?}");
        }
    }
    // Nothing valid at all: an empty BVH.
    let only_bad = TriMesh::new(mesh.vertices.clone(), extra.to_vec());
    let empty = MeshBvh::new(&only_bad);
    assert!(empty.closest_point(DVec3::ZERO).is_none());
    assert_eq!(empty.signed_distance(DVec3::ZERO), f64::INFINITY);
}

/// A closed sphere with 1-3 triangles removed: the winding-number fallback still
/// classifies points that are clearly inside or outside.
#[test]
fn slightly_open_meshes_classify_clear_points() {
    let centre = DVec3::new(0.0, 0.1, 0.0);
    let radius = 0.08;
    let closed = bumpy_sphere(centre, radius, 20, 40, 0.05);
    for (k, removed) in [vec![7], vec![100, 101], vec![300, 500, 501]].into_iter().enumerate() {
        let mut mesh = closed.clone();
        for i in removed.iter().rev() {
            mesh.triangles.remove(*i);
        }
        let bvh = MeshBvh::new(&mesh);
        let s = bvh.summary();
        assert_eq!((s.solid_shells, s.open_triangles), (0, mesh.triangles.len()), "{s:?}");
        let all = 0..mesh.triangles.len();
        let mut rng = Rng::new(k as u64);
        for _ in 0..400 {
            let r = rng.range(0.0, 2.0) * radius;
            if (0.8 * radius..1.2 * radius).contains(&r) {
                continue;
            }
            let p = centre + rng.direction() * r;
            let inside = r < radius;
            let w = bvh.winding_number(p);
            let exact = brute_winding(&mesh, all.clone(), p);
            assert!((w - exact).abs() < 0.02, "{p:?}: {w} vs {exact}");
            assert_eq!(bvh.contains_point(p), inside, "{p:?}: winding {w}");
            let sd = bvh.signed_distance(p);
            assert_eq!(sd < 0.0, inside, "{p:?}");
            assert!((sd.abs() - brute_distance(&mesh, all.clone(), p)).abs() < 1e-12);
        }
    }
}

/// Tetrahedra shrinking and crowding towards a point, each an eighth closer and smaller
/// than the one before, then a sphere of 2,000 triangles beside them: the trees over
/// such clusters are deep and lopsided, where a traversal needs most of its stack, and the
/// sphere's search starts from the seed grid. Every answer as brute force gives it.
#[test]
fn deep_lopsided_trees_answer_like_brute_force() {
    let mut mesh = bumpy_sphere(DVec3::new(0.3, 0.0, 0.0), 0.05, 20, 50, 0.1);
    let corners = [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z];
    for k in 0..120 {
        let scale = 0.05 * 0.875f64.powi(k);
        let at = DVec3::new(scale, 0.3 * scale, -0.2 * scale);
        let first = mesh.vertices.len() as u32;
        mesh.vertices.extend(corners.iter().map(|c| at + scale * *c));
        mesh.triangles
            .extend([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]].map(|t| t.map(|i| first + i)));
    }
    let shells = components(&mesh);
    let bvh = MeshBvh::new(&mesh);
    assert_eq!(bvh.summary().solid_shells, 121);
    let mut rng = Rng::new(11);
    let mut points: Vec<DVec3> = query_points(&mesh, &mut rng).into_iter().map(|(p, _)| p).collect();
    // Points among the smallest tetrahedra, and far from them.
    points.extend((0..200).map(|i| rng.direction() * 0.05 * 0.875f64.powi(i % 120) * rng.range(0.0, 3.0)));
    let tol = 1e-12;
    let mut scratch = QueryScratch::default();
    let mut batched = vec![0.0; points.len()];
    bvh.signed_distances(&points, &mut scratch, &mut batched);
    for (p, sd_batched) in points.iter().zip(&batched) {
        let b = brute(&mesh, &shells, *p);
        let c = bvh.closest_point(*p).expect("a surface");
        assert!(
            (c.distance - b.distance).abs() <= tol,
            "{p:?}: {} vs {}",
            c.distance,
            b.distance
        );
        let sd = bvh.signed_distance(*p);
        assert_eq!(sd, *sd_batched, "{p:?}");
        if b.distance > 1e-9 {
            assert_eq!(sd < 0.0, b.winding >= 0.5, "{p:?}: {sd}, winding {}", b.winding);
        }
        assert!((sd.abs() - b.depth.unwrap_or(b.distance)).abs() <= tol, "{p:?}: {sd}");
    }
}
