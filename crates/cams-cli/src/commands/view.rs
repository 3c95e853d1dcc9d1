//! `cams view`: the viewer window, or one frame rendered headlessly to a PNG.

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

use cams_viewer::{Headless, Overlay, Overlays, SceneInputs, ScreenshotOptions, WindowOptions};

use super::shared::{Output, check_outputs, load_hand_model};
use crate::cli::{GlobalArgs, ViewArgs};
use crate::exit::InputError;

pub fn run(global: &GlobalArgs, args: &ViewArgs) -> anyhow::Result<ExitCode> {
    let overlays = overlays(args.overlays.as_deref());
    let model = load_hand_model(args.mano.as_deref())?;
    let mut out = std::io::stdout().lock();
    let Some(output) = &args.screenshot else {
        let report = cams_viewer::run_window(WindowOptions {
            files: args.files.clone(),
            hand_model: model,
            overlays,
            start_frame: args.frame,
            quit_after_frames: args.quit_after_frames,
        })?;
        if global.json {
            let json = serde_json::json!({
                "frames_drawn": report.frames_drawn,
                "played_secs": report.played_secs,
                "last_frame": report.last_frame,
                "files_open": report.files_open,
                "messages": report.messages,
            });
            writeln!(out, "{json}")?;
        } else if !global.quiet {
            writeln!(
                out,
                "drew {} frames, played {:.2} s, {} file(s) open",
                report.frames_drawn, report.played_secs, report.files_open
            )?;
            // Files that did not open were messages in the window; they are said here too.
            for message in &report.messages {
                eprintln!("warning: {message}");
            }
        }
        // Given files and none opened: the window showed nothing the user asked for.
        if !args.files.is_empty() && report.files_open == 0 {
            let first = report.messages.first().map_or("no file opened", String::as_str);
            return Err(InputError(format!("no file opened: {first}")).into());
        }
        return Ok(ExitCode::SUCCESS);
    };
    let mut sources: Vec<(&Path, &str)> = args.files.iter().map(|f| (f.as_path(), "the sequence")).collect();
    sources.extend(args.mano.as_deref().map(|m| (m, "the MANO model")));
    let planned = [Output {
        flag: "--screenshot",
        path: output,
        extensions: &["png"],
    }];
    check_outputs(&planned, &sources)?;
    let inputs = args
        .files
        .iter()
        .map(|path| scene_inputs(path, &model))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let frames = inputs.iter().map(|i| i.sequence().num_frames()).max().unwrap_or(1);
    let frame = args.frame.unwrap_or(0);
    if frame >= frames {
        let which = match inputs.len() {
            1 => "the sequence has".to_string(),
            n => format!("the longest of the {n} sequences has"),
        };
        return Err(InputError(format!("--frame {frame}: {which} frames 0 to {}", frames - 1)).into());
    }
    // Pictures are made once: 4x multisampling even on a software rasterizer.
    let mut gpu = Headless::new(4)?;
    let options = ScreenshotOptions {
        frame,
        size: args.size,
        overlays,
    };
    let picture = cams_viewer::screenshot(&mut gpu, &inputs, &options)?;
    cams_io::write_atomic(output, &cams_viewer::encode_png(&picture)?)?;
    if global.json {
        let json = serde_json::json!({
            "output": output,
            "frame": frame,
            "size": args.size,
            "adapter": gpu.adapter_name(),
        });
        writeln!(out, "{json}")?;
    } else if !global.quiet {
        writeln!(
            out,
            "wrote {}: frame {frame}, {}x{}, rendered by {}",
            output.display(),
            args.size[0],
            args.size[1],
            gpu.adapter_name()
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

/// The overlays named on the command line (`none` clears them), or the default set.
fn overlays(names: Option<&[String]>) -> Overlays {
    let Some(names) = names else {
        return Overlays::default();
    };
    let mut overlays = Overlays::NONE;
    for overlay in names.iter().filter_map(|n| Overlay::from_name(n)) {
        overlays.set(overlay, true);
    }
    overlays
}

/// A sequence file read and checked against the hand model.
fn scene_inputs(path: &Path, model: &cams_core::hand::HandModel) -> anyhow::Result<SceneInputs> {
    let sequence = cams_io::read_sequence_glb(path)?;
    Ok(SceneInputs::new(sequence, model).map_err(|e| InputError(format!("{}: {e}", path.display())))?)
}
