//! `cams-io`: everything that crosses a file boundary in cams.
//!
//! - [`read_pose_file`]: a hand pose as JSON (`pose`: 48 numbers, `wrist`: 3).
//! - [`read_mano_npz`] / [`write_mano_npz`]: MANO models in the `.npz` layout (`v_template`,
//!   `shapedirs`, `posedirs`, `J_regressor`, `weights`, `f`, `kintree_table`, optional
//!   `hands_mean`, `hands_components`).
//! - [`read_goals`]: `goals.toml` parsed into [`GoalsFile`] and validated once into
//!   [`cams_core::request::SynthRequest`].
//! - [`read_mesh`] / [`write_obj`]: triangle meshes from OBJ, glTF and GLB; OBJ out.
//! - [`write_sequence_glb`] / [`read_sequence_glb`]: manipulation sequences as animated,
//!   skinned glTF that reads back bit for bit; [`write_params`]: MANO parameters as
//!   `.npz` / `.json`.
//! - [`GlbWriter`]: plain binary glTF 2.0 meshes (the posed hand).
//! - [`dataset`]: demonstrations as training data, one `.npz` each
//!   ([`dataset::write_demo`] / [`dataset::read_demo`]).
//! - [`read_recorded`]: a recorded demonstration (params.npz, OBJ parts, meta.toml) to
//!   import into a dataset.
//! - [`write_atomic`]: every output is written to a temporary file and renamed into place,
//!   so a reader never sees half a file and a failed run leaves the old one intact.
//!
//! Errors are [`Error`]; [`Error::is_input_error`] tells a user's bad file from a failure
//! of the machine.

mod atomic;
pub mod dataset;
mod error;
mod example;
mod glb;
mod goals;
mod json;
mod mano_npz;
mod mesh_file;
mod pose;
mod recorded;
mod sequence;

pub use atomic::write_atomic;
pub use error::{Error, is_users_io_error};
pub use example::{ExampleGoals, example_goals_toml};
pub use glb::{GlbWriter, MeshData, Rgba};
pub use goals::{
    DEFAULT_FPS, GenerateSpec, GoalsContext, GoalsErrorKind, GoalsFile, HandSpec, JointSpec, Numbers, ObjectGenerator,
    ObjectSpec, PartGoalSpec, PartSpec, RotationSpec, StageSpec, parse_goals, read_goals,
};
pub use json::read_json;
pub use mano_npz::{read_mano_npz, write_mano_npz};
pub use mesh_file::{mesh_files, read_mesh, write_obj};
pub use pose::read_pose_file;
pub use recorded::{Recorded, read_recorded};
pub use sequence::{HAND_COLOR, parse_sequence_glb, read_sequence_glb, sequence_glb, write_params, write_sequence_glb};
