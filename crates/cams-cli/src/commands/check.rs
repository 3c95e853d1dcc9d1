//! `cams check`: validate a goals file and summarise the task.

use std::io::Write;
use std::process::ExitCode;

use cams_core::object::JointKind;
use cams_core::request::{ObjectSource, object_bounds};

use super::shared::load_request;
use crate::cli::{CheckArgs, GlobalArgs};

pub fn run(global: &GlobalArgs, args: &CheckArgs) -> anyhow::Result<ExitCode> {
    let (_, request, warnings) = load_request(&args.goals, args.mano.as_deref(), global.quiet)?;
    let object = &request.object;
    let trajectory = &request.trajectory;
    let (lo, hi) = object_bounds(object, &request.goals.initial);
    let size = hi - lo;
    let mut out = std::io::stdout().lock();
    let source = match &request.object_source {
        ObjectSource::Generated { seed, size } => match size {
            Some(s) => format!("built-in instance, seed {seed}, size {s} m"),
            None => format!("built-in instance, seed {seed}"),
        },
        ObjectSource::Meshes(files) => format!("meshes {}", files.join(", ")),
    };
    if global.json {
        let parts: Vec<_> = object
            .parts
            .iter()
            .map(|p| {
                let (a, b) = p.mesh.bounds();
                serde_json::json!({
                    "name": p.name,
                    "vertices": p.mesh.vertices.len(),
                    "triangles": p.mesh.triangles.len(),
                    "closed": p.mesh.topology().is_closed_and_oriented(),
                    "size_m": (b - a).to_array(),
                })
            })
            .collect();
        let stages: Vec<_> = request
            .goals
            .stages
            .iter()
            .zip(&trajectory.stage_end_frames)
            .map(|(s, end)| {
                serde_json::json!({
                    "name": s.name,
                    "duration_secs": s.duration_secs,
                    "end_frame": end,
                    "joint_values": s.end.joint_values,
                    "root_position": s.end.world_from_root.translation.to_array(),
                })
            })
            .collect();
        let summary = serde_json::json!({
            "file": args.goals,
            "category": request.category.name(),
            "task": request.category.info().task,
            "object": source,
            "object_size_m": size.to_array(),
            "parts": parts,
            "fps": request.fps,
            "frames": trajectory.num_frames(),
            "duration_secs": request.goals.stages.iter().map(|s| s.duration_secs).sum::<f64>(),
            "stages": stages,
            "hand_wrist": request.initial_hand.wrist.to_array(),
            "warnings": warnings,
        });
        writeln!(out, "{summary}")?;
        return Ok(ExitCode::SUCCESS);
    }
    if global.quiet {
        return Ok(ExitCode::SUCCESS);
    }
    let info = request.category.info();
    writeln!(out, "{}: {} ({})", args.goals.display(), info.name, info.task)?;
    writeln!(
        out,
        "object: {source}; {:.3} x {:.3} x {:.3} m at the start",
        size.x, size.y, size.z
    )?;
    for p in &object.parts {
        let (a, b) = p.mesh.bounds();
        let closed = if p.mesh.topology().is_closed_and_oriented() {
            "closed"
        } else {
            "not closed (inside tests fall back to winding numbers)"
        };
        writeln!(
            out,
            "  part {:<8} {:>6} triangles, {:.3} x {:.3} x {:.3} m, {closed}",
            p.name,
            p.mesh.triangles.len(),
            b.x - a.x,
            b.y - a.y,
            b.z - a.z
        )?;
    }
    for j in &object.joints {
        let what = match &j.kind {
            JointKind::Revolute { limits, .. } => format!(
                "revolute, {:.0} to {:.0} degrees",
                limits[0].to_degrees(),
                limits[1].to_degrees()
            ),
            JointKind::Prismatic { limits, .. } => format!("prismatic, {} to {} m", limits[0], limits[1]),
            JointKind::Fixed => "fixed".into(),
        };
        writeln!(
            out,
            "  joint {} ({} -> {}): {what}",
            j.name, object.parts[j.parent].name, object.parts[j.child].name
        )?;
    }
    let w = request.initial_hand.wrist;
    writeln!(out, "hand: wrist at ({:.3}, {:.3}, {:.3}) m", w.x, w.y, w.z)?;
    writeln!(
        out,
        "stages: {} frames at {} fps, {:.2} s",
        trajectory.num_frames(),
        request.fps,
        request.goals.stages.iter().map(|s| s.duration_secs).sum::<f64>()
    )?;
    let mut start = 0;
    for (i, (s, end)) in request
        .goals
        .stages
        .iter()
        .zip(&trajectory.stage_end_frames)
        .enumerate()
    {
        let goal: Vec<String> = object
            .joints
            .iter()
            .zip(&s.end.joint_values)
            .map(|(j, v)| match j.kind {
                JointKind::Revolute { .. } => format!("{} {:.1} deg", j.name, v.to_degrees()),
                _ => format!("{} {v:.4} m", j.name),
            })
            .chain(std::iter::once({
                let p = s.end.world_from_root.translation;
                format!("{} at ({:.3}, {:.3}, {:.3})", object.parts[0].name, p.x, p.y, p.z)
            }))
            .collect();
        writeln!(
            out,
            // Numbered as errors name them (`stage[0].duration_secs`).
            "  stage[{i}] {:<9} {:>5.2} s  frames {start:>3}-{end:<3}  {}",
            s.name,
            s.duration_secs,
            goal.join(", ")
        )?;
        start = *end;
    }
    writeln!(out, "ok")?;
    Ok(ExitCode::SUCCESS)
}
