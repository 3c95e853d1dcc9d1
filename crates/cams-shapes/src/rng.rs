//! The crate's random source is the project's one: [`cams_core::rng::Rng`].

pub(crate) use cams_core::rng::Rng;
