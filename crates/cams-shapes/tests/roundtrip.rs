//! The synthesizer's round trip: a scripted demonstration -> its extracted plan ->
//! synthesis from the plan reproduces the demonstration, physically plausible by the
//! paper's metrics; and stage 2 pushes a sunken hand out of the part.

use cams_core::hand::{Finger, Hand, HandParams, Preset};
use cams_core::object::{ArticulatedObject, Category, GoalSequence, ObjectTrajectory, Rigid};
use cams_core::plan::CamsPlan;
use cams_core::request::default_initial_hand;
use cams_eval::{EvalConfig, Report, evaluate_vertices};
use cams_optim::{
    ExtractSettings, MatchedContacts, Scene, Silent, SynthInput, SynthSettings, contact_stage, extract_plan, fit_plan,
    synthesize, synthesize_in,
};
use cams_shapes::demo::{Demonstration, demonstrate, grasp_styles};
use cams_shapes::{Overrides, generate};
use glam::DVec3;

const FPS: f64 = 30.0;

struct Case {
    hand: Hand,
    object: ArticulatedObject,
    trajectory: ObjectTrajectory,
    initial: HandParams,
    demo: Demonstration,
    plan: CamsPlan,
}

impl Case {
    fn new(category: Category, seed: u64) -> Self {
        let hand = Hand::open();
        let object = generate(category, seed, &Overrides::default());
        let goals = GoalSequence::category_default(category, object.rest_state(Rigid::IDENTITY));
        let trajectory = ObjectTrajectory::new(&goals, FPS).unwrap();
        let initial = default_initial_hand(
            &object,
            &trajectory.states[0],
            hand.anatomical_frames(),
            Preset::Relaxed,
        );
        let style = &grasp_styles(category)[0];
        let demo = demonstrate(
            &hand,
            &object,
            &trajectory.states,
            &trajectory.stage_end_frames,
            &initial,
            style,
            &[],
        )
        .unwrap();
        let plan = extract_plan(
            &hand,
            &demo.hand_params,
            &object,
            &trajectory.states,
            &trajectory.stage_end_frames,
            &ExtractSettings::default(),
        );
        Self {
            hand,
            object,
            trajectory,
            initial,
            demo,
            plan,
        }
    }

    fn input(&self) -> SynthInput<'_> {
        SynthInput {
            hand: &self.hand,
            object: &self.object,
            states: &self.trajectory.states,
            stage_end_frames: &self.trajectory.stage_end_frames,
            initial_hand: &self.initial,
            plan: &self.plan,
        }
    }

    fn report(&self, params: &[HandParams]) -> Report {
        let vertices: Vec<Vec<DVec3>> = params.iter().map(|p| self.hand.pose(p).vertices()).collect();
        evaluate_vertices(
            &self.object,
            &self.trajectory.states,
            FPS,
            &vertices,
            &EvalConfig::default(),
        )
    }

    /// Mean keypoint distance to the demonstration over all frames and keypoints, metres.
    fn keypoint_error(&self, params: &[HandParams]) -> f64 {
        let mut sum = 0.0;
        for (a, b) in self.demo.hand_params.iter().zip(params) {
            let (ka, kb) = (self.hand.pose(a).keypoints(), self.hand.pose(b).keypoints());
            sum += ka.iter().zip(&kb).map(|(p, q)| (*p - *q).length()).sum::<f64>() / ka.len() as f64;
        }
        sum / params.len() as f64
    }
}

fn round_trip(category: Category, seed: u64) {
    let case = Case::new(category, seed);
    let out = synthesize(case.input(), &SynthSettings::default(), &mut Silent).unwrap();
    let report = case.report(&out.hand_params);
    let error = case.keypoint_error(&out.hand_params);
    let demo = case.report(&case.demo.hand_params);
    println!(
        "{category:?} seed {seed}: demonstration Pen {:.3} % Mov {:.3} Art {:.3}",
        demo.penetration_percent, demo.contact_movement, demo.articulation
    );
    println!(
        "{category:?} seed {seed}: Pen {:.3} % Mov {:.3} Art {:.3}, keypoints {:.1} mm from the demonstration, \
         at most {:.1} mm under the table",
        report.penetration_percent,
        report.contact_movement,
        report.articulation,
        error * 1e3,
        report.max_table_depth_m * 1e3
    );
    // Only an acceptable demonstration is worth reproducing.
    assert!(
        demo.penetration_percent <= 0.5 && demo.contact_movement >= 0.95 && demo.articulation >= 0.95,
        "the demonstration itself fails: Pen {} Mov {} Art {}",
        demo.penetration_percent,
        demo.contact_movement,
        demo.articulation
    );
    assert!(error < 0.01, "mean keypoint distance {error} m");
    assert!(report.penetration_percent <= 0.2, "Pen {}", report.penetration_percent);
    assert!(report.contact_movement >= 0.95, "Mov {}", report.contact_movement);
    assert!(report.articulation >= 0.95, "Art {}", report.articulation);
    // Pen's depth, under the table.
    assert!(
        report.max_table_depth_m <= 0.005,
        "{} m under the table",
        report.max_table_depth_m
    );
}

#[test]
fn laptop_round_trip() {
    round_trip(Category::Laptop, 0);
}

#[test]
fn extracted_plan_has_the_styles_fingers() {
    let case = Case::new(Category::Laptop, 1);
    let style = &grasp_styles(Category::Laptop)[0];
    let mut expected = [false; 5];
    for c in style.contacts {
        expected[c.finger.index()] = true;
    }
    // The grasp closes at the first transition with the style's fingers and holds to the
    // end (where the lid stands open, the ring finger of this instance's hand, kept above
    // the table, comes within the contact distance too).
    for transition in 0..case.plan.num_stages() {
        let fingers: [bool; 5] = std::array::from_fn(|f| case.plan.contacts[transition][style.ride_part][f].is_some());
        if transition == 0 {
            assert_eq!(fingers, expected, "transition {transition}");
        } else {
            assert!(
                (0..5).all(|f| fingers[f] || !expected[f]),
                "transition {transition}: {fingers:?}"
            );
        }
    }
}

/// The laptop (seed 0) case, its scene, default settings, matched contacts and stage 1's
/// motion, for a test of stage 2 from a disturbed stage 1.
fn with_laptop_stage1(test: impl FnOnce(&Case, &Scene, &SynthSettings, &MatchedContacts, Vec<HandParams>)) {
    let case = Case::new(Category::Laptop, 0);
    let scene = Scene::new(case.input()).unwrap();
    let settings = SynthSettings::default();
    let matched = MatchedContacts::new(&case.plan, scene.surfaces(), settings.patch_angle_rad, &mut Silent);
    let (stage1, _) = fit_plan(&scene, &matched, &settings);
    test(&case, &scene, &settings, &matched, stage1);
}

#[test]
fn contact_stage_pushes_a_sunken_hand_out() {
    with_laptop_stage1(|case, scene, settings, matched, stage1| {
        // Push the hand 1 cm into the lid against the index finger's contact normal from the
        // grasp on, easing in over the frames before it (a motion, not a jump).
        let grasp = case.trajectory.stage_end_frames[0];
        let normal = matched.patches[0][1][Finger::Index.index()]
            .as_ref()
            .expect("the index finger touches the lid")
            .normal;
        let sunk: Vec<HandParams> = stage1
            .iter()
            .enumerate()
            .map(|(f, p)| {
                let mut p = *p;
                let depth = 0.01 * ((f as f64 - (grasp as f64 - 10.0)) / 10.0).clamp(0.0, 1.0);
                let lid = case.object.part_poses(&case.trajectory.states[f])[1];
                p.wrist -= lid.transform_vector(normal) * depth;
                p
            })
            .collect();
        let before = case.report(&sunk);
        // The lid is thinner than 1 cm, so no vertex is 1 cm deep; the fingers cut through it.
        assert!(
            before.max_penetration_m > 0.003,
            "the test must start deep: {} m",
            before.max_penetration_m
        );
        let (after, _) = contact_stage(scene, matched, &sunk, settings);
        let report = case.report(&after);
        println!(
            "max depth {:.2} mm before, {:.2} mm after",
            before.max_penetration_m * 1e3,
            report.max_penetration_m * 1e3
        );
        assert!(
            report.max_penetration_m <= 0.002,
            "deepest vertex {} m",
            report.max_penetration_m
        );
    });
}

#[test]
fn contact_stage_lifts_a_hand_out_of_the_table() {
    with_laptop_stage1(|case, scene, settings, matched, stage1| {
        // The table: the object's lowest point at frame 0, as cams-eval has it.
        let table = case.object.lowest_point_y(&case.trajectory.states[0]);
        // Sink the hand's lowest point 1 cm under the table over frames 8-20 of the approach
        // (easing in and out), while it is still in front of the laptop.
        let sunk: Vec<HandParams> = stage1
            .iter()
            .enumerate()
            .map(|(f, p)| {
                let mut p = *p;
                let ease =
                    (std::f64::consts::PI * (f as f64 - 8.0) / 12.0).sin().max(0.0) * f64::from(u8::from(f <= 20));
                let lowest = case
                    .hand
                    .pose(&p)
                    .vertices()
                    .iter()
                    .map(|v| v.y)
                    .fold(f64::INFINITY, f64::min);
                p.wrist.y -= (lowest - table + 0.01).max(0.0) * ease;
                p
            })
            .collect();
        let before = case.report(&sunk);
        assert!(
            before.max_table_depth_m > 0.0095,
            "the test must start under the table: {} m",
            before.max_table_depth_m
        );
        let depth = |table: bool| {
            let settings = SynthSettings {
                table,
                ..settings.clone()
            };
            case.report(&contact_stage(scene, matched, &sunk, &settings).0)
                .max_table_depth_m
        };
        let (with, without) = (depth(true), depth(false));
        println!(
            "deepest under the table: {:.2} mm before, {:.2} mm after, {:.2} mm without the table term",
            before.max_table_depth_m * 1e3,
            with * 1e3,
            without * 1e3
        );
        assert!(with <= 0.002, "deepest vertex {with} m under the table");
        // The term is what lifts it: without it, the hand stays under.
        assert!(without > 0.005, "without the table term {without} m");
    });
}

#[test]
fn the_aligned_start_reaches_as_low_a_stage_1_minimum_in_fewer_steps() {
    // Stage 1 from the initial hand moved rigidly onto each frame's targets, against
    // stage 1 from the initial hand on every frame: a minimum as low, sooner.
    for (category, seed) in [(Category::Laptop, 0), (Category::Kettle, 0)] {
        let case = Case::new(category, seed);
        let scene = Scene::new(case.input()).unwrap();
        let run = |aligned_start: bool| {
            let settings = SynthSettings {
                aligned_start,
                ..SynthSettings::default()
            };
            let matched = MatchedContacts::new(&case.plan, scene.surfaces(), settings.patch_angle_rad, &mut Silent);
            fit_plan(&scene, &matched, &settings).1
        };
        let (aligned, initial) = (run(true), run(false));
        println!(
            "{category:?}: aligned start {} steps to {:.6}, initial hand {} steps to {:.6}",
            aligned.iterations,
            aligned.cost(),
            initial.iterations,
            initial.cost()
        );
        assert!(aligned.converged && initial.converged);
        assert!(aligned.iterations < initial.iterations, "{category:?}");
        // No worse a minimum (from the initial hand, the kettle's stage 1 stops in a worse one).
        assert!(
            aligned.cost() <= initial.cost() * (1.0 + 1e-3),
            "{category:?}: {} vs {}",
            aligned.cost(),
            initial.cost()
        );
    }
}

#[test]
fn synthesis_is_deterministic() {
    let case = Case::new(Category::Laptop, 2);
    // On this thread the solver's workspace is the one the demonstration's synthesis
    // left (another plan, other settings); on a new thread it is made afresh.
    let a = synthesize(case.input(), &SynthSettings::default(), &mut Silent).unwrap();
    let b = synthesize(case.input(), &SynthSettings::default(), &mut Silent).unwrap();
    let fresh = std::thread::scope(|s| {
        s.spawn(|| synthesize(case.input(), &SynthSettings::default(), &mut Silent).unwrap())
            .join()
            .unwrap()
    });
    assert_eq!(a.hand_params, b.hand_params);
    assert_eq!(a.hand_params, fresh.hand_params);
}

#[test]
fn a_scene_prepared_for_one_plan_serves_another_as_a_fresh_one_would() {
    // Scene::for_plan shares the part surfaces: the synthesis of the second plan must be
    // the one a scene prepared for it alone gives, bit for bit.
    let first = Case::new(Category::Laptop, 1);
    let second = Case::new(Category::Laptop, 2);
    let input = SynthInput {
        plan: &second.plan,
        ..first.input()
    };
    let fresh = synthesize(input, &SynthSettings::default(), &mut Silent).unwrap();
    let base = Scene::new(first.input()).unwrap();
    let shared = synthesize_in(
        &base.for_plan(&second.plan).unwrap(),
        &SynthSettings::default(),
        &mut Silent,
    )
    .unwrap();
    assert_eq!(shared.hand_params, fresh.hand_params);
    assert_ne!(second.plan, first.plan, "the two plans differ");
    // A plan of another shape is refused, as Scene::new refuses it.
    let mut wrong = second.plan.clone();
    wrong.num_parts += 1;
    assert!(base.for_plan(&wrong).is_err());
}

#[test]
fn bucket_round_trip() {
    round_trip(Category::Bucket, 0);
}

#[test]
fn scissors_round_trip() {
    round_trip(Category::Scissors, 0);
}

#[test]
fn pliers_round_trip() {
    // Instance 3's style-0 demonstration, kept above the table, fails Art (0.77): no
    // accepted demonstration to reproduce.
    round_trip(Category::Pliers, 4);
}

#[test]
fn kettle_round_trip() {
    round_trip(Category::Kettle, 0);
}
