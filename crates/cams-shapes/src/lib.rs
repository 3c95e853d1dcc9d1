//! `cams-shapes`: seeded procedural instances of the five CAMS object categories
//! (laptop, bucket, scissors, pliers, kettle) as [`ArticulatedObject`]s.
//!
//! Every instance follows its category's canonical frame ([`CategoryInfo::axes`]):
//! metres, y up, lowest point on y = 0 at joint value 0, part meshes given in that frame
//! at joint value 0 (so each joint's `parent_from_child_rest` is the identity), joint
//! limits from [`CategoryInfo::joint_limits`]. Each part's mesh is a union of closed,
//! outward-facing shells (they may overlap, e.g. a kettle's spout enters its body).
//!
//! | category | parts | what varies with the seed |
//! |---|---|---|
//! | laptop | base (rounded slab, keys, touchpad, optional feet), lid | depth/width, thicknesses, corner and edge rounding, key grid |
//! | bucket | body (lathed cup with wall thickness, optional lip and ribs, two lugs), handle (wire bail, optional grip) | diameters, taper, wall, handle arc |
//! | scissors | lower, upper (blade, shank, finger loop, pivot boss; screw on the upper) | blade length and tip, loop sizes and style |
//! | pliers | lower, upper (round head, jaw, shank, grip) | long-nose or combination jaws, handle curve, grip width |
//! | kettle | kettle (lathed body with lid and knob, spout, handle) | body profile, lid, spout and handle |
//!
//! At joint value 0 the laptop is closed (lid 0.5 mm above the keys), scissors and
//! pliers are closed (halves 0.5 mm apart in y), and the bucket's handle lies folded
//! toward +z a few degrees below horizontal, so that it stands upright at joint value
//! pi/2 plus those degrees, inside the 0.55 pi limit.
//!
//! The same `(category, seed, overrides)` always gives the same object: the only random
//! source is a SplitMix64 stream seeded from the seed and the category (bit-identical
//! results also need the platform's `sin`/`cos` to agree, as they do on the usual
//! targets).
//!
//! ```
//! use cams_core::object::Category;
//! let laptop = cams_shapes::generate(Category::Laptop, 7, &cams_shapes::Overrides::default());
//! assert!(laptop.validate().is_ok());
//! let width = cams_shapes::size_of(Category::Laptop, &laptop);
//! let [lo, hi] = cams_shapes::size_range(Category::Laptop);
//! assert!(lo <= width && width <= hi);
//! ```
//!
//! [`CategoryInfo::axes`]: cams_core::object::CategoryInfo::axes
//! [`CategoryInfo::joint_limits`]: cams_core::object::CategoryInfo::joint_limits

use cams_core::mesh::TriMesh;
use cams_core::object::{ArticulatedObject, Category, Joint, JointKind, Part, Rigid};
use glam::DVec3;

mod bucket;
pub mod demo;
mod kettle;
mod laptop;
mod pliers;
pub mod primitives;
mod rng;
mod scissors;

use rng::Rng;

/// Choices that replace what the seed would draw.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Overrides {
    /// The category's main dimension, metres (see [`size_range`]). Values are clamped
    /// into `[size_range[0] / 2, size_range[1] * 2]`; a non-finite value is ignored.
    /// The instance is the seed's own design scaled to this size (thin features too,
    /// only the 0.5 mm clearances are kept), so its proportions still vary with the
    /// seed.
    pub size: Option<f64>,
}

/// The range, metres, the category's main dimension is drawn from: laptop width (x
/// extent), bucket body height (y extent), scissors and pliers length (x extent,
/// closed), kettle height (y extent). [`size_of`] measures it back.
pub fn size_range(category: Category) -> [f64; 2] {
    match category {
        Category::Laptop => [0.28, 0.38],
        Category::Bucket => [0.20, 0.35],
        Category::Scissors => [0.15, 0.25],
        Category::Pliers => [0.15, 0.25],
        Category::Kettle => [0.18, 0.28],
    }
}

/// The main dimension of an instance (see [`size_range`]), measured from its meshes at
/// joint value 0.
pub fn size_of(category: Category, object: &ArticulatedObject) -> f64 {
    let (lo, hi) = match category {
        Category::Bucket => object.parts[0].mesh.bounds(),
        _ => object
            .parts
            .iter()
            .map(|p| p.mesh.bounds())
            .reduce(|(a, b), (c, d)| (a.min(c), b.max(d)))
            .unwrap_or_default(),
    };
    match category {
        Category::Laptop | Category::Scissors | Category::Pliers => hi.x - lo.x,
        Category::Bucket | Category::Kettle => hi.y - lo.y,
    }
}

/// A seeded instance of `category`. Never panics; the same inputs give the same object.
pub fn generate(category: Category, seed: u64, overrides: &Overrides) -> ArticulatedObject {
    // Categories get unrelated streams for the same seed.
    let salt = 0xA076_1D64_78BD_642F_u64.wrapping_mul(category as u64 + 1);
    let mut rng = Rng::new(seed ^ salt);
    let [lo, hi] = size_range(category);
    // Drawn first and always, so that the rest of the stream does not depend on overrides.
    let drawn = rng.range(lo, hi);
    let size = match overrides.size {
        Some(s) if s.is_finite() => s.clamp(0.5 * lo, 2.0 * hi),
        _ => drawn,
    };
    let d = Design {
        rng,
        size,
        k: size / drawn,
    };
    match category {
        Category::Laptop => laptop::generate(d),
        Category::Bucket => bucket::generate(d),
        Category::Scissors => scissors::generate(d),
        Category::Pliers => pliers::generate(d),
        Category::Kettle => kettle::generate(d),
    }
}

/// What a category's generator starts from.
pub(crate) struct Design {
    /// The rest of the seed's stream.
    pub rng: Rng,
    /// The main dimension to build, metres.
    pub size: f64,
    /// `size` over the drawn size: every other drawn length is multiplied by it.
    pub k: f64,
}

impl Design {
    /// A length drawn from `[lo, hi)` metres (the natural range) and scaled by `k`.
    pub(crate) fn len(&mut self, lo: f64, hi: f64) -> f64 {
        self.rng.range(lo, hi) * self.k
    }
}

/// An object of `category` from its part meshes (in the category's part order) and, for
/// two-part categories, the joint's axis and pivot.
pub(crate) fn assemble(category: Category, meshes: Vec<TriMesh>, joint: Option<(DVec3, DVec3)>) -> ArticulatedObject {
    let info = category.info();
    let parts = info
        .parts
        .iter()
        .zip(meshes)
        .map(|(name, mesh)| Part {
            name: (*name).to_string(),
            mesh,
        })
        .collect();
    let joints = match (joint, info.joint_limits) {
        (Some((axis, pivot)), Some(limits)) => vec![Joint {
            name: match category {
                Category::Laptop => "hinge",
                Category::Bucket => "pivots",
                _ => "pivot",
            }
            .to_string(),
            parent: 0,
            child: 1,
            kind: JointKind::Revolute { axis, pivot, limits },
            parent_from_child_rest: Rigid::IDENTITY,
        }],
        _ => Vec::new(),
    };
    ArticulatedObject {
        category: Some(category),
        parts,
        joints,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::primitives::FAN_FALLBACKS;

    #[test]
    fn every_plan_outline_is_cut_by_ear_clipping() {
        for category in Category::ALL {
            let [lo, hi] = size_range(category);
            for seed in 0..300 {
                for size in [None, Some(0.5 * lo), Some(2.0 * hi)] {
                    generate(category, seed, &Overrides { size });
                    assert_eq!(
                        FAN_FALLBACKS.with(|c| c.get()),
                        0,
                        "{} seed {seed} size {size:?}",
                        category.name()
                    );
                }
            }
        }
    }
}
