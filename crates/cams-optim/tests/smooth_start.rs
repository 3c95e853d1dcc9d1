//! The hand leaves its initial pose smoothly when the plan was made for another start:
//! stage 1's targets are shifted to start at the initial hand, the shift fading out over
//! the first part of the approach, instead of pulling frame 1 onto the plan at once.
//! A plan whose first frames wander back is not followed back, and a finger near a part
//! only from the next stage on fades in over the handover instead of snapping in. (Jumps between stages,
//! and backing off at the start, are checked end to end on the shipped examples, whose
//! sampled plans have them: `tests/cli_synth.rs`.)

use cams_core::hand::Finger;
use cams_core::hand::{Hand, HandParams};
use cams_core::object::Category;
use cams_core::object::stage_of_frame;
use cams_core::plan::CamsPlan;
use cams_optim::{FingerTarget, MatchedContacts, Scene, Silent, SynthInput, SynthSettings, synthesize};
use cams_shapes::demo::{Task, demonstrate_task, sample_task};
use glam::{DQuat, DVec3};

/// Per frame step of the wrist over the first stage, metres.
fn approach_steps(hand: &Hand, params: &[HandParams], grasp_frame: usize) -> Vec<f64> {
    let wrists: Vec<DVec3> = params[..=grasp_frame]
        .iter()
        .map(|p| hand.pose(p).keypoints()[0])
        .collect();
    wrists.windows(2).map(|w| w[0].distance(w[1])).collect()
}

/// `plan` with every tip offset of its first stage scaled by `scale(bump)` between the
/// times `from` and `to`, `bump` rising from 0 to 1 and back (a sine's half wave).
fn bumped(plan: &CamsPlan, (from, to): (f64, f64), scale: impl Fn(f64) -> f64) -> CamsPlan {
    let mut plan = plan.clone();
    let approach = &mut plan.stages[0];
    for (time, parts) in approach.times.iter().zip(&mut approach.states) {
        if (from..to).contains(time) {
            let factor = scale((std::f64::consts::PI * (time - from) / (to - from)).sin());
            for state in parts.iter_mut().flatten() {
                state.end.tip_offset *= factor;
            }
        }
    }
    plan
}

/// A frame's targets of one finger (one per part it is near, in part order).
fn of_finger(frame: &[FingerTarget], finger: Finger) -> impl Iterator<Item = &FingerTarget> {
    frame.iter().filter(move |t| t.finger == finger)
}

/// Stage 1's targets for the task's initial hand following `plan`.
fn stage1_targets(hand: &Hand, task: &Task, plan: &CamsPlan, settings: &SynthSettings) -> Vec<Vec<FingerTarget>> {
    let input = SynthInput {
        hand,
        object: &task.object,
        states: &task.trajectory.states,
        stage_end_frames: &task.trajectory.stage_end_frames,
        initial_hand: &task.initial_hand,
        plan,
    };
    let scene = Scene::new(input).unwrap();
    let matched = MatchedContacts::new(plan, scene.surfaces(), settings.patch_angle_rad, &mut Silent);
    scene.stage1_targets(&matched, settings)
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
    // (Fingers that come near later are weighed in at once, for the start blend's
    // effect alone.)
    let run = |start_blend: f64| {
        let settings = SynthSettings {
            start_blend,
            appear_blend: 0.0,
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

#[test]
fn a_plan_that_wanders_back_at_first_is_not_followed_back() {
    let hand = Hand::open();
    let task = sample_task(&hand, Category::Laptop, 0, 0);
    let demo = demonstrate_task(&hand, &task).unwrap();
    // The demonstration's plan with every tip pushed out from its contact in the middle of
    // the start blend (its thumb and index finger are near both parts from about a third
    // of the approach on): up to 60 % farther at 0.45 of the stage, back to the plan by
    // 0.55. A plan that backs off before it heads in.
    let from = 0.35;
    let plan = bumped(&demo.plan, (from, 0.55), |bump| 1.0 + 0.6 * bump);
    let ends = &task.trajectory.stage_end_frames;
    let time = |f: usize| stage_of_frame(ends, f).1;
    // The start blend ends on a frame (the first at or past the default's share), so that
    // the way in of each finger, from its tip on the initial hand toward the plan's at
    // the blend's end, can be read off the targets.
    let after = (1..=ends[0])
        .find(|&f| time(f) >= SynthSettings::default().start_blend)
        .unwrap();
    let settings = SynthSettings {
        start_blend: time(after),
        ..SynthSettings::default()
    };
    // The blend's frames from the bump's start.
    let window: Vec<usize> = (1..after).filter(|&f| time(f) >= from).collect();
    let tips = hand.model().tip_vertices();
    let initial = hand.pose(&task.initial_hand);
    // Per finger target (the finger and which of its targets, one per part it is near, in
    // part order), the most its tip falls back along its way in over the window, metres,
    // and the direction weights there. The laptop does not move in its first stage.
    type Backing = Vec<((Finger, usize), f64, Vec<(f64, f64)>)>;
    let backing = |start_blend: f64| -> Backing {
        let settings = SynthSettings {
            start_blend,
            ..settings.clone()
        };
        let targets = stage1_targets(&hand, &task, &plan, &settings);
        let of = |f: usize, finger: Finger| -> Vec<FingerTarget> { of_finger(&targets[f], finger).copied().collect() };
        let mut out = Vec::new();
        for finger in Finger::ALL {
            let start = initial.vertex(tips[finger.index()] as usize);
            let last = of(after, finger);
            for (k, end) in last.iter().enumerate() {
                let series: Vec<FingerTarget> = window
                    .iter()
                    .map(|&f| of(f, finger))
                    .filter(|t| t.len() == last.len())
                    .map(|t| t[k])
                    .collect();
                assert_eq!(
                    series.len(),
                    window.len(),
                    "{} is near the same parts all along",
                    finger.name()
                );
                let way = (end.tip - start).normalize();
                let (mut farthest, mut back) = (f64::NEG_INFINITY, 0.0f64);
                for t in &series {
                    let along = (t.tip - start).dot(way);
                    farthest = farthest.max(along);
                    back = back.max(farthest - along);
                }
                out.push((
                    (finger, k),
                    back,
                    series.iter().map(|t| (t.tip_weight, t.direction_weight)).collect(),
                ));
            }
        }
        out
    };
    let followed = backing(0.0);
    let shifted = backing(settings.start_blend);
    let backs = |b: &Backing| -> Vec<((Finger, usize), f64)> { b.iter().map(|(key, back, _)| (*key, *back)).collect() };
    println!(
        "falling back along the way in, m: plan {:?}, shifted {:?}",
        backs(&followed),
        backs(&shifted)
    );
    assert!(!shifted.is_empty(), "the plan has fingers near the laptop in the blend");
    // The case wanders: the plan's own targets fall back by centimetres.
    assert!(
        followed.iter().any(|(_, b, _)| *b > 0.01),
        "the plan must fall back: {:?}",
        backs(&followed)
    );
    for ((finger, k), back, direction_weights) in &shifted {
        // The shifted tip never falls back along its way (to rounding).
        assert!(*back < 1e-9, "{} ({k}): back by {:.2} mm", finger.name(), back * 1e3);
        // Its directions are weighed in as the shift fades out (relative to its tip, which
        // is weighed in too where the finger has only just come near).
        for (f, (tip, direction)) in window.iter().zip(direction_weights) {
            let s = time(*f) / settings.start_blend;
            assert!(
                (direction - tip * s * s * (3.0 - 2.0 * s)).abs() < 1e-12,
                "frame {f}: {direction} for a tip's {tip}"
            );
        }
    }
}

#[test]
fn a_finger_near_only_in_the_next_stage_fades_in_over_the_handover() {
    let hand = Hand::open();
    let task = sample_task(&hand, Category::Laptop, 0, 0);
    let demo = demonstrate_task(&hand, &task).unwrap();
    // The demonstration's plan with its fingers far from everything over the approach:
    // each is near a part only from the opening stage on, or only from 0.8 of the
    // approach on (inside the handover, which it then stays with to the stage's end).
    for until in [f64::INFINITY, 0.8] {
        let mut plan = demo.plan.clone();
        let approach = &mut plan.stages[0];
        for (time, parts) in approach.times.iter().zip(&mut approach.states) {
            if *time < until {
                for state in parts.iter_mut().flatten() {
                    state.near = 0.0;
                }
            }
        }
        check_handover_fade(&hand, &task, &plan);
    }
}

/// Checks that every finger on the frames of `plan`'s first handover is the next stage's,
/// weighed in by the handover's smoothstep, and at full weight by the stage's end.
fn check_handover_fade(hand: &Hand, task: &Task, plan: &CamsPlan) {
    let settings = SynthSettings::default();
    let targets = stage1_targets(hand, task, plan, &settings);
    let ends = &task.trajectory.stage_end_frames;
    let grasp = ends[0];
    let time = |f: usize| stage_of_frame(ends, f).1;
    let opening = &targets[grasp + 1];
    assert!(!opening.is_empty(), "fingers are near the lid once it opens");
    for (f, frame) in targets.iter().enumerate().take(grasp + 1) {
        let weights: Vec<f64> = frame.iter().map(|t| t.tip_weight).collect();
        if time(f) <= 1.0 - settings.handover_blend {
            assert!(weights.is_empty(), "frame {f}: no finger is near before the handover");
        } else {
            // The next stage's fingers, each weighed in by the handover's smoothstep.
            let s = (time(f) - (1.0 - settings.handover_blend)) / settings.handover_blend;
            let expected = s * s * (3.0 - 2.0 * s);
            assert_eq!(frame.len(), opening.len(), "frame {f}");
            for (t, next) in frame.iter().zip(opening) {
                assert_eq!(t.finger, next.finger);
                assert!(
                    (t.tip_weight - expected).abs() < 1e-12,
                    "frame {f}: weight {}",
                    t.tip_weight
                );
                assert_eq!(t.direction_weight, t.tip_weight);
            }
        }
    }
    // Full weight by the stage's end, at the next stage's first targets (the laptop is
    // still until then; the opening stage's first frame is a thirtieth of a second on).
    for (t, next) in targets[grasp].iter().zip(opening) {
        assert_eq!((t.tip_weight, t.direction_weight), (1.0, 1.0));
        assert!(
            t.tip.distance(next.tip) < 0.005,
            "{}: {} m",
            t.finger.name(),
            t.tip.distance(next.tip)
        );
    }
    assert!(opening.iter().all(|t| (t.tip_weight, t.direction_weight) == (1.0, 1.0)));
}

#[test]
fn a_finger_that_comes_near_within_a_stage_is_weighed_in() {
    let hand = Hand::open();
    let task = sample_task(&hand, Category::Laptop, 0, 0);
    let demo = demonstrate_task(&hand, &task).unwrap();
    let settings = SynthSettings::default();
    let targets = stage1_targets(&hand, &task, &demo.plan, &settings);
    let ends = &task.trajectory.stage_end_frames;
    let time = |f: usize| stage_of_frame(ends, f).1;
    // The approach's fingers come near one by one (the index finger first, then the
    // thumb), part by part: each target that comes in is weighed in from the frame it
    // does (a finger's targets, one per part it is near, do not say which part; so each
    // weight is checked against the frames where the finger gained a target).
    let smooth = |s: f64| s * s * (3.0 - 2.0 * s);
    let mut checked = 0;
    for finger in Finger::ALL {
        let of = |f: usize| -> Vec<f64> { of_finger(&targets[f], finger).map(|t| t.tip_weight).collect() };
        let gains: Vec<usize> = (1..=ends[0]).filter(|&f| of(f).len() > of(f - 1).len()).collect();
        for f in 1..=ends[0] {
            for weight in of(f) {
                let explained = gains.iter().filter(|&&g| g <= f).any(|&g| {
                    let s = ((time(f) - time(g)) / settings.appear_blend).min(1.0);
                    (weight - smooth(s)).abs() < 1e-12
                });
                assert!(explained, "{} on frame {f}: weight {weight}", finger.name());
            }
        }
        // Where a target comes in, it starts from nothing.
        for &g in &gains {
            assert!(of(g).contains(&0.0), "{} on frame {g}: {:?}", finger.name(), of(g));
            checked += 1;
        }
    }
    assert!(checked >= 2, "fingers that come near in the approach: {checked}");
}

#[test]
fn a_plan_that_overshoots_its_way_in_is_let_go_without_a_jump() {
    let hand = Hand::open();
    let task = sample_task(&hand, Category::Laptop, 0, 0);
    let demo = demonstrate_task(&hand, &task).unwrap();
    // The tips pulled in toward their contacts in the middle of the start blend (to 40 %
    // of their offset at 0.475 of the approach), past the plan's tips at the blend's end,
    // and back out: a hold with no end to the way kept them there, and let go of them
    // in one frame where the blend ends.
    let plan = bumped(&demo.plan, (0.35, 0.6), |bump| 1.0 - 0.6 * bump);
    let ends = &task.trajectory.stage_end_frames;
    let settings = SynthSettings::default();
    let steps = |start_blend: f64| -> Vec<f64> {
        let targets = stage1_targets(
            &hand,
            &task,
            &plan,
            &SynthSettings {
                start_blend,
                ..settings.clone()
            },
        );
        // The largest step of any finger's tip target from each frame of the approach to
        // the next (where it has the same number of targets on both).
        (1..ends[0])
            .map(|f| {
                Finger::ALL
                    .iter()
                    .flat_map(|&finger| {
                        let of = |f: usize| -> Vec<DVec3> { of_finger(&targets[f], finger).map(|t| t.tip).collect() };
                        let (a, b) = (of(f), of(f + 1));
                        let same = a.len() == b.len();
                        a.into_iter().zip(b).filter(move |_| same).map(|(a, b)| a.distance(b))
                    })
                    .fold(0.0, f64::max)
            })
            .collect()
    };
    let (shifted, followed) = (steps(settings.start_blend), steps(0.0));
    // Into the first frame past the blend, where the shifted targets are the plan's own
    // again (`steps[i]` is from frame i + 1 to i + 2).
    let after = (1..=ends[0])
        .find(|&f| stage_of_frame(ends, f).1 >= settings.start_blend)
        .unwrap();
    let (step, planned) = (shifted[after - 2], followed[after - 2]);
    println!(
        "tip target step into frame {after}: {:.1} mm shifted, {:.1} mm as planned",
        step * 1e3,
        planned * 1e3
    );
    assert!(
        step < planned + 0.002,
        "a jump into frame {after}: {:.1} mm against the plan's {:.1} mm",
        step * 1e3,
        planned * 1e3
    );
}

#[test]
fn a_finger_no_longer_near_in_the_next_stage_is_let_go_over_the_handover() {
    let hand = Hand::open();
    let task = sample_task(&hand, Category::Laptop, 0, 0);
    let demo = demonstrate_task(&hand, &task).unwrap();
    // The demonstration's plan with every finger far from the base (part 0) once the lid
    // opens: the thumb and index finger, near both parts over the approach's end, then
    // have the lid's target alone, which dropping the base's at once jerked them onto.
    let mut plan = demo.plan.clone();
    for parts in &mut plan.stages[1].states {
        for state in &mut parts[0] {
            state.near = 0.0;
        }
    }
    let settings = SynthSettings::default();
    let targets = stage1_targets(&hand, &task, &plan, &settings);
    let ends = &task.trajectory.stage_end_frames;
    let (grasp, time) = (ends[0], |f: usize| stage_of_frame(ends, f).1);
    let weights =
        |f: usize, finger: Finger| -> Vec<f64> { of_finger(&targets[f], finger).map(|t| t.tip_weight).collect() };
    let mut let_go = 0;
    for finger in Finger::ALL {
        if weights(grasp, finger).len() != 2 {
            continue;
        }
        for f in (1..=grasp).filter(|&f| time(f) > 1.0 - settings.handover_blend) {
            // The base's target (first, in part order) weighed out, the lid's kept.
            let s = (time(f) - (1.0 - settings.handover_blend)) / settings.handover_blend;
            let w = weights(f, finger);
            assert!(
                (w[0] - (1.0 - s * s * (3.0 - 2.0 * s))).abs() < 1e-12,
                "{} on frame {f}: {w:?}",
                finger.name()
            );
            assert_eq!(w[1], 1.0, "{} on frame {f}", finger.name());
        }
        assert_eq!(weights(grasp, finger)[0], 0.0);
        assert_eq!(
            weights(grasp + 1, finger),
            vec![1.0],
            "{}: the lid's alone",
            finger.name()
        );
        let_go += 1;
    }
    assert!(let_go >= 2, "fingers near both parts at the approach's end: {let_go}");
}
