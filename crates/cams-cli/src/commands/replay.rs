//! `cams replay`: the object's trajectory with the hand riding on a part.

use std::io::Write;
use std::process::ExitCode;

use cams_core::sequence::{ManipulationSequence, ride_with};

use super::shared::{Output, check_outputs, load_request, mesh_inputs, task_inputs};
use crate::cli::{GlobalArgs, ReplayArgs};
use crate::exit::InputError;

pub fn run(global: &GlobalArgs, args: &ReplayArgs) -> anyhow::Result<ExitCode> {
    let (hand, request, _) = load_request(&args.goals, args.mano.as_deref(), global.quiet)?;
    let meshes = mesh_inputs(&args.goals, &request);
    let inputs = task_inputs(&args.goals, &meshes, args.mano.as_deref());
    let mut outputs = vec![Output::glb(&args.output)];
    outputs.extend(args.params.as_deref().map(Output::params));
    check_outputs(&outputs, &inputs)?;
    let object = &request.object;
    let part = match &args.attach {
        Some(name) => object.part_index(name).ok_or_else(|| {
            let names: Vec<&str> = object.parts.iter().map(|p| p.name.as_str()).collect();
            InputError(format!(
                "--attach: the object has no part `{name}` (its parts: {})",
                names.join(", ")
            ))
        })?,
        None => request.category.info().moving_part.unwrap_or(0),
    };
    let trajectory = &request.trajectory;
    let part_from_world_at_start = object.part_poses(&trajectory.states[0])[part].inverse();
    let hand_params = trajectory
        .states
        .iter()
        .map(|state| {
            ride_with(
                &request.initial_hand,
                &part_from_world_at_start,
                &object.part_poses(state)[part],
            )
        })
        .collect();
    let stages = request
        .goals
        .stages
        .iter()
        .zip(&trajectory.stage_end_frames)
        .map(|(s, end)| (s.name.clone(), *end))
        .collect();
    let sequence = ManipulationSequence::new(
        request.fps,
        Some(request.category),
        &hand,
        Vec::new(),
        hand_params,
        object.clone(),
        trajectory.states.clone(),
        stages,
    )?;
    cams_io::write_sequence_glb(&args.output, &sequence, &hand)?;
    if let Some(path) = &args.params {
        cams_io::write_params(path, &sequence)?;
    }
    let mut out = std::io::stdout().lock();
    if global.json {
        writeln!(
            out,
            "{}",
            serde_json::json!({
                "output": args.output,
                "params": args.params,
                "frames": sequence.num_frames(),
                "fps": sequence.fps,
                "attached_to": object.parts[part].name,
            })
        )?;
    } else if !global.quiet {
        writeln!(
            out,
            "wrote {}: {} frames at {} fps, the hand riding on `{}`",
            args.output.display(),
            sequence.num_frames(),
            sequence.fps,
            object.parts[part].name
        )?;
    }
    Ok(ExitCode::SUCCESS)
}
