//! `cams-eval`: the CAMS paper's three metrics (section 5.2), as the reference
//! implementation computes them.
//!
//! - **Pen**: the percentage of hand vertices deeper than 5 mm inside any part, averaged
//!   over frames (plus the deepest penetration and the per-frame series).
//! - **Mov** (contact-movement consistency): on every frame but the first and last, is
//!   there a non-negative combination of friction-cone forces at the hand's contacts
//!   (vertices within 2 mm or inside), table supports, parts resting on each other (a
//!   closed lid on its base) and free hinge force pairs that
//!   produces each part's observed change of momentum and angular momentum under
//!   gravity? Solved by non-negative least squares ([`nnls`]); a frame passes when the
//!   residual, relative to the required wrench, is under 0.01. Each part's equations are
//!   divided by its mass (one unit per mesh vertex, as the reference), torques also by its
//!   radius of gyration, so rows are comparable.
//! - **Art** (articulation consistency): on frames where a joint moves, the largest torque
//!   about the hinge axis, in each part's direction of motion, of unit forces along the
//!   contact normals (and of gravity and the table), divided by the part's mean distance
//!   from the axis, must exceed 0.3 for both parts. Rigid objects score 1.

mod metrics;
mod nnls;

pub use metrics::{EvalConfig, Evaluator, FrameReport, Report, evaluate, evaluate_vertices};
pub use nnls::{Columns, NnlsSolution, nnls};
