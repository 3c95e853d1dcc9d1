//! What the viewer's integration tests and benchmark look at: the shipped laptop task
//! (two parts) replayed with the hand riding on the lid, as `cams replay` makes it.

#![allow(dead_code)] // The tests and the benchmark each use a subset.

use std::path::Path;

use cams_core::hand::{Hand, HandModel};
use cams_core::sequence::{ManipulationSequence, ride_with};
use cams_viewer::{Headless, SceneInputs};

/// The laptop example's sequence, with the hand riding on the lid.
pub fn laptop() -> ManipulationSequence {
    let goals = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/examples/laptop.toml");
    let hand = Hand::open();
    let generate = |category, seed, _size| {
        Ok(cams_shapes::generate(
            category,
            seed,
            &cams_shapes::Overrides::default(),
        ))
    };
    let ctx = cams_io::GoalsContext {
        generator: &generate,
        frames: hand.anatomical_frames(),
    };
    let request = cams_io::read_goals(&goals, &ctx).unwrap();
    let lid = request.object.part_index("lid").unwrap();
    let poses = |state| request.object.part_poses(state)[lid];
    let start = poses(&request.trajectory.states[0]).inverse();
    let params = request
        .trajectory
        .states
        .iter()
        .map(|s| ride_with(&request.initial_hand, &start, &poses(s)))
        .collect();
    let stages = request
        .goals
        .stages
        .iter()
        .zip(&request.trajectory.stage_end_frames)
        .map(|(s, e)| (s.name.clone(), *e))
        .collect();
    ManipulationSequence::new(
        request.fps,
        Some(request.category),
        &hand,
        Vec::new(),
        params,
        request.object.clone(),
        request.trajectory.states.clone(),
        stages,
    )
    .unwrap()
}

/// Scene inputs for a sequence made with the open hand.
pub fn inputs(sequence: ManipulationSequence) -> SceneInputs {
    SceneInputs::new(sequence, &HandModel::open()).unwrap()
}

/// The headless renderer with `samples` per pixel, or `None` (after a note) when this
/// machine has no graphics adapter; under `CAMS_REQUIRE_CROSSCHECKS=1` (CI) it must
/// have one.
pub fn gpu(samples: u32) -> Option<Headless> {
    match Headless::new(samples) {
        Ok(gpu) => Some(gpu),
        Err(e) => {
            assert!(
                std::env::var("CAMS_REQUIRE_CROSSCHECKS").as_deref() != Ok("1"),
                "a graphics adapter is required (CAMS_REQUIRE_CROSSCHECKS=1): {e}"
            );
            eprintln!("note: skipping, no graphics adapter: {e}");
            None
        }
    }
}
