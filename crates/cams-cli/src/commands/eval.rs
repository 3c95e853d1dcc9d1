//! `cams eval`: the paper's metrics on a sequence file.

use std::io::Write;
use std::process::ExitCode;

use anyhow::Context;
use cams_core::hand::HandKind;
use cams_eval::EvalConfig;

use super::shared::load_hand_model;
use crate::cli::{EvalArgs, GlobalArgs};
use crate::exit::InputError;

pub fn run(global: &GlobalArgs, args: &EvalArgs) -> anyhow::Result<ExitCode> {
    let sequence = cams_io::read_sequence_glb(&args.sequence)?;
    let model = load_hand_model(args.mano.as_deref())?;
    if sequence.hand.kind != model.kind() {
        let needs = match sequence.hand.kind {
            HandKind::Mano => "was made with a MANO model: pass it with --mano",
            HandKind::Open => "was made with the open hand: drop --mano",
        };
        return Err(InputError(format!("{}: the sequence {needs}", args.sequence.display())).into());
    }
    let hand = model
        .shaped(&sequence.hand.betas)
        .with_context(|| format!("{}: the hand's shape", args.sequence.display()))?;
    let report = cams_eval::evaluate(&sequence, &hand, &EvalConfig::default());
    let mut out = std::io::stdout().lock();
    if global.json {
        let mut value = serde_json::to_value(&report)?;
        if args.frames
            && let Some(serde_json::Value::Array(records)) = value.get_mut("per_frame")
        {
            // Numbered as the table's rows are.
            for (frame, record) in records.iter_mut().enumerate() {
                if let Some(record) = record.as_object_mut() {
                    record.insert("frame".into(), frame.into());
                }
            }
        }
        if !args.frames
            && let Some(map) = value.as_object_mut()
        {
            // Per-frame series as plain arrays; the full records only with --frames.
            let per_frame = map.remove("per_frame");
            if let Some(serde_json::Value::Array(frames)) = per_frame {
                let series = |key: &str| -> Vec<serde_json::Value> { frames.iter().map(|f| f[key].clone()).collect() };
                map.insert(
                    "penetration_percent_per_frame".into(),
                    series("penetration_percent").into(),
                );
                map.insert("contacts_per_frame".into(), series("contacts").into());
            }
        }
        writeln!(out, "{value}")?;
    } else if !global.quiet {
        let table = report.to_table();
        let mut lines = table.lines();
        writeln!(out, "{}: {}", args.sequence.display(), lines.next().unwrap_or_default())?;
        if args.frames {
            for line in lines {
                writeln!(out, "{line}")?;
            }
        }
    }
    Ok(ExitCode::SUCCESS)
}
