//! The library's whole pipeline, as an engine would embed it: an object and its task, a
//! plan (here from a scripted demonstration; `cams-planner` samples them instead), the
//! synthesis, the sequence and its scores. `cargo run --release -p cams-optim --example
//! pipeline`; `cams_io::write_sequence_glb(path, &seq, &hand)` would write it as glTF.

use cams_core::hand::{Hand, Preset};
use cams_core::object::{Category, GoalSequence, ObjectTrajectory, Rigid};
use cams_core::request::default_initial_hand;
use cams_core::sequence::ManipulationSequence;
use cams_optim::{ExtractSettings, Silent, SynthInput, SynthSettings, extract_plan, synthesize};
use cams_shapes::demo::{demonstrate, grasp_styles};
use cams_shapes::{Overrides, generate};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let hand = Hand::open();
    // A laptop (instance seed 0) opened along its category's default goals at 30 fps.
    let object = generate(Category::Laptop, 0, &Overrides::default());
    let goals = GoalSequence::category_default(Category::Laptop, object.rest_state(Rigid::IDENTITY));
    let trajectory = ObjectTrajectory::new(&goals, 30.0)?;
    let initial = default_initial_hand(
        &object,
        &trajectory.states[0],
        hand.anatomical_frames(),
        Preset::Relaxed,
    );
    let ends = &trajectory.stage_end_frames;

    // A plan: extracted from a scripted demonstration of the first grasp style.
    let style = &grasp_styles(Category::Laptop)[0];
    let demo = demonstrate(&hand, &object, &trajectory.states, ends, &initial, style, &[])?;
    let plan = extract_plan(
        &hand,
        &demo.hand_params,
        &object,
        &trajectory.states,
        ends,
        &ExtractSettings::default(),
    );

    // The synthesis: one MANO parameter set per frame; warnings go to the reporter.
    let input = SynthInput {
        hand: &hand,
        object: &object,
        states: &trajectory.states,
        stage_end_frames: ends,
        initial_hand: &initial,
        plan: &plan,
    };
    let out = synthesize(input, &SynthSettings::default(), &mut Silent)?;

    // Packaged as a sequence (what cams-io writes and reads) and scored.
    let stages = goals
        .stages
        .iter()
        .map(|s| s.name.clone())
        .zip(ends.iter().copied())
        .collect();
    let mut seq = ManipulationSequence::new(
        trajectory.fps,
        Some(Category::Laptop),
        &hand,
        Vec::new(),
        out.hand_params,
        object.clone(),
        trajectory.states.clone(),
        stages,
    )?;
    seq.contacts = out.contacts;
    seq.plan = Some(plan);
    let report = cams_eval::evaluate(&seq, &hand, &cams_eval::EvalConfig::default());
    report.store_in(&mut seq);
    println!(
        "{} frames: Pen {:.3} %  Mov {:.3}  Art {:.3}; wrist at the last frame {:?} m",
        seq.num_frames(),
        report.penetration_percent,
        report.contact_movement,
        report.articulation,
        seq.hand_params.last().map(|p| p.wrist)
    );
    Ok(())
}
