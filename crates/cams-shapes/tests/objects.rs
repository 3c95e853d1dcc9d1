//! The generated instances against the conventions the rest of cams relies on.

use cams_core::mesh::TriMesh;
use cams_core::object::{ArticulatedObject, Category, JointKind, Rigid};
use cams_shapes::{Overrides, generate, size_of, size_range};
use glam::DVec3;

/// Seeds 0..20, or 0..N with `CAMS_SHAPES_SEEDS=N` for a longer sweep.
fn seeds() -> std::ops::Range<u64> {
    0..std::env::var("CAMS_SHAPES_SEEDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(20)
}

fn default(category: Category, seed: u64) -> ArticulatedObject {
    generate(category, seed, &Overrides::default())
}

/// The connected components of a mesh (by shared vertices), each as its own mesh.
fn shells(mesh: &TriMesh) -> Vec<TriMesh> {
    mesh.connected_components().iter().map(|c| mesh.submesh(c)).collect()
}

/// Every mesh requirement; returns the number of ring-like (genus 1) shells per part.
fn check_meshes(object: &ArticulatedObject, what: &str) -> Vec<usize> {
    let mut rings = Vec::new();
    for part in &object.parts {
        let m = &part.mesh;
        assert_eq!(m.defect(), None, "{what} {}", part.name);
        let mut ring_count = 0;
        for (i, s) in shells(m).iter().enumerate() {
            let topo = s.topology();
            assert!(
                topo.is_closed_and_oriented(),
                "{what} {} shell {i}: {topo:?}",
                part.name
            );
            assert!(
                s.signed_volume() > 0.0,
                "{what} {} shell {i}: volume {}",
                part.name,
                s.signed_volume()
            );
            match topo.euler_characteristic() {
                2 => {}
                0 => ring_count += 1,
                e => panic!("{what} {} shell {i}: Euler characteristic {e}", part.name),
            }
        }
        rings.push(ring_count);
    }
    rings
}

fn bounds(object: &ArticulatedObject) -> (DVec3, DVec3) {
    object
        .parts
        .iter()
        .map(|p| p.mesh.bounds())
        .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
        .unwrap()
}

fn moved(object: &ArticulatedObject, value: f64) -> TriMesh {
    let pose = object.joints[0].parent_from_child(value);
    let mut m = object.parts[1].mesh.clone();
    for v in &mut m.vertices {
        *v = pose.transform_point(*v);
    }
    m
}

fn samples(object: &ArticulatedObject) -> Vec<f64> {
    let [lo, hi] = object.joints[0].limits();
    (0..10).map(|i| lo + (hi - lo) * i as f64 / 9.0).collect()
}

#[test]
fn every_category_meets_the_structure_and_mesh_conventions() {
    for category in Category::ALL {
        let info = category.info();
        for seed in seeds() {
            let what = format!("{} seed {seed}", info.name);
            let o = default(category, seed);
            assert_eq!(o.validate(), Ok(()), "{what}");
            assert_eq!(o.category, Some(category));
            let names: Vec<&str> = o.parts.iter().map(|p| p.name.as_str()).collect();
            assert_eq!(names, info.parts, "{what}");
            match info.joint_limits {
                None => assert!(o.joints.is_empty(), "{what}"),
                Some(limits) => {
                    let j = &o.joints[0];
                    let (name, axis) = match category {
                        Category::Laptop => ("hinge", DVec3::NEG_X),
                        Category::Bucket => ("pivots", DVec3::NEG_X),
                        _ => ("pivot", DVec3::Y),
                    };
                    assert_eq!((j.name.as_str(), j.parent, j.child), (name, 0, 1), "{what}");
                    assert_eq!(j.parent_from_child_rest, Rigid::IDENTITY);
                    let JointKind::Revolute {
                        axis: a,
                        pivot,
                        limits: l,
                    } = &j.kind
                    else {
                        panic!("{what}: not revolute")
                    };
                    assert_eq!((*a, *l), (axis, limits), "{what}");
                    if matches!(category, Category::Scissors | Category::Pliers) {
                        assert_eq!(*pivot, DVec3::ZERO, "{what}");
                    }
                }
            }

            let rings = check_meshes(&o, &what);
            let expected_rings = if category == Category::Scissors {
                vec![1, 1]
            } else {
                vec![0; o.parts.len()]
            };
            assert_eq!(rings, expected_rings, "{what}: ring-like shells per part");

            let counts: Vec<usize> = o.parts.iter().map(|p| p.mesh.triangles.len()).collect();
            assert!(counts.iter().all(|n| (1000..=8000).contains(n)), "{what}: {counts:?}");
            assert!(
                (2000..=12000).contains(&counts.iter().sum::<usize>()),
                "{what}: {counts:?}"
            );

            let (lo, _) = bounds(&o);
            assert!(lo.y.abs() < 1e-12, "{what}: lowest point at y = {}", lo.y);
            let [a, b] = size_range(category);
            let size = size_of(category, &o);
            assert!(a <= size && size <= b, "{what}: size {size}");
        }
    }
}

#[test]
fn generation_is_deterministic_and_seeds_differ_in_proportions() {
    for category in Category::ALL {
        assert_eq!(default(category, 5), default(category, 5));
        let sized = Overrides { size: Some(0.2) };
        assert_eq!(generate(category, 9, &sized), generate(category, 9, &sized));
        // Shape descriptors that ignore scale: per-part extents and volume over size.
        let descriptor = |seed: u64| -> Vec<f64> {
            let o = default(category, seed);
            let s = size_of(category, &o);
            o.parts
                .iter()
                .flat_map(|p| {
                    let (lo, hi) = p.mesh.bounds();
                    let e = (hi - lo) / s;
                    [e.x, e.y, e.z, p.mesh.signed_volume().cbrt() / s]
                })
                .collect()
        };
        let ds: Vec<Vec<f64>> = (0..10).map(descriptor).collect();
        for i in 0..ds.len() {
            for j in 0..i {
                let diff = ds[i]
                    .iter()
                    .zip(&ds[j])
                    .map(|(a, b)| (a - b).abs() / a.abs().max(b.abs()))
                    .fold(0.0, f64::max);
                assert!(
                    diff > 0.02,
                    "{} seeds {i} and {j} differ by {diff} only",
                    category.name()
                );
            }
        }
    }
}

#[test]
fn overridden_sizes_are_met_and_extremes_stay_valid() {
    for category in Category::ALL {
        let [lo, hi] = size_range(category);
        for seed in seeds() {
            for size in [0.5 * lo, lo, 0.5 * (lo + hi), hi, 2.0 * hi] {
                let what = format!("{} seed {seed} size {size}", category.name());
                let o = generate(category, seed, &Overrides { size: Some(size) });
                let got = size_of(category, &o);
                assert!((got / size - 1.0).abs() < 1e-6, "{what}: got {got}");
                if size < lo || size > hi {
                    assert_eq!(o.validate(), Ok(()), "{what}");
                    check_meshes(&o, &what);
                    assert!(bounds(&o).0.y.abs() < 1e-12, "{what}");
                }
            }
        }
        // Out of range is clamped; non-finite is ignored.
        let big = generate(category, 4, &Overrides { size: Some(100.0) });
        assert!((size_of(category, &big) / (2.0 * hi) - 1.0).abs() < 1e-6);
        assert_eq!(
            generate(category, 4, &Overrides { size: Some(f64::NAN) }),
            default(category, 4)
        );
    }
}

#[test]
fn laptop_lid_opens_upward_without_entering_the_base() {
    for seed in seeds() {
        let o = default(Category::Laptop, seed);
        let base = &o.parts[0].mesh;
        let JointKind::Revolute { pivot, .. } = o.joints[0].kind else {
            unreachable!()
        };
        let (y_top, z_back) = (pivot.y, pivot.z);
        let (blo, bhi) = base.bounds();
        assert!((blo.z - z_back).abs() < 1e-12, "hinge on the back edge");
        // Keys and touchpad: the shells standing above the top face.
        let proud: Vec<(DVec3, DVec3)> = shells(base)
            .iter()
            .map(|s| s.bounds())
            .filter(|(_, hi)| hi.y > y_top + 1e-9)
            .collect();
        assert!(!proud.is_empty());
        let rest = moved(&o, 0.0);
        let gap = rest.bounds().0.y - bhi.y;
        assert!((0.0004..0.0006).contains(&gap), "seed {seed}: closed gap {gap}");
        let front = rest
            .vertices
            .iter()
            .copied()
            .max_by(|a, b| a.z.total_cmp(&b.z))
            .unwrap();
        let mut last_front_y = f64::NEG_INFINITY;
        for v in samples(&o) {
            let lid = moved(&o, v);
            for p in &lid.vertices {
                if p.z > z_back + 1e-9 && p.x.abs() <= bhi.x {
                    assert!(
                        p.y >= y_top - 1e-9,
                        "seed {seed} angle {v}: lid vertex {p} below the base's top"
                    );
                    for (lo, hi) in &proud {
                        if (lo.x..=hi.x).contains(&p.x) && (lo.z..=hi.z).contains(&p.z) {
                            assert!(p.y > hi.y, "seed {seed} angle {v}: lid vertex {p} in a key");
                        }
                    }
                }
            }
            let f = o.joints[0].parent_from_child(v).transform_point(front);
            if v <= std::f64::consts::FRAC_PI_2 {
                assert!(f.y > last_front_y, "seed {seed}: the front edge must rise");
                last_front_y = f.y;
            }
        }
        assert!(blo.x < 0.0 && bhi.x > 0.0);
    }
}

#[test]
fn bucket_handle_lifts_over_the_top_and_stays_outside_the_body() {
    for seed in seeds() {
        let o = default(Category::Bucket, seed);
        let body = &o.parts[0].mesh;
        let (_, bhi) = body.bounds();
        let rim = bhi.y;
        // The body's largest radius per 2 mm band of height.
        let band = 0.002;
        let bands = (rim / band) as usize + 2;
        let mut radius = vec![0.0f64; bands];
        for v in &body.vertices {
            let b = (v.y / band) as usize;
            radius[b] = radius[b].max(v.x.hypot(v.z));
        }
        let reach = |y: f64| {
            let b = (y / band) as usize;
            radius[b.saturating_sub(1)..(b + 2).min(bands)]
                .iter()
                .copied()
                .fold(0.0, f64::max)
        };
        let rest = moved(&o, 0.0);
        let centroid = |m: &TriMesh| m.vertices.iter().copied().sum::<DVec3>() / m.vertices.len() as f64;
        assert!(centroid(&rest).z > 0.0, "seed {seed}: folded on the +z side");
        let mut last_y = f64::NEG_INFINITY;
        for v in samples(&o) {
            let handle = moved(&o, v);
            for p in &handle.vertices {
                if p.y <= rim {
                    assert!(p.y >= 0.0, "seed {seed}");
                    assert!(
                        p.x.hypot(p.z) > reach(p.y),
                        "seed {seed} angle {v}: handle vertex {p} inside the body"
                    );
                }
            }
            let y = centroid(&handle).y;
            if v <= std::f64::consts::FRAC_PI_2 {
                assert!(y > last_y, "seed {seed}: the handle must rise");
                last_y = y;
            }
        }
        let [_, hi] = o.joints[0].limits();
        let top = moved(&o, hi).bounds().1.y;
        assert!(
            top > rim + 0.05,
            "seed {seed}: at the limit the handle stands over the top"
        );
    }
}

#[test]
fn scissors_and_pliers_halves_stay_apart_and_open_the_right_way() {
    for category in [Category::Scissors, Category::Pliers] {
        for seed in seeds() {
            let what = format!("{} seed {seed}", category.name());
            let o = default(category, seed);
            let lower = &o.parts[0].mesh;
            let rest = moved(&o, 0.0);
            let tip = rest
                .vertices
                .iter()
                .copied()
                .max_by(|a, b| a.x.total_cmp(&b.x))
                .unwrap();
            let end = rest
                .vertices
                .iter()
                .copied()
                .min_by(|a, b| a.x.total_cmp(&b.x))
                .unwrap();
            assert!(
                tip.x > 0.0 && end.x < 0.0,
                "{what}: blades/jaws toward +x, handles toward -x"
            );
            for v in samples(&o) {
                let upper = moved(&o, v);
                let gap = upper.bounds().0.y - lower.bounds().1.y;
                assert!(gap > 0.0004, "{what} angle {v}: halves {gap} apart in y");
                if v > 0.0 {
                    let pose = o.joints[0].parent_from_child(v);
                    // Counter-clockwise from above: the tip swings to -z, the handle end to +z.
                    assert!(pose.transform_point(tip).z < tip.z, "{what}");
                    assert!(pose.transform_point(end).z > end.z, "{what}");
                }
            }
            // Closed: the upper half's handle is on the +z side, the lower's on -z.
            let lower_end = lower
                .vertices
                .iter()
                .copied()
                .min_by(|a, b| a.x.total_cmp(&b.x))
                .unwrap();
            assert!(end.z > 0.0 && lower_end.z < 0.0, "{what}");
        }
    }
}

#[test]
fn kettle_has_spout_toward_plus_x_and_handle_toward_minus_x() {
    for seed in seeds() {
        let o = default(Category::Kettle, seed);
        let (lo, hi) = o.parts[0].mesh.bounds();
        let vs = &o.parts[0].mesh.vertices;
        let spout = vs.iter().copied().max_by(|a, b| a.x.total_cmp(&b.x)).unwrap();
        assert!(spout.y > 0.4 * hi.y, "seed {seed}: the spout's tip is high up at +x");
        let top = o.parts[0]
            .mesh
            .vertices
            .iter()
            .copied()
            .max_by(|a, b| a.y.total_cmp(&b.y))
            .unwrap();
        assert!(
            top.x.abs() < 1e-9 && top.z.abs() < 1e-9,
            "seed {seed}: the knob is the top"
        );
        assert!(lo.x < -0.1 * hi.y && hi.x > 0.1 * hi.y, "seed {seed}: a handle at -x");
    }
}
