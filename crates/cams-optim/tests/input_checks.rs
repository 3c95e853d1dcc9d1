//! `synthesize` refuses input it cannot work with (typed errors, no panic and no
//! garbage): bad states, stage ends, initial hands and meshes.

use cams_core::hand::Hand;
use cams_core::object::{ArticulatedObject, Category, ObjectError};
use cams_optim::{Silent, SynthError, SynthInput, SynthSettings, synthesize};
use cams_shapes::demo::{demonstrate_task, sample_task};
use glam::{DQuat, DVec3};

#[test]
fn bad_input_is_refused_with_a_typed_error() {
    let hand = Hand::open();
    let task = sample_task(&hand, Category::Laptop, 0, 0);
    let demo = demonstrate_task(&hand, &task).unwrap();
    let (object, trajectory) = (&task.object, &task.trajectory);
    let ends = &trajectory.stage_end_frames;
    let input = SynthInput {
        hand: &hand,
        object,
        states: &trajectory.states,
        stage_end_frames: ends,
        initial_hand: &task.initial_hand,
        plan: &demo.plan,
    };
    let settings = SynthSettings {
        contact_stage: false,
        ..SynthSettings::default()
    };
    let run = |input: SynthInput<'_>| synthesize(input, &settings, &mut Silent);
    assert!(run(input).is_ok(), "the task itself is fine");
    // Within the tolerances: a joint a hair past its limit, a rotation unit to 1e-5.
    let frame = ends[0] + 1;
    let mut near = trajectory.states.clone();
    near[frame].joint_values[0] = object.joints[0].limits()[1] + 0.5e-3;
    near[frame].world_from_root.rotation *= 1.0 + 1e-5;
    assert!(run(SynthInput { states: &near, ..input }).is_ok());

    // Object states: a joint value missing, NaN, past the limits; a root pose that is
    // not finite or not a rotation.
    let with_state = |edit: &dyn Fn(&mut cams_core::object::ObjectState)| {
        let mut states = trajectory.states.clone();
        edit(&mut states[frame]);
        states
    };
    let bad_states = [
        with_state(&|s| s.joint_values.clear()),
        with_state(&|s| s.joint_values[0] = f64::NAN),
        with_state(&|s| s.joint_values[0] = 10.0),
        with_state(&|s| s.world_from_root.translation.x = f64::INFINITY),
        with_state(&|s| s.world_from_root.rotation = DQuat::from_xyzw(0.0, 0.0, 0.0, 2.0)),
    ];
    for states in &bad_states {
        let err = run(SynthInput { states, ..input }).unwrap_err();
        assert!(
            matches!(err, SynthError::Object(ObjectError::State { frame: f, .. }) if f == frame),
            "{err}"
        );
    }

    // Stage ends that do not increase from above 0.
    for bad in [vec![0, ends[1]], vec![ends[1], ends[1]]] {
        let err = run(SynthInput {
            stage_end_frames: &bad,
            ..input
        })
        .unwrap_err();
        assert!(matches!(err, SynthError::Stages(_)), "{err}");
    }

    // A non-finite initial hand.
    let mut nan_hand = task.initial_hand;
    nan_hand.pose[10] = f64::NAN;
    let err = run(SynthInput {
        initial_hand: &nan_hand,
        ..input
    })
    .unwrap_err();
    assert!(matches!(err, SynthError::InitialHand), "{err}");

    // Meshes: an index past the vertices, a non-finite vertex, only degenerate faces.
    let with_mesh = |edit: &dyn Fn(&mut cams_core::mesh::TriMesh)| {
        let mut o: ArticulatedObject = object.clone();
        edit(&mut o.parts[1].mesh);
        o
    };
    let bad_objects = [
        with_mesh(&|m| m.triangles[3][1] = m.vertices.len() as u32),
        with_mesh(&|m| m.vertices[5] = DVec3::NAN),
        with_mesh(&|m| m.triangles.iter_mut().for_each(|t| t[1] = t[0])),
    ];
    for o in &bad_objects {
        let err = run(SynthInput { object: o, ..input }).unwrap_err();
        assert!(matches!(err, SynthError::Object(ObjectError::Mesh { .. })), "{err}");
    }
}
