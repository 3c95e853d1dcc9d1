//! The metrics on constructed cases whose answers are known.

use cams_core::hand::{Hand, HandParams};
use cams_core::mesh::TriMesh;
use cams_core::object::{ArticulatedObject, Category, Joint, JointKind, ObjectState, Part, Rigid};
use cams_eval::{EvalConfig, evaluate_vertices};
use glam::{DQuat, DVec3};

/// A closed box mesh, subdivided so that table and contact points are plentiful.
fn cuboid(lo: DVec3, hi: DVec3, n: usize) -> TriMesh {
    cams_shapes::primitives::grid_box(lo, hi, n)
}

fn rigid_box(half: f64) -> ArticulatedObject {
    ArticulatedObject {
        category: Some(Category::Kettle),
        parts: vec![Part {
            name: "kettle".into(),
            mesh: cuboid(DVec3::new(-half, 0.0, -half), DVec3::new(half, 2.0 * half, half), 6),
        }],
        joints: vec![],
    }
}

#[test]
fn the_test_box_is_closed_and_outward() {
    let m = rigid_box(0.05).parts[0].mesh.clone();
    assert!(m.topology().is_closed_and_oriented());
    assert!(m.signed_volume() > 0.0);
}

#[test]
fn a_hand_pushed_1_cm_into_a_box_gives_the_expected_pen() {
    let object = rigid_box(0.1);
    let top = 0.2;
    // The flat hand palm-down (its palm faces -y at zero pose) with the palm's lowest
    // point 1 cm below the box's top face, well inside its footprint.
    let hand = Hand::open();
    let rest = hand.pose(&HandParams::default()).vertices();
    let lowest = rest.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
    let centre = rest.iter().copied().sum::<DVec3>() / rest.len() as f64;
    let params = HandParams::flat(DVec3::new(-centre.x, top - 0.01 - lowest, -centre.z));
    let vertices = hand.pose(&params).vertices();
    // The expected answer, from the box's planes directly.
    let depth = |v: &DVec3| -> f64 {
        let d = [0.1 - v.x.abs(), 0.1 - v.z.abs(), v.y, top - v.y];
        if d.iter().all(|x| *x > 0.0) {
            d.iter().copied().fold(f64::INFINITY, f64::min)
        } else {
            0.0
        }
    };
    let expected = vertices.iter().filter(|v| depth(v) > 0.005).count() as f64 / vertices.len() as f64 * 100.0;
    let max_depth = vertices.iter().map(depth).fold(0.0, f64::max);
    assert!(
        expected > 1.0 && (max_depth - 0.01).abs() < 1e-9,
        "a real push: {expected} %, {max_depth}"
    );
    let state = ObjectState {
        world_from_root: Rigid::IDENTITY,
        joint_values: vec![],
    };
    let report = evaluate_vertices(&object, &[state], 30.0, &[vertices], &EvalConfig::default());
    assert!(
        (report.penetration_percent - expected).abs() < 1e-9,
        "{} vs {expected}",
        report.penetration_percent
    );
    assert!(
        (report.max_penetration_m - 0.01).abs() < 1e-6,
        "{}",
        report.max_penetration_m
    );
}

#[test]
fn a_hand_under_the_table_is_reported_beside_pen() {
    // The box rests on y = 0; a flat hand beside it with its lowest point 2 cm under the
    // table touches no part, so Pen is 0, but the table count sees it.
    let object = rigid_box(0.1);
    let hand = Hand::open();
    let rest = hand.pose(&HandParams::default()).vertices();
    let lowest = rest.iter().map(|v| v.y).fold(f64::INFINITY, f64::min);
    let vertices = hand
        .pose(&HandParams::flat(DVec3::new(0.5, -0.02 - lowest, 0.0)))
        .vertices();
    let expected = vertices.iter().filter(|v| v.y < -0.005).count() as f64 / vertices.len() as f64 * 100.0;
    assert!(expected > 1.0, "a real dip: {expected} %");
    let state = ObjectState {
        world_from_root: Rigid::IDENTITY,
        joint_values: vec![],
    };
    let report = evaluate_vertices(&object, &[state], 30.0, &[vertices], &EvalConfig::default());
    assert_eq!(report.penetration_percent, 0.0);
    assert!((report.table_penetration_percent - expected).abs() < 1e-9, "{report:?}");
    assert!(
        (report.max_table_depth_m - 0.02).abs() < 1e-9,
        "{}",
        report.max_table_depth_m
    );
}

/// A box lifted off the table with constant upward acceleration, frame by frame.
fn lifted_states(frames: usize, fps: f64) -> Vec<ObjectState> {
    (0..frames)
        .map(|f| {
            let t = f as f64 / fps;
            ObjectState {
                world_from_root: Rigid::from_translation(DVec3::new(0.0, 0.5 * 1.0 * t * t, 0.0)),
                joint_values: vec![],
            }
        })
        .collect()
}

#[test]
fn a_box_held_by_opposing_fingers_passes_mov_and_one_lifted_without_contact_fails() {
    let half = 0.05;
    let object = rigid_box(half);
    let fps = 30.0;
    let states = lifted_states(30, fps);
    // Two finger pads, 1 mm outside the box's -x and +x faces, moving with it.
    let pads: Vec<DVec3> = [-1.0, 1.0]
        .iter()
        .flat_map(|side| {
            (0..5).flat_map(move |i| {
                (0..5)
                    .map(move |j| DVec3::new(side * (half + 0.001), 0.04 + 0.005 * i as f64, -0.01 + 0.005 * j as f64))
            })
        })
        .collect();
    let held: Vec<Vec<DVec3>> = states
        .iter()
        .map(|s| pads.iter().map(|p| s.world_from_root.transform_point(*p)).collect())
        .collect();
    let config = EvalConfig::default();
    let report = evaluate_vertices(&object, &states, fps, &held, &config);
    assert_eq!(report.contact_movement, 1.0, "{}", report.to_table());
    assert_eq!(report.articulation, 1.0, "rigid objects score 1");
    // The same lift with the hand 10 cm away: only the table's first frames pass.
    let away: Vec<Vec<DVec3>> = held
        .iter()
        .map(|f| f.iter().map(|p| *p + DVec3::new(0.0, 0.0, 0.2)).collect())
        .collect();
    let report = evaluate_vertices(&object, &states, fps, &away, &config);
    assert!(report.contact_movement < 0.2, "{}", report.to_table());
    // A box at rest on the table passes with no hand at all.
    let rest = vec![states[0].clone(); 5];
    let report = evaluate_vertices(&object, &rest, fps, &vec![away[0].clone(); 5], &config);
    assert_eq!(report.contact_movement, 1.0, "{}", report.to_table());
}

fn laptop() -> ArticulatedObject {
    ArticulatedObject {
        category: Some(Category::Laptop),
        parts: vec![
            Part {
                name: "base".into(),
                mesh: cuboid(DVec3::new(-0.15, 0.0, -0.1), DVec3::new(0.15, 0.02, 0.1), 4),
            },
            Part {
                name: "lid".into(),
                mesh: cuboid(DVec3::new(-0.15, 0.0205, -0.1), DVec3::new(0.15, 0.0265, 0.1), 4),
            },
        ],
        joints: vec![Joint {
            name: "hinge".into(),
            parent: 0,
            child: 1,
            kind: JointKind::Revolute {
                axis: DVec3::NEG_X,
                pivot: DVec3::new(0.0, 0.02, -0.1),
                limits: [0.0, 2.4],
            },
            parent_from_child_rest: Rigid::IDENTITY,
        }],
    }
}

/// The lid opening to 60 degrees with finger pads (in the lid's frame) riding along.
fn lid_case(pads_in_lid: &[DVec3]) -> cams_eval::Report {
    let object = laptop();
    let states: Vec<ObjectState> = (0..20)
        .map(|f| ObjectState {
            world_from_root: Rigid::new(DQuat::IDENTITY, DVec3::ZERO),
            joint_values: vec![(f as f64 / 19.0) * 60f64.to_radians()],
        })
        .collect();
    let hand: Vec<Vec<DVec3>> = states
        .iter()
        .map(|s| {
            let lid = object.part_poses(s)[1];
            pads_in_lid.iter().map(|p| lid.transform_point(*p)).collect()
        })
        .collect();
    evaluate_vertices(&object, &states, 30.0, &hand, &EvalConfig::default())
}

#[test]
fn a_lid_pushed_open_from_below_passes_art_and_one_pushed_from_above_fails() {
    let pad = |y: f64| -> Vec<DVec3> { (0..9).map(|i| DVec3::new(-0.02 + 0.005 * i as f64, y, 0.095)).collect() };
    // Fingertips 1 mm under the lid's front edge push it up: they drive the opening.
    let below = lid_case(&pad(0.0205 - 0.001));
    assert_eq!(below.articulation, 1.0, "{}", below.to_table());
    // The same motion with the fingers on top of the lid pushes against it.
    let above = lid_case(&pad(0.0265 + 0.001));
    assert_eq!(above.articulation, 0.0, "{}", above.to_table());
}

#[test]
fn a_closed_laptop_at_rest_passes_mov_with_no_hand() {
    // The lid rests on the base (0.5 mm gap), the base on the table.
    let object = laptop();
    let state = ObjectState {
        world_from_root: Rigid::IDENTITY,
        joint_values: vec![0.0],
    };
    let far = vec![vec![DVec3::new(0.0, 1.0, 1.0)]; 6];
    let report = evaluate_vertices(&object, &vec![state; 6], 30.0, &far, &EvalConfig::default());
    assert_eq!(report.contact_movement, 1.0, "{}", report.to_table());
    // Held open in mid-swing with nothing touching the lid, it cannot stay up.
    let open = ObjectState {
        world_from_root: Rigid::IDENTITY,
        joint_values: vec![0.8],
    };
    let report = evaluate_vertices(&object, &vec![open; 6], 30.0, &far, &EvalConfig::default());
    assert_eq!(report.contact_movement, 0.0, "{}", report.to_table());
}

#[test]
fn penetration_and_contacts_count_every_vertex_near_or_far() {
    // Points far from the parts, just off and just inside their surfaces, and deep inside,
    // on a laptop at three angles: the per-frame figures must be those of a signed
    // distance asked for every vertex and part (the evaluation skips vertices beyond a
    // part's box, which must not change any figure).
    let object = laptop();
    let mut rng = cams_core::rng::Rng::new(3);
    let bvhs: Vec<cams_geom::MeshBvh> = object.parts.iter().map(|p| cams_geom::MeshBvh::new(&p.mesh)).collect();
    let states: Vec<ObjectState> = [0.0, 0.8, 1.6]
        .map(|angle| ObjectState {
            world_from_root: Rigid::IDENTITY,
            joint_values: vec![angle],
        })
        .to_vec();
    let frames: Vec<Vec<DVec3>> = states
        .iter()
        .map(|state| {
            let poses = object.part_poses(state);
            (0..3000)
                .map(|i| {
                    let k = i % 2;
                    let mesh = &object.parts[k].mesh;
                    let t = mesh.triangles[(rng.next_u64() % mesh.triangles.len() as u64) as usize];
                    let [a, b, c] = t.map(|v| mesh.vertices[v as usize]);
                    let (u, v) = (rng.unit(), rng.unit());
                    let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
                    let on = a + u * (b - a) + v * (c - a);
                    let n = (b - a).cross(c - a).normalize();
                    let local = match i % 3 {
                        0 => on + n * rng.range(-0.004, 0.004),
                        1 => on - n * rng.range(0.004, 0.01),
                        _ => DVec3::new(rng.range(-0.4, 0.4), rng.range(-0.2, 0.4), rng.range(-0.4, 0.4)),
                    };
                    poses[k].transform_point(local)
                })
                .collect()
        })
        .collect();
    let config = EvalConfig::default();
    let report = evaluate_vertices(&object, &states, 30.0, &frames, &config);
    // The same with the parts' BVHs built elsewhere.
    let shared: Vec<&cams_geom::MeshBvh> = bvhs.iter().collect();
    let again = cams_eval::Evaluator::with_bvhs(&object, &shared).evaluate_vertices(&states, 30.0, &frames, &config);
    assert_eq!(again, report);
    for (f, (state, hand)) in states.iter().zip(&frames).enumerate() {
        let poses = object.part_poses(state);
        let mut deepest = vec![f64::INFINITY; hand.len()];
        let mut contacts = 0;
        for (bvh, pose) in bvhs.iter().zip(&poses) {
            for (i, v) in hand.iter().enumerate() {
                let d = bvh.signed_distance(pose.inverse().transform_point(*v));
                deepest[i] = deepest[i].min(d);
                contacts += usize::from(d < config.contact_distance_m);
            }
        }
        let penetrating = deepest.iter().filter(|d| **d < -config.penetration_depth_m).count();
        let got = &report.per_frame[f];
        assert!(
            penetrating > 0 && contacts > 0,
            "frame {f}: the case has no penetration or contact"
        );
        assert_eq!(
            got.penetration_percent,
            100.0 * penetrating as f64 / hand.len() as f64,
            "frame {f}"
        );
        assert_eq!(
            got.max_depth_m,
            deepest.iter().fold(0.0f64, |m, d| m.max(-d)),
            "frame {f}"
        );
        assert_eq!(got.contacts, contacts, "frame {f}");
    }
}
