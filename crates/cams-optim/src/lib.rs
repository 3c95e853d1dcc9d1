//! `cams-optim`: the CAMS synthesizer (paper 4.3). Given an object motion and a
//! [`CamsPlan`](cams_core::plan::CamsPlan), it produces the hand on every frame:
//!
//! 1. **Contact matching** ([`ContactPatch`]): each predicted contact becomes the connected
//!    surface patch whose normals lie within 45 degrees of the predicted normal, nearest
//!    the predicted point.
//! 2. **Stage 1** ([`fit_plan`]): fingertips and finger directions to the plan's
//!    embeddings where the plan says a finger is near a part, with pose and wrist
//!    smoothness; frame 0 fixed to the initial hand; finger DOFs within their limits.
//! 3. **Stage 2** ([`contact_stage`]): in-contact fingers' distal vertices onto their
//!    patches, penetrating vertices out to the surface, the wrist near stage 1, velocity
//!    and acceleration smoothness, in rounds of rising smoothing with targets recomputed,
//!    then a light one that re-seats the fingers.
//!
//! Both stages are nonlinear least squares over the anatomical coordinates of every frame
//! (26 numbers). [`Method::LevenbergMarquardt`] solves them with analytic Jacobians on the
//! block-banded normal equations ([`BlockBanded`]), in time linear in the frame count;
//! [`Method::ReferenceAdam`] runs the reference implementation's Adam schedule over the
//! very same residuals, for comparison.
//!
//! [`extract_plan`] goes the other way: the plan of a recorded or generated motion.

mod banded;
mod contact;
mod objective;
mod solver;
mod synth;
mod terms;
mod vars;

pub use banded::{BandedCholesky, Block, BlockBanded, NotPositiveDefinite, SymBlock};
/// The BVH qualities of [`PartSurface::with_quality`].
pub use cams_geom::BuildQuality;
pub use contact::{
    ContactPatch, ExtractSettings, HandRegions, PartSurface, PatchTrees, extract_plan, extract_plan_with,
};
pub use objective::{NormalSink, Objective, PosedFrame, Sink, Term, difference_terms, unit_direction};
pub use solver::{
    AdamSettings, LmSettings, LmWorkspace, SolveStats, adam, levenberg_marquardt, levenberg_marquardt_in,
};
pub use synth::{
    KEPT_WORKSPACE_FRAMES, MatchedContacts, Method, Reporter, Scene, Silent, StageReport, SynthError, SynthInput,
    SynthSettings, Synthesis, contact_stage, fit_plan, synthesize, synthesize_in,
};
pub use terms::{FingerTarget, PlaneKind, PlaneTarget, Stage1, Stage1Weights, Stage2, Stage2Weights};
pub use vars::{
    FIRST_DOF, NUM_VARS, Vars, WRIST, clamp_to_limits, params_from_vars, pose_from_vars, vars_from_params,
    vars_from_pose,
};
