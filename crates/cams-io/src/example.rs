//! Writing a `goals.toml` people can read and edit: the category's default task.

use std::fmt::Write as _;

use cams_core::object::{ArticulatedObject, Category, DefaultGoal, JointKind};
use glam::DVec3;

/// What an example goals file describes.
pub struct ExampleGoals<'a> {
    /// The category.
    pub category: Category,
    /// The built-in instance's seed.
    pub seed: u64,
    /// The instance (for the hand's placement and, with meshes, the joints).
    pub object: &'a ArticulatedObject,
    /// Mesh file names per part, relative to the goals file; `None` writes a
    /// `generate = { seed }` object instead.
    pub mesh_files: Option<&'a [String]>,
    /// The initial wrist position, world, metres.
    pub wrist: DVec3,
}

/// Rounds to 0.1 mm / 0.001 degrees so the file reads cleanly.
fn round(v: f64, step: f64) -> f64 {
    let r = (v / step).round() * step;
    // Avoid printing -0.
    if r == 0.0 { 0.0 } else { (r * 1e9).round() / 1e9 }
}

fn vec3(v: DVec3) -> String {
    format!(
        "[{:?}, {:?}, {:?}]",
        round(v.x, 1e-4),
        round(v.y, 1e-4),
        round(v.z, 1e-4)
    )
}

/// The text of a goals file for the category's default task.
pub fn example_goals_toml(ex: &ExampleGoals<'_>) -> String {
    let info = ex.category.info();
    let mut t = String::new();
    let _ = writeln!(t, "# cams goals: {} ({}).", info.task, info.name);
    let _ = writeln!(
        t,
        "# Units: metres and seconds; angles in degrees where a key ends in _deg."
    );
    let _ = writeln!(t, "# Canonical axes: {}.", info.axes);
    let _ = writeln!(t, "category = \"{}\"", info.name);
    let _ = writeln!(t, "fps = 30\n");
    let _ = writeln!(t, "[object]");
    match ex.mesh_files {
        None => {
            let _ = writeln!(
                t,
                "# A built-in instance (`size` = main dimension in metres may be added)."
            );
            let _ = writeln!(t, "# To use your own meshes, list [[object.part]] entries instead.");
            let _ = writeln!(t, "generate = {{ seed = {} }}", ex.seed);
        }
        Some(files) => {
            let _ = writeln!(t, "# Your own meshes, in the category's canonical axes, metres.");
            for (part, file) in ex.object.parts.iter().zip(files) {
                let _ = writeln!(t, "\n[[object.part]]\nname = \"{}\"\nmesh = \"{file}\"", part.name);
            }
            for j in &ex.object.joints {
                let _ = writeln!(
                    t,
                    "\n[[object.joint]]\nname = \"{}\"\nparent = \"{}\"\nchild = \"{}\"",
                    j.name, ex.object.parts[j.parent].name, ex.object.parts[j.child].name
                );
                match &j.kind {
                    JointKind::Revolute { axis, pivot, limits } => {
                        let _ = writeln!(
                            t,
                            "kind = \"revolute\"\naxis = {}\npivot = {}",
                            vec3(*axis),
                            vec3(*pivot)
                        );
                        let _ = writeln!(
                            t,
                            "limits_deg = [{:?}, {:?}]",
                            round(limits[0].to_degrees(), 1e-3),
                            round(limits[1].to_degrees(), 1e-3)
                        );
                    }
                    JointKind::Prismatic { axis, limits } => {
                        let _ = writeln!(
                            t,
                            "kind = \"prismatic\"\naxis = {}\nlimits_m = [{:?}, {:?}]",
                            vec3(*axis),
                            limits[0],
                            limits[1]
                        );
                    }
                    JointKind::Fixed => {
                        let _ = writeln!(t, "kind = \"fixed\"");
                    }
                }
            }
        }
    }
    let _ = writeln!(t, "\n[hand]");
    let _ = writeln!(
        t,
        "# The hand at frame 0: a named finger pose (flat, relaxed, fist, pinch), the wrist"
    );
    let _ = writeln!(
        t,
        "# position and the global orientation (here: fingers toward -z, palm down)."
    );
    let _ = writeln!(t, "# Or give MANO's `pose = [48 numbers]` with `wrist`.");
    let _ = writeln!(t, "preset = \"relaxed\"\nwrist = {}", vec3(ex.wrist));
    let _ = writeln!(t, "rotation = {{ axis = [0, -1, 0], angle_deg = 90 }}");
    let mut root_position = DVec3::ZERO;
    for stage in info.stages {
        let _ = writeln!(t, "\n[[stage]]\n# {}", stage.description);
        let _ = writeln!(
            t,
            "name = \"{}\"\nduration_secs = {:?}",
            stage.name, stage.default_duration_secs
        );
        match stage.default_goal {
            DefaultGoal::Stay => {}
            DefaultGoal::Joint(value) => {
                let part = &ex.object.parts[info.moving_part.unwrap_or(1)].name;
                let _ = writeln!(
                    t,
                    "[stage.goal.{part}]\nangle_deg = {:?}",
                    round(value.to_degrees(), 1e-3)
                );
            }
            DefaultGoal::MoveRoot(offset) => {
                root_position += DVec3::from_array(offset);
                let _ = writeln!(
                    t,
                    "[stage.goal.{}]\nposition = {}",
                    ex.object.parts[0].name,
                    vec3(root_position)
                );
            }
        }
    }
    t
}
