//! `cams-viewer`: look at hand-object manipulation sequences, in a window or headless.
//!
//! The crate keeps data, state and UI apart:
//!
//! - [`SceneInputs`] is the data: one opened sequence with its shaped hand and a BVH per
//!   part (for contact and penetration colours).
//! - [`scene()`] is a pure function of (inputs, frame, [`Overlays`]) to a [`Scene`]:
//!   world-space meshes and lines. Unit tests check it without a GPU.
//! - [`ViewState`] is the state (file, frame, playback, overlays, camera); it changes
//!   only through [`ViewState::apply`] of a [`ViewCommand`], which the window's `*_ui`
//!   functions emit.
//! - [`Renderer`] draws scenes with wgpu: into the window's pass through egui's paint
//!   callback, or into a [`RenderTarget`] that [`Headless`] reads back for a
//!   screenshot, so both paths share it.
//!
//! ```no_run
//! use cams_core::hand::HandModel;
//! use cams_viewer::{Headless, Overlays, SceneInputs, ScreenshotOptions, screenshot};
//!
//! let sequence = cams_io::read_sequence_glb("result.glb".as_ref())?;
//! let inputs = SceneInputs::new(sequence, &HandModel::open())?;
//! let mut gpu = Headless::new(4)?;
//! let options = ScreenshotOptions { frame: 10, size: [1280, 720], overlays: Overlays::default() };
//! let picture = screenshot(&mut gpu, &[inputs], &options)?;
//! std::fs::write("out.png", cams_viewer::encode_png(&picture)?)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod app;
mod camera;
mod headless;
mod render;
mod scene;
mod state;

pub use app::{WindowOptions, run_window};
pub use camera::Camera;
pub use headless::{Headless, ScreenshotOptions, encode_png, screenshot, side_by_side};
pub use image::RgbaImage;
pub use render::{BACKGROUND, COLOR_FORMAT, DEPTH_FORMAT, PassFormat, RenderTarget, Renderer, View};
pub use scene::{
    CONTACT_DISTANCE_M, FrameSeries, Layer, MeshKind, Overlay, Overlays, PENETRATION_DEPTH_M, PlanContact, Scene,
    SceneInputs, SceneLine, SceneMesh, SceneVertex, VertexContact, colors, contact_color, scene,
};
pub use state::{Layout, SPEED_RANGE, Timeline, ViewCommand, ViewState};

/// What can go wrong in the viewer.
#[derive(Debug, thiserror::Error)]
pub enum ViewerError {
    /// The user's input does not fit (a hand model, a frame number, a plan).
    #[error("{0}")]
    Input(String),
    /// No graphics adapter, or the GPU failed.
    #[error("{0}")]
    Gpu(String),
    /// The window could not open or run.
    #[error("{0}")]
    Window(String),
    /// A PNG could not be encoded.
    #[error("encoding the PNG: {0}")]
    Png(String),
}

impl ViewerError {
    /// Whether the error is the user's input (the command line maps it to exit code 2).
    pub fn is_input_error(&self) -> bool {
        matches!(self, ViewerError::Input(_))
    }
}
