//! Named hand poses: starting points for people and optimizers.

use std::f64::consts::PI;

use glam::DVec3;

use super::anatomy::{AnatomicalPose, NUM_DOFS};

/// A named pose of the fingers.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Preset {
    /// All zeros: MANO's flat hand.
    Flat,
    /// Fingers slightly curled, as a hand hangs at rest.
    Relaxed,
    /// A closed fist with the thumb over the fingers.
    Fist,
    /// Thumb tip against index tip; the other fingers relaxed.
    Pinch,
}

impl Preset {
    /// Every preset.
    pub const ALL: [Preset; 4] = [Preset::Flat, Preset::Relaxed, Preset::Fist, Preset::Pinch];

    /// Lower-case name (`flat`, `relaxed`, `fist`, `pinch`).
    pub fn name(self) -> &'static str {
        match self {
            Preset::Flat => "flat",
            Preset::Relaxed => "relaxed",
            Preset::Fist => "fist",
            Preset::Pinch => "pinch",
        }
    }

    /// The preset of a name.
    pub fn from_name(name: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The finger degrees of freedom (in [`super::DOFS`] order, radians), within the limits.
    pub fn dofs(self) -> [f64; NUM_DOFS] {
        // Per long finger (spread, MCP, PIP, DIP), then the thumb (CMC spread, CMC bend,
        // MCP, IP); values in units of pi. Long fingers are in DOFS order: index,
        // middle, little, ring.
        let (finger, little, thumb): ([f64; 4], [f64; 4], [f64; 4]) = match self {
            Preset::Flat => ([0.0; 4], [0.0; 4], [0.0; 4]),
            Preset::Relaxed => ([0.0, 0.08, 0.12, 0.06], [0.0, 0.1, 0.14, 0.08], [0.05, 0.0, 0.05, 0.08]),
            Preset::Fist => ([0.0, 0.45, 0.5, 0.32], [0.0, 0.45, 0.5, 0.32], [-0.05, 0.2, 0.17, 0.1]),
            Preset::Pinch => ([0.0, 0.12, 0.18, 0.1], [0.0, 0.14, 0.2, 0.12], [0.125, 0.1, 0.25, 0.25]),
        };
        let mut out = [0.0; NUM_DOFS];
        for long in 0..4 {
            let values = if long == 2 { little } else { finger };
            out[4 * long..4 * long + 4].copy_from_slice(&values);
        }
        if self == Preset::Pinch {
            // The index meets the thumb.
            out[1..4].copy_from_slice(&[0.3, 0.3, 0.25]);
        }
        out[16..].copy_from_slice(&thumb);
        out.map(|v| v * PI)
    }

    /// The preset as an anatomical pose with the given global orientation and wrist.
    pub fn pose(self, global_orient: DVec3, wrist: DVec3) -> AnatomicalPose {
        AnatomicalPose {
            global_orient,
            wrist,
            dofs: self.dofs(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_anatomical_and_named_uniquely() {
        for p in Preset::ALL {
            assert!(p.pose(DVec3::ZERO, DVec3::ZERO).within_limits(1e-12), "{}", p.name());
            assert_eq!(Preset::from_name(p.name()), Some(p));
        }
    }
}
