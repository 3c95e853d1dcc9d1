//! The CAMS representation (paper 4.1): where each finger touches each part at every
//! stage transition, and how each finger sits relative to those contacts over time.
//!
//! A plan has, for `S` stages and `P` parts:
//!
//! - per transition (the end of each stage), part and finger a [`ContactTarget`] or none:
//!   the contact point and surface normal in the part's NPCS;
//! - per stage, part and normalized time in `[0, 1]`, per finger a [`FingerState`]: the
//!   finger's [`FingerEmbedding`] relative to the contact at the stage's start (the
//!   previous transition; none for the first stage) and at its end, and the contact and
//!   near flags as probabilities.
//!
//! Time is continuous: [`CamsPlan::sample`] interpolates between stored samples, so a plan
//! extracted at one frame rate (or predicted at 100 samples per stage) drives a sequence at
//! any other.

use glam::DVec3;

use crate::hand::{Finger, NUM_KEYPOINTS};
use crate::object::Npcs;

/// Numbers in one [`FingerEmbedding`].
pub const EMBEDDING_LEN: usize = 15;

/// Numbers in one contact target row: flag, NPCS point (3), NPCS normal (3).
pub const CONTACT_LEN: usize = 7;

/// Where a finger touches a part: the point and outward surface normal in the part's NPCS.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct ContactTarget {
    /// The contact point in NPCS (inside the unit cube for points on the part).
    pub npcs: DVec3,
    /// The outward unit surface normal in NPCS (see [`Npcs::npcs_from_part_normal`]).
    pub normal_npcs: DVec3,
}

impl ContactTarget {
    /// The contact from a part-frame point and unit normal.
    pub fn from_part(npcs: &Npcs, point_in_part: DVec3, normal_in_part: DVec3) -> Self {
        Self {
            npcs: npcs.npcs_from_part_point(point_in_part),
            normal_npcs: npcs.npcs_from_part_normal(normal_in_part),
        }
    }

    /// The contact point in the part's frame, metres.
    pub fn point_in_part(&self, npcs: &Npcs) -> DVec3 {
        npcs.part_from_npcs_point(self.npcs)
    }

    /// The unit normal in the part's frame.
    pub fn normal_in_part(&self, npcs: &Npcs) -> DVec3 {
        npcs.part_from_npcs_normal(self.normal_npcs)
    }

    /// The reference layout `[flag, x, y, z, nx, ny, nz]` of an optional contact.
    pub fn to_row(contact: Option<&ContactTarget>) -> [f64; CONTACT_LEN] {
        match contact {
            None => [0.0; CONTACT_LEN],
            Some(c) => [
                1.0,
                c.npcs.x,
                c.npcs.y,
                c.npcs.z,
                c.normal_npcs.x,
                c.normal_npcs.y,
                c.normal_npcs.z,
            ],
        }
    }

    /// The contact of a row (flag above 0.5), its normal renormalized.
    pub fn from_row(row: &[f64; CONTACT_LEN]) -> Option<ContactTarget> {
        (row[0] > 0.5).then(|| ContactTarget {
            npcs: DVec3::new(row[1], row[2], row[3]),
            normal_npcs: DVec3::new(row[4], row[5], row[6]).normalize_or(DVec3::Y),
        })
    }
}

/// A finger's pose relative to a contact point, in the part's frame (paper 4.1.2): the
/// tip's offset from the contact, metres, and the unit directions from the tip to the
/// finger's three joints (distal first) and to the wrist.
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FingerEmbedding {
    /// Tip minus contact point, part frame, metres.
    pub tip_offset: DVec3,
    /// Unit directions tip -> DIP, tip -> PIP, tip -> MCP, tip -> wrist, part frame.
    pub directions: [DVec3; 4],
}

impl Default for FingerEmbedding {
    fn default() -> Self {
        Self {
            tip_offset: DVec3::ZERO,
            directions: [DVec3::ZERO; 4],
        }
    }
}

/// The tip and the points its directions aim at: `[tip, DIP, PIP, MCP, wrist]` keypoints of
/// a finger (for the thumb IP, MCP and CMC stand for DIP, PIP and MCP).
pub fn embedding_keypoints(finger: Finger) -> [usize; 5] {
    let [mcp, pip, dip, tip] = finger.keypoints();
    [tip, dip, pip, mcp, 0]
}

impl FingerEmbedding {
    /// The embedding of `finger` given the 21 keypoints already in the part's frame.
    pub fn from_keypoints(finger: Finger, keypoints_in_part: &[DVec3; NUM_KEYPOINTS], contact_in_part: DVec3) -> Self {
        let ids = embedding_keypoints(finger);
        let tip = keypoints_in_part[ids[0]];
        Self {
            tip_offset: tip - contact_in_part,
            directions: std::array::from_fn(|k| (keypoints_in_part[ids[k + 1]] - tip).normalize_or_zero()),
        }
    }

    /// The 15 numbers: tip offset, then the four directions.
    pub fn to_array(&self) -> [f64; EMBEDDING_LEN] {
        let mut out = [0.0; EMBEDDING_LEN];
        out[..3].copy_from_slice(&self.tip_offset.to_array());
        for (k, d) in self.directions.iter().enumerate() {
            out[3 + 3 * k..6 + 3 * k].copy_from_slice(&d.to_array());
        }
        out
    }

    /// The embedding of 15 numbers; directions are renormalized (a network's output is
    /// only nearly unit).
    pub fn from_array(values: &[f64; EMBEDDING_LEN]) -> Self {
        let v = |i: usize| DVec3::new(values[i], values[i + 1], values[i + 2]);
        Self {
            tip_offset: v(0),
            directions: std::array::from_fn(|k| v(3 + 3 * k).normalize_or_zero()),
        }
    }

    fn lerp(&self, other: &Self, s: f64) -> Self {
        Self {
            tip_offset: self.tip_offset.lerp(other.tip_offset, s),
            directions: std::array::from_fn(|k| self.directions[k].lerp(other.directions[k], s).normalize_or_zero()),
        }
    }
}

/// One finger relative to one part at one instant.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct FingerState {
    /// Relative to the contact at the stage's start (meaningful where that contact exists).
    pub start: FingerEmbedding,
    /// Relative to the contact at the stage's end (meaningful where that contact exists).
    pub end: FingerEmbedding,
    /// Probability that the finger touches the part (its segments within 1 cm).
    pub contact: f64,
    /// Probability that the finger is near the part (within 10 cm).
    pub near: f64,
}

impl FingerState {
    fn lerp(&self, other: &Self, s: f64) -> Self {
        Self {
            start: self.start.lerp(&other.start, s),
            end: self.end.lerp(&other.end, s),
            contact: self.contact + (other.contact - self.contact) * s,
            near: self.near + (other.near - self.near) * s,
        }
    }
}

/// One stage's finger states over normalized time.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct StagePlan {
    /// Sample times in `[0, 1]`, increasing.
    pub times: Vec<f64>,
    /// Per sample, per part, per finger ([`Finger`] order).
    pub states: Vec<Vec<[FingerState; 5]>>,
}

/// A plan that does not fit what it is used with.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PlanError(pub String);

impl std::fmt::Display for PlanError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for PlanError {}

/// The CAMS plan of one manipulation: contact targets per transition and finger states
/// per stage, for every part.
#[derive(Clone, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
pub struct CamsPlan {
    /// Number of object parts.
    pub num_parts: usize,
    /// Per transition (the end of stage `s`), per part, per finger.
    pub contacts: Vec<Vec<[Option<ContactTarget>; 5]>>,
    /// Per stage.
    pub stages: Vec<StagePlan>,
}

impl CamsPlan {
    /// Number of stages.
    pub fn num_stages(&self) -> usize {
        self.stages.len()
    }

    /// Checks the shape: one transition per stage, every part present everywhere, sample
    /// times increasing within `[0, 1]`, all numbers finite.
    pub fn check(&self, num_stages: usize, num_parts: usize) -> Result<(), PlanError> {
        let fail = |m: String| Err(PlanError(m));
        if self.num_parts != num_parts {
            return fail(format!(
                "the plan is for {} parts, the object has {num_parts}",
                self.num_parts
            ));
        }
        if self.stages.len() != num_stages || self.contacts.len() != num_stages {
            return fail(format!(
                "the plan has {} stages and {} transitions, the task has {num_stages} stages",
                self.stages.len(),
                self.contacts.len()
            ));
        }
        for (t, parts) in self.contacts.iter().enumerate() {
            if parts.len() != num_parts {
                return fail(format!("transition {t} has contacts for {} parts", parts.len()));
            }
            let finite = parts
                .iter()
                .flatten()
                .flatten()
                .all(|c| c.npcs.is_finite() && c.normal_npcs.is_finite());
            if !finite {
                return fail(format!("transition {t} has a non-finite contact"));
            }
        }
        for (s, stage) in self.stages.iter().enumerate() {
            if stage.times.is_empty() || stage.times.len() != stage.states.len() {
                return fail(format!(
                    "stage {s} has {} times and {} samples",
                    stage.times.len(),
                    stage.states.len()
                ));
            }
            if stage.times.windows(2).any(|w| w[1] <= w[0]) || stage.times.iter().any(|t| !(0.0..=1.0).contains(t)) {
                return fail(format!("stage {s}'s sample times are not increasing within [0, 1]"));
            }
            for sample in &stage.states {
                if sample.len() != num_parts {
                    return fail(format!("stage {s} has a sample for {} parts", sample.len()));
                }
                let finite = sample.iter().flatten().all(|f| {
                    f.start
                        .to_array()
                        .iter()
                        .chain(&f.end.to_array())
                        .all(|x| x.is_finite())
                        && f.contact.is_finite()
                        && f.near.is_finite()
                });
                if !finite {
                    return fail(format!("stage {s} has a non-finite finger state"));
                }
            }
        }
        Ok(())
    }

    /// The contacts at the start and at the end of `stage` (the start of stage 0 has none).
    ///
    /// # Panics
    /// If `stage` or `part` is not one of the plan's.
    pub fn stage_contacts(
        &self,
        stage: usize,
        part: usize,
    ) -> ([Option<ContactTarget>; 5], [Option<ContactTarget>; 5]) {
        let start = if stage == 0 {
            [None; 5]
        } else {
            self.contacts[stage - 1][part]
        };
        (start, self.contacts[stage][part])
    }

    /// Every part's finger states in `stage` at normalized time `t` (clamped to `[0, 1]`),
    /// linearly interpolated between the stored samples.
    ///
    /// # Panics
    /// If `stage` is not one of the plan's, or it has no samples ([`Self::check`] refuses
    /// such plans).
    pub fn sample(&self, stage: usize, t: f64) -> Vec<[FingerState; 5]> {
        let plan = &self.stages[stage];
        let t = t.clamp(0.0, 1.0);
        let after = plan.times.partition_point(|x| *x < t);
        if after == 0 {
            return plan.states[0].clone();
        }
        if after == plan.times.len() {
            return plan.states[after - 1].clone();
        }
        let (t0, t1) = (plan.times[after - 1], plan.times[after]);
        let s = (t - t0) / (t1 - t0);
        plan.states[after - 1]
            .iter()
            .zip(&plan.states[after])
            .map(|(a, b)| std::array::from_fn(|f| a[f].lerp(&b[f], s)))
            .collect()
    }

    /// Which fingers touch any part at a transition.
    ///
    /// # Panics
    /// If `transition` is not one of the plan's.
    pub fn contact_fingers(&self, transition: usize) -> [bool; 5] {
        std::array::from_fn(|f| self.contacts[transition].iter().any(|p| p[f].is_some()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(v: f64) -> FingerState {
        FingerState {
            start: FingerEmbedding {
                tip_offset: DVec3::splat(v),
                directions: [DVec3::X; 4],
            },
            end: FingerEmbedding::default(),
            contact: v,
            near: 1.0,
        }
    }

    fn plan() -> CamsPlan {
        CamsPlan {
            num_parts: 1,
            contacts: vec![vec![[None; 5]]],
            stages: vec![StagePlan {
                times: vec![0.0, 0.5, 1.0],
                states: vec![vec![[state(0.0); 5]], vec![[state(1.0); 5]], vec![[state(0.0); 5]]],
            }],
        }
    }

    #[test]
    fn sampling_interpolates_and_clamps() {
        let p = plan();
        assert!(p.check(1, 1).is_ok());
        assert_eq!(p.sample(0, 0.25)[0][2].contact, 0.5);
        assert_eq!(p.sample(0, 0.5)[0][2].contact, 1.0);
        assert_eq!(p.sample(0, -3.0)[0][0].contact, 0.0);
        assert_eq!(p.sample(0, 0.75)[0][0].start.tip_offset, DVec3::splat(0.5));
        assert_eq!(p.sample(0, 0.75)[0][0].start.directions[1], DVec3::X);
    }

    #[test]
    fn check_finds_wrong_shapes() {
        let mut p = plan();
        assert!(p.check(2, 1).is_err());
        assert!(p.check(1, 2).is_err());
        p.stages[0].times[1] = 0.0;
        assert!(p.check(1, 1).unwrap_err().0.contains("increasing"));
    }

    #[test]
    fn rows_and_arrays_round_trip() {
        let npcs = Npcs {
            min: DVec3::new(-0.1, 0.0, -0.2),
            extent: DVec3::new(0.2, 0.01, 0.3),
        };
        let c = ContactTarget::from_part(&npcs, DVec3::new(0.05, 0.01, 0.0), DVec3::Y);
        assert!((c.point_in_part(&npcs) - DVec3::new(0.05, 0.01, 0.0)).length() < 1e-12);
        assert!((c.normal_in_part(&npcs) - DVec3::Y).length() < 1e-12);
        let back = ContactTarget::from_row(&ContactTarget::to_row(Some(&c))).unwrap();
        assert!((back.npcs - c.npcs).length() < 1e-12);
        assert_eq!(ContactTarget::from_row(&ContactTarget::to_row(None)), None);
        let e = FingerEmbedding {
            tip_offset: DVec3::new(0.01, 0.02, 0.03),
            directions: [DVec3::X, DVec3::Y, DVec3::Z, DVec3::NEG_X],
        };
        assert_eq!(FingerEmbedding::from_array(&e.to_array()), e);
    }

    #[test]
    fn embedding_points_from_the_tip() {
        let mut kp = [DVec3::ZERO; NUM_KEYPOINTS];
        for (i, p) in kp.iter_mut().enumerate() {
            *p = DVec3::new(i as f64, 0.0, 0.0);
        }
        let e = FingerEmbedding::from_keypoints(Finger::Index, &kp, DVec3::new(7.0, 1.0, 0.0));
        assert_eq!(e.tip_offset, DVec3::new(1.0, -1.0, 0.0));
        assert!(e.directions.iter().all(|d| *d == DVec3::NEG_X));
    }
}
