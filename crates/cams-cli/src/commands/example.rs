//! `cams example`: write a ready-to-run goals.toml (and optionally meshes).

use std::io::Write;
use std::process::ExitCode;

use cams_core::hand::{Hand, Preset};
use cams_core::object::{Category, Rigid};
use cams_core::request::default_initial_hand;
use cams_io::ExampleGoals;

use super::shared::{create_folder, generate};
use crate::cli::{ExampleArgs, GlobalArgs};
use crate::exit::InputError;

pub fn run(global: &GlobalArgs, args: &ExampleArgs) -> anyhow::Result<ExitCode> {
    let category = Category::from_name(&args.category)
        .ok_or_else(|| InputError(format!("unknown category `{}`", args.category)))?;
    let object = generate(category, args.seed, None).map_err(InputError)?;
    let goals_path = args.out.join("goals.toml");
    let mesh_files: Vec<String> = object.parts.iter().map(|p| format!("{}.obj", p.name)).collect();
    let mut written = vec![goals_path.clone()];
    if args.meshes {
        written.extend(mesh_files.iter().map(|f| args.out.join(f)));
    }
    if !args.force
        && let Some(existing) = written.iter().find(|p| p.exists())
    {
        return Err(InputError(format!("{} exists; pass --force to replace it", existing.display())).into());
    }
    create_folder("--out", &args.out)?;
    if args.meshes {
        for (part, file) in object.parts.iter().zip(&mesh_files) {
            let comment = format!(
                "cams {} `{}` (seed {}), metres, canonical axes: {}",
                category.name(),
                part.name,
                args.seed,
                category.info().axes
            );
            cams_io::write_obj(&args.out.join(file), &part.mesh, &comment)?;
        }
    }
    let hand = Hand::open();
    let start = object.rest_state(Rigid::IDENTITY);
    let wrist = default_initial_hand(&object, &start, hand.anatomical_frames(), Preset::Relaxed).wrist;
    let text = cams_io::example_goals_toml(&ExampleGoals {
        category,
        seed: args.seed,
        object: &object,
        mesh_files: args.meshes.then_some(mesh_files.as_slice()),
        wrist,
    });
    cams_io::write_atomic(&goals_path, text.as_bytes())?;
    let mut out = std::io::stdout().lock();
    if global.json {
        let files: Vec<String> = written.iter().map(|p| p.display().to_string()).collect();
        writeln!(
            out,
            "{}",
            serde_json::json!({ "category": category.name(), "seed": args.seed, "files": files })
        )?;
    } else if !global.quiet {
        for p in &written {
            writeln!(out, "wrote {}", p.display())?;
        }
    }
    Ok(ExitCode::SUCCESS)
}
