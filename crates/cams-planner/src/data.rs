//! The planner's data in plain Rust (no burn types): what it is conditioned on, what it
//! learns to produce, and the way back from its numbers to a [`CamsPlan`].

use cams_core::hand::{HandParams, NUM_PARAMS};
use cams_core::object::{ArticulatedObject, ObjectState, Rigid, npcs_point_cloud};
use cams_core::plan::{CONTACT_LEN, CamsPlan, ContactTarget, EMBEDDING_LEN, FingerEmbedding, FingerState, StagePlan};
use cams_core::rng::Rng;
use cams_core::sequence::ride_with;

use crate::PlannerError;

/// Channels of one shape point: NPCS position (3), then NPCS unit normal (3).
pub const POINT_CHANNELS: usize = 6;

/// Numbers of the control input per part: the initial hand's 48 pose numbers with the
/// global rotation relative to the part, then the wrist position in the part frame.
pub const CONTROL_LEN: usize = NUM_PARAMS;

/// Numbers per finger, part and time of a stage: the embedding relative to the stage's
/// start contact (15), relative to its end contact (15), then the contact and near flags.
pub const STATE_LEN: usize = 2 * EMBEDDING_LEN + 2;

/// Time samples per stage in a training sample (the reference's ten). The motion encoder
/// reads exactly this many, in time order.
pub const TRAINING_TIMES_PER_STAGE: usize = 10;

/// Time samples per stage of a decoded plan (the reference's 100).
pub const DECODED_TIMES_PER_STAGE: usize = 100;

/// What the planner is conditioned on: each part's shape and the initial hand seen from
/// each part (paper 4.2).
#[derive(Clone, Debug, PartialEq)]
pub struct Condition {
    /// Per part, surface points in the part's NPCS with their NPCS normals.
    pub points: Vec<Vec<[f32; POINT_CHANNELS]>>,
    /// Per part, the initial hand in that part's frame at frame 0 (see [`CONTROL_LEN`]).
    pub control: Vec<[f32; CONTROL_LEN]>,
}

impl Condition {
    /// The condition of a task: `points_per_part` points sampled uniformly by area on each
    /// part's surface (deterministic in `seed`), and `initial_hand` re-expressed in each
    /// part's frame at `state_at_start` (the object's state at frame 0).
    pub fn new(
        object: &ArticulatedObject,
        state_at_start: &ObjectState,
        initial_hand: &HandParams,
        points_per_part: usize,
        seed: u64,
    ) -> Self {
        let points = object
            .parts
            .iter()
            .enumerate()
            .map(|(k, part)| {
                npcs_point_cloud(&part.mesh, points_per_part, seed.wrapping_add(k as u64))
                    .into_iter()
                    .map(|p| p.map(|v| v as f32))
                    .collect()
            })
            .collect();
        let control = object
            .part_poses(state_at_start)
            .iter()
            .map(|world_from_part| {
                // The hand riding from the part's pose to the identity is the hand in the part frame.
                let in_part = ride_with(initial_hand, &world_from_part.inverse(), &Rigid::IDENTITY);
                in_part.to_array().map(|v| v as f32)
            })
            .collect();
        Self { points, control }
    }

    /// Number of parts.
    pub fn num_parts(&self) -> usize {
        self.control.len()
    }

    /// Shape points per part (that of part 0; [`Condition::check`] makes them equal).
    pub fn points_per_part(&self) -> usize {
        self.points.first().map_or(0, Vec::len)
    }

    /// Checks that there are `num_parts` parts, each with the same non-zero number of
    /// points, and that every number is finite.
    pub fn check(&self, num_parts: usize) -> Result<(), PlannerError> {
        shape("condition parts", num_parts, self.num_parts())?;
        shape("point sets", num_parts, self.points.len())?;
        let n = self.points_per_part();
        if n == 0 {
            return Err(PlannerError::Data("part 0 has no shape points".into()));
        }
        for (p, points) in self.points.iter().enumerate() {
            shape(&format!("points of part {p}"), n, points.len())?;
        }
        let finite = self.points.iter().flatten().flatten().all(|v| v.is_finite())
            && self.control.iter().flatten().all(|v| v.is_finite());
        if !finite {
            return Err(PlannerError::Data("the condition has a non-finite number".into()));
        }
        Ok(())
    }
}

/// One stage's training targets at sampled times.
#[derive(Clone, Debug, PartialEq)]
pub struct StageTargets {
    /// Normalized times in `[0, 1]`, increasing ([`TRAINING_TIMES_PER_STAGE`] of them).
    pub times: Vec<f32>,
    /// Per time, per part, per finger: [`STATE_LEN`] numbers.
    pub states: Vec<Vec<[[f32; STATE_LEN]; 5]>>,
}

/// One training example: a condition and the plan the network should produce for it.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainingSample {
    /// What the plan is conditioned on.
    pub condition: Condition,
    /// Per transition, part and finger: the contact row `[flag, NPCS point, NPCS normal]`.
    pub contacts: Vec<Vec<[[f32; CONTACT_LEN]; 5]>>,
    /// Per stage.
    pub stages: Vec<StageTargets>,
}

impl TrainingSample {
    /// The sample of a plan: its condition (see [`Condition::new`]), its contact rows, and
    /// per stage [`TRAINING_TIMES_PER_STAGE`] times, one drawn uniformly in each of as many
    /// equal slices of `[0, 1]`, with the plan's finger states there. Deterministic in
    /// `seed`; different seeds give different points and times (augmentation).
    pub fn from_plan(
        object: &ArticulatedObject,
        state_at_start: &ObjectState,
        initial_hand: &HandParams,
        plan: &CamsPlan,
        points_per_part: usize,
        seed: u64,
    ) -> Result<Self, PlannerError> {
        plan.check(plan.num_stages(), object.parts.len())
            .map_err(|e| PlannerError::Data(format!("plan: {e}")))?;
        let condition = Condition::new(object, state_at_start, initial_hand, points_per_part, seed);
        let contacts = plan
            .contacts
            .iter()
            .map(|parts| {
                parts
                    .iter()
                    .map(|fingers| {
                        fingers
                            .each_ref()
                            .map(|c| ContactTarget::to_row(c.as_ref()).map(|v| v as f32))
                    })
                    .collect()
            })
            .collect();
        // Its own stream, so the times do not shift when the point count changes.
        let mut rng = Rng::new(seed ^ 0x7131_E500_0000_0000);
        let n = TRAINING_TIMES_PER_STAGE;
        let stages = (0..plan.num_stages())
            .map(|s| {
                let times: Vec<f64> = (0..n).map(|i| (i as f64 + rng.unit()) / n as f64).collect();
                StageTargets {
                    states: times
                        .iter()
                        .map(|t| plan.sample(s, *t).iter().map(state_row).collect())
                        .collect(),
                    times: times.iter().map(|t| *t as f32).collect(),
                }
            })
            .collect();
        Ok(Self {
            condition,
            contacts,
            stages,
        })
    }

    /// Number of stages.
    pub fn num_stages(&self) -> usize {
        self.stages.len()
    }

    /// Checks the sample against a planner's part and stage counts.
    pub fn check(&self, num_stages: usize, num_parts: usize) -> Result<(), PlannerError> {
        self.condition.check(num_parts)?;
        shape("contact transitions", num_stages, self.contacts.len())?;
        shape("stages", num_stages, self.stages.len())?;
        for (s, stage) in self.stages.iter().enumerate() {
            shape(
                &format!("contact parts of transition {s}"),
                num_parts,
                self.contacts[s].len(),
            )?;
            shape(
                &format!("times of stage {s}"),
                TRAINING_TIMES_PER_STAGE,
                stage.times.len(),
            )?;
            shape(
                &format!("samples of stage {s}"),
                TRAINING_TIMES_PER_STAGE,
                stage.states.len(),
            )?;
            for sample in &stage.states {
                shape(&format!("parts of a stage {s} sample"), num_parts, sample.len())?;
            }
        }
        Ok(())
    }
}

/// A shape mismatch as an error.
pub(crate) fn shape(what: &str, expected: usize, found: usize) -> Result<(), PlannerError> {
    if expected == found {
        Ok(())
    } else {
        Err(PlannerError::Shape {
            what: what.to_string(),
            expected,
            found,
        })
    }
}

/// The [`STATE_LEN`] numbers of each finger's state.
fn state_row(fingers: &[FingerState; 5]) -> [[f32; STATE_LEN]; 5] {
    fingers.map(|f| {
        let mut row = [0.0; STATE_LEN];
        for (dst, src) in row.iter_mut().zip(f.start.to_array().iter().chain(&f.end.to_array())) {
            *dst = *src as f32;
        }
        row[2 * EMBEDDING_LEN] = f.contact as f32;
        row[2 * EMBEDDING_LEN + 1] = f.near as f32;
        row
    })
}

/// Per time, part and finger: [`STATE_LEN`] numbers.
pub(crate) type StateRows = Vec<Vec<[[f32; STATE_LEN]; 5]>>;

/// The plan of a network's output for one condition: per transition, part and finger the
/// contact row with its flag as a probability; per stage its decoded times and, per time,
/// part and finger, [`STATE_LEN`] numbers with the flags as probabilities.
pub(crate) fn plan_from_rows(
    num_parts: usize,
    contacts: &[Vec<[[f32; CONTACT_LEN]; 5]>],
    stages: &[(Vec<f64>, StateRows)],
) -> CamsPlan {
    let contacts = contacts
        .iter()
        .map(|parts| {
            parts
                .iter()
                .map(|fingers| fingers.map(|row| ContactTarget::from_row(&row.map(f64::from))))
                .collect()
        })
        .collect();
    let embedding = |row: &[f32]| {
        let values: [f64; EMBEDDING_LEN] = std::array::from_fn(|i| f64::from(row[i]));
        FingerEmbedding::from_array(&values)
    };
    let stages = stages
        .iter()
        .map(|(times, samples)| StagePlan {
            times: times.clone(),
            states: samples
                .iter()
                .map(|parts| {
                    parts
                        .iter()
                        .map(|fingers| {
                            fingers.map(|row| FingerState {
                                start: embedding(&row[..EMBEDDING_LEN]),
                                end: embedding(&row[EMBEDDING_LEN..2 * EMBEDDING_LEN]),
                                contact: f64::from(row[2 * EMBEDDING_LEN]),
                                near: f64::from(row[2 * EMBEDDING_LEN + 1]),
                            })
                        })
                        .collect()
                })
                .collect(),
        })
        .collect();
    CamsPlan {
        num_parts,
        contacts,
        stages,
    }
}

/// The temporal encoding of a normalized time: `sin(2^k pi (t - 0.5))`, then
/// `cos(2^k pi (t - 0.5))`, for `k = 0..frequencies`.
pub(crate) fn temporal_encoding(t: f32, frequencies: usize) -> impl Iterator<Item = f32> {
    let phase = move |k: usize| (2.0f32).powi(k as i32) * std::f32::consts::PI * (t - 0.5);
    (0..frequencies)
        .map(move |k| phase(k).sin())
        .chain((0..frequencies).map(move |k| phase(k).cos()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temporal_encoding_matches_the_reference_formula() {
        let e: Vec<f32> = temporal_encoding(0.75, 3).collect();
        let x = std::f32::consts::PI * 0.25;
        let want = [
            x.sin(),
            (2.0 * x).sin(),
            (4.0 * x).sin(),
            x.cos(),
            (2.0 * x).cos(),
            (4.0 * x).cos(),
        ];
        for (a, b) in e.iter().zip(want) {
            assert!((a - b).abs() < 1e-6);
        }
    }
}
