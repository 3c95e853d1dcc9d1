//! Objects and trajectories: joints hold on every frame, goals are hit exactly at stage
//! boundaries, motion is monotone in the eased time.

use cams_core::mesh::TriMesh;
use cams_core::object::{
    ArticulatedObject, Category, GoalSequence, Joint, JointKind, ObjectState, ObjectTrajectory, Part, Rigid, StageGoal,
    bezier_ease,
};
use glam::{DQuat, DVec3};

fn tetra(offset: DVec3) -> TriMesh {
    TriMesh::new(
        [DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z]
            .iter()
            .map(|v| *v * 0.1 + offset)
            .collect(),
        vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
    )
}

fn laptop_like() -> ArticulatedObject {
    ArticulatedObject {
        category: Some(Category::Laptop),
        parts: vec![
            Part {
                name: "base".into(),
                mesh: tetra(DVec3::ZERO),
            },
            Part {
                name: "lid".into(),
                mesh: tetra(DVec3::Y * 0.02),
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

fn goals() -> GoalSequence {
    let initial = ObjectState {
        world_from_root: Rigid::new(DQuat::from_rotation_y(0.3), DVec3::new(0.1, 0.0, -0.2)),
        joint_values: vec![0.0],
    };
    let mut lifted = initial.clone();
    lifted.world_from_root = Rigid::new(
        DQuat::from_rotation_y(-0.9) * DQuat::from_rotation_x(0.4),
        DVec3::new(0.4, 0.3, 0.1),
    );
    lifted.joint_values = vec![1.2];
    let mut open = lifted.clone();
    open.joint_values = vec![2.0];
    GoalSequence {
        initial,
        stages: vec![
            StageGoal {
                name: "approach".into(),
                duration_secs: 0.7,
                end: lifted,
            },
            StageGoal {
                name: "open".into(),
                duration_secs: 1.3,
                end: open,
            },
        ],
    }
}

#[test]
fn the_trajectory_hits_every_goal_exactly_at_its_boundary() {
    let g = goals();
    let t = ObjectTrajectory::new(&g, 30.0).unwrap();
    assert_eq!(t.stage_end_frames, vec![21, 60]);
    assert_eq!(t.num_frames(), 61);
    assert_eq!(t.states[0], g.initial);
    for (stage, end) in g.stages.iter().zip(&t.stage_end_frames) {
        assert_eq!(t.states[*end], stage.end);
    }
}

#[test]
fn motion_is_monotone_in_the_eased_parameter() {
    let g = goals();
    let t = ObjectTrajectory::new(&g, 60.0).unwrap();
    let mut start = 0;
    let mut from = &g.initial;
    for (stage, end) in g.stages.iter().zip(t.stage_end_frames.clone()) {
        let total_angle = from
            .world_from_root
            .rotation
            .angle_between(stage.end.world_from_root.rotation);
        let total_dist = from
            .world_from_root
            .translation
            .distance(stage.end.world_from_root.translation);
        let mut last = (-1.0f64, -1.0f64, -1.0f64);
        for frame in start..=end {
            let s = &t.states[frame];
            let progress_angle = from.world_from_root.rotation.angle_between(s.world_from_root.rotation);
            let progress_dist = from.world_from_root.translation.distance(s.world_from_root.translation);
            let joint = (s.joint_values[0] - from.joint_values[0]).abs();
            // angle_between is only good to ~1e-8 near zero (an arc cosine).
            assert!(progress_angle >= last.0 - 1e-7 && progress_dist >= last.1 - 1e-12 && joint >= last.2 - 1e-12);
            // The translation follows the easing curve exactly.
            let eased = bezier_ease((frame - start) as f64 / (end - start) as f64);
            assert!((progress_dist - eased * total_dist).abs() < 1e-9);
            assert!((progress_angle - eased * total_angle).abs() < 1e-6);
            last = (progress_angle, progress_dist, joint);
        }
        start = end;
        from = &stage.end;
    }
}

#[test]
fn the_lid_stays_on_its_hinge_on_every_frame() {
    let object = laptop_like();
    let g = goals();
    let t = ObjectTrajectory::new(&g, 30.0).unwrap();
    let pivot_in_base = DVec3::new(0.0, 0.02, -0.1);
    let axis_in_base = DVec3::NEG_X;
    for frame in 0..t.num_frames() {
        let poses = t.part_poses(&object, frame);
        let (base, lid) = (poses[0], poses[1]);
        // The hinge line is where both parts agree: its points map to the same world point.
        for s in [-1.0, 0.0, 1.0] {
            let p = pivot_in_base + axis_in_base * s;
            let via_lid = lid.transform_point(p);
            assert!((via_lid - base.transform_point(p)).length() < 1e-12, "frame {frame}");
        }
        // And the lid's pose relative to the base is exactly a hinge rotation.
        let rel = base.inverse() * lid;
        let value = object.joints[0].value_of(&rel).expect("on the hinge");
        assert!((value - t.states[frame].joint_values[0]).abs() < 1e-9);
        assert!(object.within_limits(&t.states[frame], 1e-12).is_ok());
    }
}

#[test]
fn a_pose_off_the_hinge_is_recognised() {
    let object = laptop_like();
    let joint = &object.joints[0];
    let on = joint.parent_from_child(0.8);
    assert!((joint.value_of(&on).unwrap() - 0.8).abs() < 1e-12);
    let shifted = Rigid::from_translation(DVec3::new(0.0, 0.01, 0.0)) * on;
    let (angle, dist) = joint.value_of(&shifted).unwrap_err();
    assert!(angle < 1e-9 && dist > 0.009);
    let twisted = Rigid::new(DQuat::from_rotation_y(0.2), DVec3::ZERO) * on;
    assert!(joint.value_of(&twisted).is_err());
}

#[test]
fn category_defaults_respect_their_joint_limits() {
    for category in Category::ALL {
        let info = category.info();
        let n_joints = usize::from(category.is_articulated());
        let initial = ObjectState {
            world_from_root: Rigid::IDENTITY,
            joint_values: vec![0.0; n_joints],
        };
        let g = GoalSequence::category_default(category, initial);
        assert_eq!(g.stages.len(), info.stages.len());
        if let Some([lo, hi]) = info.joint_limits {
            for s in &g.stages {
                assert!(
                    s.end.joint_values[0] >= lo && s.end.joint_values[0] <= hi,
                    "{}",
                    info.name
                );
            }
            // The task moves the joint.
            assert!(g.stages.iter().any(|s| s.end.joint_values[0] > 0.1), "{}", info.name);
        } else {
            assert!(
                g.stages.iter().any(|s| s.end.world_from_root.translation.y > 0.1),
                "the kettle is picked up"
            );
        }
    }
}
