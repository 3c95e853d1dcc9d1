//! `cams dataset import`: a recorded demonstration (params.npz, OBJ parts, meta.toml; see
//! `cams_io::read_recorded`) scored and written as a dataset `.npz`.

use std::io::Write;
use std::process::ExitCode;
use std::sync::Arc;

use cams_core::hand::Hand;
use cams_core::object::{GoalSequence, StageGoal};
use cams_io::dataset::DemoMeta;
use cams_optim::{BuildQuality, PartSurface};
use cams_shapes::demo::{Acceptance, Demonstration, Task, score};

use super::dataset::{build_record, rejection_kinds};
use super::shared::{check_points, create_folder, refuse_replacing};
use crate::cli::{GlobalArgs, ImportArgs};
use crate::exit::InputError;

/// The style name of an imported demonstration.
const RECORDED_STYLE: &str = "recorded";

pub fn run(global: &GlobalArgs, args: &ImportArgs) -> anyhow::Result<ExitCode> {
    check_points(args.points)?;
    let name = match &args.name {
        // `--name demo.npz` (or demo.NPZ) means the file demo.npz, not demo.npz.npz.
        Some(n) => match n.len().checked_sub(4).and_then(|at| n.split_at_checked(at)) {
            Some((stem, ext)) if ext.eq_ignore_ascii_case(".npz") => stem.to_string(),
            _ => n.clone(),
        },
        None => args
            .input
            .canonicalize()
            .ok()
            .and_then(|p| p.file_name().map(|n| n.to_string_lossy().into_owned()))
            .ok_or_else(|| InputError(format!("{}: cannot name the output; pass --name", args.input.display())))?,
    };
    // A plain file name: the demonstration lands in --out, not beside or above it.
    if name.is_empty() || name.starts_with('.') || std::path::Path::new(&name).file_name() != Some(name.as_ref()) {
        let given = args.name.as_deref().unwrap_or(&name);
        return Err(InputError(format!("--name `{given}`: must be a file name, without folders")).into());
    }
    let path = args.out.join(format!("{name}.npz"));
    let (params, meta) = (args.input.join("params.npz"), args.input.join("meta.toml"));
    refuse_replacing(
        [("--out", path.as_path())],
        &[
            (&params, "the recording's parameters"),
            (&meta, "the recording's meta.toml"),
        ],
    )?;
    if path.exists() && !args.force {
        return Err(InputError(format!("{} exists; pass --force to replace it", path.display())).into());
    }
    let recorded = cams_io::read_recorded(&args.input)?;
    let hand = Hand::open();
    let info = recorded.category.info();
    // The scorer takes a task; a recorded one has its own motion as the trajectory, and
    // its goals are the states at the stage ends.
    let mut start = 0;
    let stages = info
        .stages
        .iter()
        .zip(&recorded.trajectory.stage_end_frames)
        .map(|(s, end)| {
            let goal = StageGoal {
                name: s.name.to_string(),
                duration_secs: (end - start) as f64 / recorded.trajectory.fps,
                end: recorded.trajectory.states[*end].clone(),
            };
            start = *end;
            goal
        })
        .collect();
    let task = Task {
        category: recorded.category,
        instance_seed: 0,
        variation_seed: 0,
        object: recorded.object.clone(),
        goals: GoalSequence {
            initial: recorded.trajectory.states[0].clone(),
            stages,
        },
        trajectory: recorded.trajectory.clone(),
        initial_hand: recorded.hand_params[0],
        style: 0,
        jitter: Vec::new(),
    };
    let meta = DemoMeta {
        category: recorded.category,
        instance_seed: None,
        variation_seed: None,
        style: RECORDED_STYLE.into(),
        penetration_percent: 0.0,
        contact_movement: 0.0,
        articulation: 0.0,
    };
    // Prepared once for the plan extraction and the scoring.
    let surfaces: Arc<[PartSurface]> = recorded
        .object
        .parts
        .iter()
        .map(|p| PartSurface::with_quality(&p.mesh, BuildQuality::Balanced))
        .collect();
    let mut record = build_record(
        &hand,
        meta,
        recorded.object,
        recorded.trajectory,
        recorded.hand_params,
        args.points,
        0,
        &surfaces,
    );
    let demo = Demonstration {
        hand_params: record.hand_params.clone(),
        grasp_frame: record.trajectory.stage_end_frames[0],
        plan: record.plan.clone(),
        surfaces,
    };
    let acceptance = Acceptance::default();
    let verdict = score(&hand, &task, &demo, &acceptance);
    record.meta.penetration_percent = verdict.report.penetration_percent;
    record.meta.contact_movement = verdict.report.contact_movement;
    record.meta.articulation = verdict.report.articulation;
    let kinds = rejection_kinds(&verdict.report, verdict.within_limits, &acceptance);
    if args.reject
        && let Some(reason) = &verdict.rejection
    {
        anyhow::bail!("{}: rejected ({reason}); nothing written", args.input.display());
    }
    create_folder("--out", &args.out)?;
    cams_io::dataset::write_demo(&path, &record)?;
    let r = &verdict.report;
    let mut out = std::io::stdout().lock();
    if global.json {
        let value = serde_json::json!({
            "output": path,
            "category": record.meta.category.name(),
            "frames": record.hand_params.len(),
            "penetration_percent": r.penetration_percent,
            "contact_movement": r.contact_movement,
            "articulation": r.articulation,
            "within_limits": verdict.within_limits,
            "accepted": verdict.rejection.is_none(),
            "rejections": kinds,
        });
        writeln!(out, "{value}")?;
    } else if !global.quiet {
        let verdict_text = verdict
            .rejection
            .as_deref()
            .map_or("passes the thresholds".to_string(), |r| {
                format!("below the thresholds: {r}")
            });
        writeln!(
            out,
            "wrote {}: {} frames, Pen {:.3} %  Mov {:.3}  Art {:.3}; {verdict_text}",
            path.display(),
            record.hand_params.len(),
            r.penetration_percent,
            r.contact_movement,
            r.articulation
        )?;
    }
    Ok(ExitCode::SUCCESS)
}
