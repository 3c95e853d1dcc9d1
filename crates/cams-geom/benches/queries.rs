//! Query throughput on a ~10k-triangle closed mesh, 100k fixed points within 2 cm of its
//! surface, single thread: cams-geom against parry3d's `project_local_point` on the
//! same points (and its bounded `project_local_point_with_max_dist` beside the bounded
//! search), and against brute force on a subset.
//!
//! Rows named `..._batched` use the batched API (the points visited in Morton order,
//! each search seeded with the previous answer); the others are one independent call
//! per point, in the points' (random) order. The `hand_patch` group is what the
//! synthesizer asks per frame: a hand's 778 vertices over one spot of the part, within
//! 2 cm of its surface, queried again and again.
//!
//! Criterion measures each row in turn, a minute or more apart on a busy machine; the
//! ratios to parry3d are therefore also measured paired (under `cargo bench` only): cams
//! and parry3d take turns over the same points, round after round, and the median of the
//! rounds' ratios is printed with their range, so that a slow minute weighs on both alike.

#[path = "../tests/common/mod.rs"]
mod common;

use std::hint::black_box;

use cams_geom::{ClosestPoint, MeshBvh, QueryScratch};
use criterion::{Criterion, Throughput, criterion_main};
use glam::DVec3;
use parry3d::query::PointQuery;

const POINTS: usize = 100_000;
/// MANO's vertex count.
const HAND_POINTS: usize = 778;
const BRUTE_POINTS: usize = 200;
/// Rounds of the paired comparison (each: one pass of each side, the order alternating).
const PAIRED_ROUNDS: usize = 9;

/// Points within 2 cm of the surface over a 10 cm wide spot of it, like a grasping hand.
fn hand_patch(mesh: &cams_core::mesh::TriMesh, rng: &mut common::Rng) -> Vec<DVec3> {
    let (centre, _) = common::surface_point(mesh, rng);
    let mut points = Vec::with_capacity(HAND_POINTS);
    while points.len() < HAND_POINTS {
        let (s, n) = common::surface_point(mesh, rng);
        if s.distance(centre) < 0.05 {
            points.push(s + n * rng.range(-0.02, 0.02));
        }
    }
    points
}

fn setup() -> (cams_core::mesh::TriMesh, Vec<DVec3>) {
    // 9800 triangles, about 0.3 m across (a kettle's size).
    let mesh = common::bumpy_sphere(DVec3::new(0.02, 0.15, -0.01), 0.15, 50, 100, 0.1);
    let mut rng = common::Rng::new(7);
    let points = (0..POINTS)
        .map(|_| {
            let (s, n) = common::surface_point(&mesh, &mut rng);
            s + n * rng.range(-0.02, 0.02) + rng.direction() * rng.range(0.0, 0.002)
        })
        .collect();
    (mesh, points)
}

fn queries(c: &mut Criterion) {
    let (mesh, points) = setup();
    let bvh = MeshBvh::new(&mesh);
    let parry_mesh = parry3d::shape::TriMesh::with_flags(
        mesh.vertices
            .iter()
            .map(|v| parry3d::math::Vector::from_array(v.as_vec3().to_array()))
            .collect(),
        mesh.triangles.clone(),
        parry3d::shape::TriMeshFlags::ORIENTED,
    )
    .expect("parry accepts the mesh");
    let parry_points: Vec<parry3d::math::Vector> = points
        .iter()
        .map(|p| parry3d::math::Vector::from_array(p.as_vec3().to_array()))
        .collect();

    let mut g = c.benchmark_group("queries_100k_near_10k_tris");
    g.sample_size(10);
    g.warm_up_time(std::time::Duration::from_millis(500));
    g.measurement_time(std::time::Duration::from_secs(2));
    g.throughput(Throughput::Elements(POINTS as u64));

    g.bench_function("cams_geom/closest_point", |b| {
        b.iter(|| {
            for p in &points {
                black_box(bvh.closest_point(*p));
            }
        })
    });
    let mut scratch = QueryScratch::default();
    let mut closest: Vec<Option<ClosestPoint>> = vec![None; POINTS];
    g.bench_function("cams_geom/closest_points_batched", |b| {
        b.iter(|| bvh.closest_points(&points, f64::INFINITY, &mut scratch, &mut closest))
    });
    g.bench_function("cams_geom/closest_point_within_5mm", |b| {
        b.iter(|| {
            for p in &points {
                black_box(bvh.closest_point_within(*p, 0.005));
            }
        })
    });
    g.bench_function("cams_geom/signed_distance", |b| {
        b.iter(|| {
            for p in &points {
                black_box(bvh.signed_distance(*p));
            }
        })
    });
    let mut sd = vec![0.0; POINTS];
    g.bench_function("cams_geom/signed_distances_batched", |b| {
        b.iter(|| bvh.signed_distances(&points, &mut scratch, &mut sd))
    });
    let mut inside = vec![false; POINTS];
    g.bench_function("cams_geom/contains_points_batched", |b| {
        b.iter(|| bvh.contains_points(&points, &mut scratch, &mut inside))
    });
    g.bench_function("cams_geom/contains_point", |b| {
        b.iter(|| {
            for p in &points {
                black_box(bvh.contains_point(*p));
            }
        })
    });
    g.bench_function("parry3d/project_local_point_solid_false", |b| {
        b.iter(|| {
            for p in &parry_points {
                black_box(parry_mesh.project_local_point(*p, false));
            }
        })
    });
    g.bench_function("parry3d/project_local_point_solid_true", |b| {
        b.iter(|| {
            for p in &parry_points {
                black_box(parry_mesh.project_local_point(*p, true));
            }
        })
    });
    // The same bounded question as `closest_point_within_5mm` (the synthesizer's kind).
    g.bench_function("parry3d/project_local_point_with_max_dist_5mm", |b| {
        b.iter(|| {
            for p in &parry_points {
                black_box(parry_mesh.project_local_point_with_max_dist(*p, false, 0.005));
            }
        })
    });
    g.bench_function("parry3d/contains_local_point", |b| {
        b.iter(|| {
            for p in &parry_points {
                black_box(parry_mesh.contains_local_point(*p));
            }
        })
    });
    g.finish();

    let hand = hand_patch(&mesh, &mut common::Rng::new(11));
    let parry_hand: Vec<parry3d::math::Vector> = hand
        .iter()
        .map(|p| parry3d::math::Vector::from_array(p.as_vec3().to_array()))
        .collect();
    let mut g = c.benchmark_group("hand_patch_778_near_10k_tris");
    g.sample_size(20);
    g.throughput(Throughput::Elements(HAND_POINTS as u64));
    g.bench_function("cams_geom/closest_point", |b| {
        b.iter(|| {
            for p in &hand {
                black_box(bvh.closest_point(*p));
            }
        })
    });
    let mut closest = vec![None; HAND_POINTS];
    g.bench_function("cams_geom/closest_points_batched", |b| {
        b.iter(|| bvh.closest_points(&hand, f64::INFINITY, &mut scratch, &mut closest))
    });
    let mut sd = vec![0.0; HAND_POINTS];
    g.bench_function("cams_geom/signed_distances_batched", |b| {
        b.iter(|| bvh.signed_distances(&hand, &mut scratch, &mut sd))
    });
    g.bench_function("parry3d/project_local_point_solid_false", |b| {
        b.iter(|| {
            for p in &parry_hand {
                black_box(parry_mesh.project_local_point(*p, false));
            }
        })
    });
    g.finish();

    // `cargo bench` passes `--bench`; `cargo test --benches` runs each row once and skips
    // the paired rounds.
    if std::env::args().any(|a| a == "--bench") {
        paired(&bvh, &parry_mesh, &points, &parry_points);
    }

    let mut g = c.benchmark_group("brute_force_subset");
    g.sample_size(10);
    g.throughput(Throughput::Elements(BRUTE_POINTS as u64));
    g.bench_function("brute_force/closest_distance", |b| {
        b.iter(|| {
            for p in &points[..BRUTE_POINTS] {
                black_box(common::brute_distance(&mesh, 0..mesh.triangles.len(), *p));
            }
        })
    });
    g.finish();
}

/// Seconds for one pass of `f`.
fn seconds(f: &mut dyn FnMut()) -> f64 {
    let start = std::time::Instant::now();
    f();
    start.elapsed().as_secs_f64()
}

/// The median of `values` (sorted in place).
fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

/// One pass of a query over every point.
type Pass<'a> = Box<dyn FnMut() + 'a>;

/// The pass that asks `query` of every point, its answers kept from being optimized away.
fn each<'a, P: Copy, R>(points: &'a [P], query: impl Fn(P) -> R + 'a) -> Pass<'a> {
    Box::new(move || {
        for p in points {
            black_box(query(*p));
        }
    })
}

/// cams-geom and parry3d taking turns over the same points: per query kind, the median
/// rate of each and the median and range of the rounds' ratios.
fn paired(
    bvh: &MeshBvh,
    parry_mesh: &parry3d::shape::TriMesh,
    points: &[DVec3],
    parry_points: &[parry3d::math::Vector],
) {
    let (mut scratch, mut closest) = (QueryScratch::default(), vec![None; points.len()]);
    let kinds: Vec<(&str, Pass, Pass)> = vec![
        (
            "closest_point vs project_local_point(solid false)",
            each(points, |p| bvh.closest_point(p)),
            each(parry_points, |p| parry_mesh.project_local_point(p, false)),
        ),
        (
            "closest_points (batched) vs project_local_point(solid false)",
            Box::new(move || bvh.closest_points(points, f64::INFINITY, &mut scratch, &mut closest)),
            each(parry_points, |p| parry_mesh.project_local_point(p, false)),
        ),
        (
            "signed_distance vs project_local_point(solid true)",
            each(points, |p| bvh.signed_distance(p)),
            each(parry_points, |p| parry_mesh.project_local_point(p, true)),
        ),
        (
            "contains_point vs contains_local_point",
            each(points, |p| bvh.contains_point(p)),
            each(parry_points, |p| parry_mesh.contains_local_point(p)),
        ),
    ];
    println!(
        "paired: cams-geom and parry3d taking turns over the same {} points, {PAIRED_ROUNDS} rounds \
         (M queries/s, medians; the ratio is the median of the rounds' ratios, with their range)",
        points.len()
    );
    let million = points.len() as f64 / 1e6;
    for (name, mut cams, mut parry) in kinds {
        // One untimed pass each: the seed grid's cells are found on first use.
        cams();
        parry();
        let (mut cams_s, mut parry_s, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
        for round in 0..PAIRED_ROUNDS {
            let (c, p) = if round % 2 == 0 {
                let c = seconds(&mut cams);
                (c, seconds(&mut parry))
            } else {
                let p = seconds(&mut parry);
                (seconds(&mut cams), p)
            };
            cams_s.push(c);
            parry_s.push(p);
            ratios.push(p / c);
        }
        let ratio = median(&mut ratios);
        println!(
            "  {name}: {:.3} vs {:.3}, {ratio:.2}x ({:.2}-{:.2}x)",
            million / median(&mut cams_s),
            million / median(&mut parry_s),
            ratios[0],
            ratios[PAIRED_ROUNDS - 1],
        );
    }
}

// criterion_group! defines an undocumented public function.
#[allow(missing_docs)]
mod group {
    criterion::criterion_group!(benches, super::queries);
}
criterion_main!(group::benches);
