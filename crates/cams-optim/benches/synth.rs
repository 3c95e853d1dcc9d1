//! The synthesizer's speed on one core: a 120-frame, two-stage laptop opening synthesized
//! from a scripted demonstration's plan, by Levenberg-Marquardt (cams) and by the
//! reference implementation's Adam schedule over the same residuals, with the final costs
//! and the paper's metrics of both. cams and the reference take turns: before and after
//! each of five reference runs, cams runs for as long as a reference run takes (about two
//! seconds); each reference run is set against the mean of the cams runs on either side
//! of it (a run's total against a mean of the same stretch of the machine's time), and
//! the speed-up is the median over the reference runs. Run with `cargo bench -p cams-optim`.
//!
//! Each run, of either method, first prepares the object ([`Scene::new`]: the parts'
//! surfaces and BVHs, which depend on the object alone) and then synthesizes on it
//! ([`synthesize_in`]: the plan's contact patches, stage 1 and stage 2). Both are timed,
//! and the speed-up is printed both ways: per synthesis on a prepared object (how `cams
//! synth` runs its samples, and an engine its motions of one object), and with each run's
//! preparation counted too.

use std::time::Instant;

use cams_core::hand::{Hand, HandParams, Preset};
use cams_core::object::{Category, GoalSequence, ObjectTrajectory, Rigid};
use cams_core::request::default_initial_hand;
use cams_eval::{EvalConfig, Report, evaluate_vertices};
use cams_optim::{
    ExtractSettings, Method, Scene, Silent, SynthInput, SynthSettings, Synthesis, Term, extract_plan, synthesize_in,
};
use cams_shapes::demo::{demonstrate, grasp_styles};
use cams_shapes::{Overrides, generate};
use glam::DVec3;

const FPS: f64 = 30.0;

/// Reference runs, each between two blocks of cams runs.
const REFERENCE_RUNS: usize = 5;
/// Seconds of cams runs in a block: about one reference run's, so that each reference run
/// is set against as long a stretch of this machine's time on either side of it. (Against
/// seven cams runs, a quarter of a second, the ratios of one bench spread over 70-132x
/// when the machine's speed swung from second to second.)
const BLOCK_SECONDS: f64 = 2.0;
/// Runs in a block without the reference.
const ALONE_RUNS: usize = 7;

fn main() {
    // `cargo bench` passes `--bench`; `-- --no-reference` skips the slow reference mode.
    let skip_reference = std::env::args().any(|a| a == "--no-reference");
    let hand = Hand::open();
    let object = generate(Category::Laptop, 0, &Overrides::default());
    let mut goals = GoalSequence::category_default(Category::Laptop, object.rest_state(Rigid::IDENTITY));
    // 1.5 s approach + 2.47 s opening at 30 fps: frames 0..=119.
    goals.stages[0].duration_secs = 1.5;
    goals.stages[1].duration_secs = 2.47;
    let trajectory = ObjectTrajectory::new(&goals, FPS).expect("valid durations");
    let initial = default_initial_hand(
        &object,
        &trajectory.states[0],
        hand.anatomical_frames(),
        Preset::Relaxed,
    );
    let style = &grasp_styles(Category::Laptop)[0];
    let demo = demonstrate(
        &hand,
        &object,
        &trajectory.states,
        &trajectory.stage_end_frames,
        &initial,
        style,
        &[],
    )
    .expect("the laptop's style has a surface to touch");
    let plan = extract_plan(
        &hand,
        &demo.hand_params,
        &object,
        &trajectory.states,
        &trajectory.stage_end_frames,
        &ExtractSettings::default(),
    );
    let input = SynthInput {
        hand: &hand,
        object: &object,
        states: &trajectory.states,
        stage_end_frames: &trajectory.stage_end_frames,
        initial_hand: &initial,
        plan: &plan,
    };
    let report = |params: &[HandParams]| -> Report {
        let vertices: Vec<Vec<DVec3>> = params.iter().map(|p| hand.pose(p).vertices()).collect();
        evaluate_vertices(&object, &trajectory.states, FPS, &vertices, &EvalConfig::default())
    };
    println!(
        "laptop seed 0, {} frames, stages end at {:?}, one thread",
        trajectory.num_frames(),
        trajectory.stage_end_frames
    );

    // cams and the reference take turns: a block of cams runs, a reference run, another
    // block, and so on. The outputs are the same every run (checked); the first is kept
    // whole, the others' motions are dropped once compared.
    let run = |settings: &SynthSettings| -> Run {
        let start = Instant::now();
        let scene = Scene::new(input).expect("a valid object");
        let prepared = Instant::now();
        let out = synthesize_in(&scene, settings, &mut Silent).expect("the plan fits");
        let end = Instant::now();
        Run {
            whole: (end - start).as_secs_f64(),
            synthesis: (end - prepared).as_secs_f64(),
            out,
        }
    };
    let mut first: Option<Synthesis> = None;
    let mut run_cams = |seconds: f64, at_least: usize| -> Vec<Run> {
        let mut runs: Vec<Run> = Vec::new();
        while runs.len() < at_least || runs.iter().map(|r| r.whole).sum::<f64>() < seconds {
            let mut r = run(&SynthSettings::default());
            match &first {
                None => first = Some(r.out.clone()),
                Some(f) => assert_eq!(f.hand_params, r.out.hand_params, "the same input, the same motion"),
            }
            r.out.hand_params = Vec::new();
            r.out.stage1_hand_params = Vec::new();
            runs.push(r);
        }
        runs
    };
    let reference_settings = SynthSettings {
        method: Method::ReferenceAdam,
        ..SynthSettings::default()
    };
    let (block_seconds, at_least, reference_runs) = if skip_reference {
        (0.0, ALONE_RUNS, 0)
    } else {
        (BLOCK_SECONDS, 1, REFERENCE_RUNS)
    };
    let mut blocks = vec![run_cams(block_seconds, at_least)];
    let mut references = Vec::new();
    for _ in 0..reference_runs {
        references.push(run(&reference_settings));
        blocks.push(run_cams(block_seconds, at_least));
    }
    let median = |mut times: Vec<f64>| -> f64 {
        times.sort_by(f64::total_cmp);
        times[times.len() / 2]
    };
    let mean = |times: &[f64]| times.iter().sum::<f64>() / times.len() as f64;
    // Per reference run, its time against the mean of the cams runs beside it, by `time`.
    let ratios = |time: fn(&Run) -> f64| -> Vec<f64> {
        references
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let beside: Vec<f64> = blocks[i].iter().chain(&blocks[i + 1]).map(time).collect();
                time(r) / mean(&beside)
            })
            .collect()
    };
    let (per_synthesis, with_preparation) = (ratios(|r| r.synthesis), ratios(|r| r.whole));
    let mut lm: Vec<Run> = blocks.into_iter().flatten().collect();
    let lm_synthesis = median(lm.iter().map(|r| r.synthesis).collect());
    lm.sort_by(|a, b| a.whole.total_cmp(&b.whole));
    let lm_mean = mean(&lm.iter().map(|r| r.whole).collect::<Vec<_>>());
    let first = first.expect("cams ran");
    let label = if skip_reference {
        format!("cams (LM), median of {} runs (fastest {:.4} s)", lm.len(), lm[0].whole)
    } else {
        format!(
            "cams (LM), median of {} runs, taking turns with the reference's (fastest {:.4} s, mean {lm_mean:.4} s)",
            lm.len(),
            lm[0].whole
        )
    };
    print_row(&label, &lm[lm.len() / 2], lm_synthesis, &report(&first.hand_params));
    if references.is_empty() {
        return;
    }
    let adam_synthesis = median(references.iter().map(|r| r.synthesis).collect());
    references.sort_by(|a, b| a.whole.total_cmp(&b.whole));
    let adam = &references[references.len() / 2];
    print_row(
        &format!("reference mode (Adam), median of {} runs", references.len()),
        adam,
        adam_synthesis,
        &report(&adam.out.hand_params),
    );
    let each = |ratios: &[f64]| ratios.iter().map(|r| format!("{r:.0}x")).collect::<Vec<_>>().join(", ");
    println!(
        "speed-up per synthesis on a prepared object: {:.0}x (the median over the reference runs, each against \
         the mean of the cams runs beside it: {})",
        median(per_synthesis.clone()),
        each(&per_synthesis)
    );
    println!(
        "speed-up with each run preparing the object: {:.0}x ({})",
        median(with_preparation.clone()),
        each(&with_preparation)
    );
}

/// One timed run: the object's preparation and the synthesis, and the synthesis alone.
struct Run {
    whole: f64,
    synthesis: f64,
    out: Synthesis,
}

/// A method's row: the times of its median run (`synthesis`: the median of the runs'
/// synthesis times), its final costs and `report`'s metrics.
fn print_row(label: &str, run: &Run, synthesis: f64, report: &Report) {
    let out = &run.out;
    let stage2 = out.stage2.as_ref().expect("stage 2 runs by default");
    println!("{label}:");
    println!(
        "  stage 1 {:8.4} s ({} iterations, linear solves {:.4} s)  stage 2 {:8.4} s ({} iterations, {} rounds, targets {:.4} s, linear solves {:.4} s)  set-up {:.4} s",
        out.stage1.seconds,
        out.stage1.iterations,
        out.stage1.linear_seconds,
        stage2.seconds,
        stage2.iterations,
        stage2.rounds,
        stage2.target_seconds,
        stage2.linear_seconds,
        run.synthesis - out.stage1.seconds - stage2.seconds,
    );
    println!(
        "  synthesis {:8.4} s (median {synthesis:.4} s)  object's preparation {:.4} s  total {:8.4} s",
        run.synthesis,
        run.whole - run.synthesis,
        run.whole
    );
    let costs = |c: &[f64; Term::COUNT]| -> String {
        Term::ALL
            .iter()
            .zip(c)
            .filter(|(_, v)| **v != 0.0)
            .map(|(t, v)| format!("{} {:.4}", t.name(), v))
            .collect::<Vec<_>>()
            .join(", ")
    };
    println!("  stage 1 cost {:.4}: {}", out.stage1.cost(), costs(&out.stage1.costs));
    println!("  stage 2 cost {:.4}: {}", stage2.cost(), costs(&stage2.costs));
    println!(
        "  Pen {:.3} %  max depth {:.2} mm  Mov {:.3}  Art {:.3}",
        report.penetration_percent,
        report.max_penetration_m * 1e3,
        report.contact_movement,
        report.articulation
    );
}
