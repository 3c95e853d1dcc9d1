//! `cams hand`: write a posed hand as a glTF mesh.

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

use anyhow::Context;
use cams_core::hand::{Hand, HandKind, HandParams, Preset};
use cams_core::mesh::vertex_normals;
use cams_io::{GlbWriter, HAND_COLOR, MeshData};

use glam::DVec3;

use super::shared::{Output, check_outputs, load_hand_model};
use crate::cli::{GlobalArgs, HandArgs};
use crate::exit::InputError;

pub fn run(global: &GlobalArgs, args: &HandArgs) -> anyhow::Result<ExitCode> {
    let mut inputs: Vec<(&Path, &str)> = Vec::new();
    inputs.extend(args.mano.as_deref().map(|m| (m, "the MANO model")));
    inputs.extend(args.pose.as_deref().map(|p| (p, "the pose file")));
    let mut outputs = vec![Output::glb(&args.output)];
    outputs.extend(args.save_npz.as_deref().map(|path| Output {
        flag: "--save-npz",
        path,
        extensions: &["npz"],
    }));
    check_outputs(&outputs, &inputs)?;
    let model = load_hand_model(args.mano.as_deref())?;
    let hand: Hand = model.shaped(&args.betas).context("--betas")?;
    let params = match (&args.pose, &args.preset) {
        (Some(path), _) => cams_io::read_pose_file(path)?,
        (None, Some(name)) => {
            let preset = Preset::from_name(name).ok_or_else(|| InputError(format!("unknown preset `{name}`")))?;
            hand.anatomical_frames()
                .to_params(&preset.pose(DVec3::ZERO, DVec3::ZERO))
        }
        (None, None) => HandParams::default(),
    };
    let posed = hand.pose(&params);
    let vertices = posed.vertices();
    let normals = vertex_normals(&vertices, model.faces());
    let to_f32 = |v: &glam::DVec3| v.as_vec3().to_array();
    let positions: Vec<[f32; 3]> = vertices.iter().map(to_f32).collect();
    let normals: Vec<[f32; 3]> = normals.iter().map(to_f32).collect();
    let mut glb = GlbWriter::new();
    glb.add_mesh(&MeshData {
        name: "hand",
        positions: &positions,
        normals: &normals,
        triangles: model.faces(),
        color: HAND_COLOR,
    });
    let bytes = glb.finish().map_err(anyhow::Error::msg).context("encoding the glTF")?;
    cams_io::write_atomic(&args.output, &bytes)?;
    if let Some(path) = &args.save_npz {
        cams_io::write_mano_npz(path, &model.to_mano())?;
    }

    let kind = match model.kind() {
        HandKind::Open => "open",
        HandKind::Mano => "mano",
    };
    let mut out = std::io::stdout().lock();
    if global.json {
        let keypoints: Vec<[f64; 3]> = posed.keypoints().iter().map(|k| k.to_array()).collect();
        let summary = serde_json::json!({
            "output": args.output,
            "model": kind,
            "vertices": model.num_vertices(),
            "triangles": model.faces().len(),
            "keypoints": keypoints,
        });
        writeln!(out, "{summary}")?;
    } else if !global.quiet {
        writeln!(
            out,
            "wrote {}: {kind} hand, {} vertices, {} triangles",
            args.output.display(),
            model.num_vertices(),
            model.faces().len()
        )?;
    }
    Ok(ExitCode::SUCCESS)
}
