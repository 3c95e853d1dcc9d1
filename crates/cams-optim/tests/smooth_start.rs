//! The hand leaves its initial pose smoothly when the plan was made for another start:
//! stage 1's targets are shifted to start at the initial hand, the shift fading out over
//! the first part of the approach, instead of pulling frame 1 onto the plan at once.
//! (Jumps between stages are checked end to end on the shipped examples, whose sampled
//! plans have them: `tests/cli_synth.rs`.)

use cams_core::hand::{Hand, HandParams};
use cams_core::object::Category;
use cams_optim::{Silent, SynthInput, SynthSettings, synthesize};
use cams_shapes::demo::{demonstrate_task, sample_task};
use glam::{DQuat, DVec3};

/// Per frame step of the wrist over the first stage, metres.
fn approach_steps(hand: &Hand, params: &[HandParams], grasp_frame: usize) -> Vec<f64> {
    let wrists: Vec<DVec3> = params[..=grasp_frame]
        .iter()
        .map(|p| hand.pose(p).keypoints()[0])
        .collect();
    wrists.windows(2).map(|w| w[0].distance(w[1])).collect()
}

#[test]
fn a_plan_made_for_another_start_is_joined_smoothly() {
    let hand = Hand::open();
    let task = sample_task(&hand, Category::Laptop, 0, 0);
    let demo = demonstrate_task(&hand, &task).unwrap();
    // The user's hand starts 6 cm off and turned 25 degrees from where the plan's did.
    let mut initial = task.initial_hand;
    initial.wrist += DVec3::new(0.04, 0.03, 0.03);
    let turn = DQuat::from_rotation_y(25f64.to_radians());
    initial.set_joint(
        0,
        (turn * DQuat::from_scaled_axis(initial.global_orient())).to_scaled_axis(),
    );
    let input = SynthInput {
        hand: &hand,
        object: &task.object,
        states: &task.trajectory.states,
        stage_end_frames: &task.trajectory.stage_end_frames,
        initial_hand: &initial,
        plan: &demo.plan,
    };
    let grasp = task.trajectory.stage_end_frames[0];
    let run = |start_blend: f64| {
        let settings = SynthSettings {
            start_blend,
            ..SynthSettings::default()
        };
        let out = synthesize(input, &settings, &mut Silent).unwrap();
        assert_eq!(out.hand_params[0], initial, "frame 0 is the initial hand");
        approach_steps(&hand, &out.hand_params, grasp)
    };
    let mean = |s: &[f64]| s.iter().sum::<f64>() / s.len() as f64;

    let blended = run(SynthSettings::default().start_blend);
    // The motion the plan was extracted from, which starts slowly (an eased approach).
    let demo_steps = approach_steps(&hand, &demo.hand_params, grasp);
    let abrupt = run(0.0);
    let peak = |s: &[f64]| s.iter().copied().fold(0.0, f64::max);
    println!(
        "wrist steps: first {:.1} mm shifted, {:.1} mm without, {:.1} mm in the plan's motion; fastest {:.1} and {:.1} mm (after the first: {:.1} mm without); means {:.1}, {:.1} mm",
        blended[0] * 1e3,
        abrupt[0] * 1e3,
        demo_steps[0] * 1e3,
        peak(&blended) * 1e3,
        peak(&abrupt) * 1e3,
        peak(&abrupt[1..]) * 1e3,
        mean(&blended) * 1e3,
        mean(&abrupt) * 1e3
    );
    // Without the blend the hand rushes onto the plan: the case is one that shows it.
    assert!(
        abrupt[0] > 1.5 * mean(&abrupt),
        "the case needs a plan far from the start"
    );
    // With it the hand starts as the plan's own motion does (only from elsewhere, so a
    // little faster: it has the offset to make up too), and makes up the distance
    // without a rush later on either.
    assert!(
        blended[0] < 2.0 * demo_steps[0] && blended[0] < 0.5 * abrupt[0],
        "a start that rushes: first step {:.1} mm shifted, {:.1} mm without, {:.1} mm in the plan's motion",
        blended[0] * 1e3,
        abrupt[0] * 1e3,
        demo_steps[0] * 1e3
    );
    assert!(
        peak(&blended) < 2.0 * peak(&abrupt[1..]),
        "a rush later on: fastest step {:.1} mm, {:.1} mm without (after its first)",
        peak(&blended) * 1e3,
        peak(&abrupt[1..]) * 1e3
    );
    // Past the stage's end (or NaN) the setting is clamped: no snap onto the plan there.
    assert_eq!(run(2.0), run(1.0));
    assert_eq!(run(f64::NAN), abrupt);
}
