//! `cams-core`: the data model of CAMS (category-level functional hand-object
//! manipulation synthesis), with no IO and no dependency but `glam`, so that it embeds in
//! a game engine or a robotics stack.
//!
//! - [`hand`]: the MANO-compatible hand: joint tree, parameters, anatomical coordinates
//!   and limits, forward kinematics, skinning and analytic Jacobians, the open hand's
//!   generated mesh, and real MANO models from their arrays.
//! - [`object`]: rigid and articulated objects (parts, joints), the five categories,
//!   NPCS canonicalization.
//! - [`plan`]: the CAMS representation: contact targets per stage transition and finger
//!   embeddings over time, per part.
//! - [`request`]: the validated synthesis request (object, goals, initial hand, trajectory).
//! - [`sequence`]: the result: a hand-object manipulation sequence, frame by frame.
//! - [`mesh`]: triangle meshes and their facts (topology, volume, normals, defects).
//! - [`so3`]: axis-angle rotations and their derivatives.
//! - [`rng`]: SplitMix64, the seeded random source of every crate.
//!
//! Units: metres, seconds and radians throughout.

// Every signature speaks glam; re-exported so that users need not match its version.
pub use glam;

pub mod hand;
pub mod mesh;
pub mod object;
pub mod plan;
pub mod request;
pub mod rng;
pub mod sequence;
pub mod so3;

/// The README's Rust examples, compiled and run as doctests so the README stays true.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
struct ReadmeDoctests;
