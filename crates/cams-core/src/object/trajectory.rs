//! Goal sequences and the object trajectory between goals (paper 4.3).
//!
//! Between consecutive goals the root moves by translation lerp and rotation slerp and
//! each joint value is interpolated linearly, all in a time warped by the reference's
//! cubic Bezier easing. Interpolating joint values (rather than each part's pose, as the
//! reference does) keeps every part on its joint on every frame.

use std::fmt;

use glam::DVec3;

use super::articulation::{ArticulatedObject, ObjectState};
use super::category::{Category, DefaultGoal};
use super::rigid::Rigid;

/// The easing curve's inner control points: (0.4, 0) and (0.6, 1).
const EASE_X1: f64 = 0.4;
const EASE_X2: f64 = 0.6;

/// The reference's easing: the cubic Bezier from (0, 0) to (1, 1) with control points
/// (0.4, 0) and (0.6, 1), evaluated as y at x = `t`. Monotone, with `ease(0) = 0` and
/// `ease(1) = 1` exactly.
pub fn bezier_ease(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    if t == 0.0 || t == 1.0 {
        return t;
    }
    let bezier = |s: f64, p1: f64, p2: f64| {
        let u = 1.0 - s;
        3.0 * u * u * s * p1 + 3.0 * u * s * s * p2 + s * s * s
    };
    // x(s) is strictly increasing, so bisection finds s exactly and deterministically.
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if bezier(mid, EASE_X1, EASE_X2) < t {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    bezier(0.5 * (lo + hi), 0.0, 1.0)
}

/// One stage: how long it lasts and the object's state at its end.
#[derive(Clone, Debug, PartialEq)]
pub struct StageGoal {
    /// The stage's name, e.g. `open`.
    pub name: String,
    /// Duration, seconds (positive).
    pub duration_secs: f64,
    /// The object's state when the stage ends.
    pub end: ObjectState,
}

/// The task: the object's initial state and one goal per stage.
#[derive(Clone, Debug, PartialEq)]
pub struct GoalSequence {
    /// The state at time 0.
    pub initial: ObjectState,
    /// The stages in order.
    pub stages: Vec<StageGoal>,
}

impl GoalSequence {
    /// The category's default task (its stages, durations and goals) starting from
    /// `initial`; the moving part's joint is the object's first joint.
    pub fn category_default(category: Category, initial: ObjectState) -> Self {
        let mut state = initial.clone();
        let stages = category
            .info()
            .stages
            .iter()
            .map(|stage| {
                match stage.default_goal {
                    DefaultGoal::Stay => {}
                    DefaultGoal::Joint(value) => {
                        if let Some(v) = state.joint_values.first_mut() {
                            *v = value;
                        }
                    }
                    DefaultGoal::MoveRoot(offset) => {
                        state.world_from_root.translation += DVec3::from_array(offset);
                    }
                }
                StageGoal {
                    name: stage.name.to_string(),
                    duration_secs: stage.default_duration_secs,
                    end: state.clone(),
                }
            })
            .collect();
        Self { initial, stages }
    }
}

/// A goal sequence that cannot become a trajectory.
#[derive(Clone, Debug, PartialEq)]
pub enum TrajectoryError {
    /// Frames per second must be positive and finite.
    BadFps(f64),
    /// A stage is too short to last one frame at this rate.
    StageTooShort {
        /// The stage's index.
        stage: usize,
        /// Its duration, seconds.
        duration_secs: f64,
        /// The frame rate.
        fps: f64,
    },
    /// There are no stages.
    NoStages,
    /// The task would run past [`MAX_LAST_FRAME`] by this stage's end.
    TooLong {
        /// The stage's index.
        stage: usize,
        /// The frame rate.
        fps: f64,
    },
    /// A stage's goal has another number of joint values than the initial state.
    JointCount {
        /// The stage's index.
        stage: usize,
        /// The initial state's number of joint values.
        expected: usize,
        /// The goal's.
        found: usize,
    },
}

/// The last frame a trajectory may have: about 9.7 hours at 30 fps, far past any task,
/// short of allocations that would abort the process (a duration typed in the wrong
/// unit).
pub const MAX_LAST_FRAME: usize = 1 << 20;

impl fmt::Display for TrajectoryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TrajectoryError::BadFps(v) => write!(f, "fps must be a positive number, found {v}"),
            TrajectoryError::StageTooShort {
                stage,
                duration_secs,
                fps,
            } => write!(
                f,
                "stage {stage} lasts {duration_secs} s, less than one frame at {fps} fps"
            ),
            TrajectoryError::NoStages => write!(f, "there are no stages"),
            TrajectoryError::TooLong { stage, fps } => {
                write!(f, "stage {stage} would end past frame {MAX_LAST_FRAME} at {fps} fps")
            }
            TrajectoryError::JointCount { stage, expected, found } => write!(
                f,
                "stage {stage}'s goal has {found} joint value(s), the initial state {expected}"
            ),
        }
    }
}

impl std::error::Error for TrajectoryError {}

/// The frame at which each stage ends: `round(fps * elapsed time)`, so that rounding
/// never accumulates. Frame 0 is the initial state; the sequence has `last + 1` frames.
pub fn stage_end_frames(durations_secs: &[f64], fps: f64) -> Result<Vec<usize>, TrajectoryError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(TrajectoryError::BadFps(fps));
    }
    if durations_secs.is_empty() {
        return Err(TrajectoryError::NoStages);
    }
    let mut elapsed = 0.0;
    let mut previous = 0usize;
    let mut ends = Vec::with_capacity(durations_secs.len());
    for (stage, d) in durations_secs.iter().enumerate() {
        elapsed += d;
        let end = (elapsed * fps).round() as usize;
        if !(d.is_finite() && *d > 0.0) || end <= previous {
            return Err(TrajectoryError::StageTooShort {
                stage,
                duration_secs: *d,
                fps,
            });
        }
        if end > MAX_LAST_FRAME {
            return Err(TrajectoryError::TooLong { stage, fps });
        }
        ends.push(end);
        previous = end;
    }
    Ok(ends)
}

/// Checks stage end frames read from a file against a motion of `frames` frames: there is
/// a stage, each spans at least one frame (the first ends after frame 0, each later one
/// after the one before), and the last ends within the motion.
pub fn check_stage_ends(ends: &[usize], frames: usize) -> Result<(), String> {
    if ends.is_empty() {
        return Err("no stages".into());
    }
    if ends.first() == Some(&0) || ends.windows(2).any(|w| w[0] >= w[1]) || ends.last().is_some_and(|e| *e >= frames) {
        return Err(format!(
            "stage ends {ends:?} must start above 0, increase and stay below {frames}"
        ));
    }
    Ok(())
}

/// The stage a frame belongs to and its normalized time in it, in (0, 1] (frame 0: stage
/// 0 at time 0), given each stage's end frame. A boundary frame ends its stage (time 1).
///
/// # Panics
/// If `stage_end_frames` is empty. The ends must increase from above 0, as
/// [`stage_end_frames`] makes them; otherwise a time is not finite.
pub fn stage_of_frame(stage_end_frames: &[usize], frame: usize) -> (usize, f64) {
    let stage = stage_end_frames
        .iter()
        .position(|end| frame <= *end)
        .unwrap_or(stage_end_frames.len() - 1);
    let start = if stage == 0 { 0 } else { stage_end_frames[stage - 1] };
    let span = (stage_end_frames[stage] - start) as f64;
    (stage, (frame.saturating_sub(start)) as f64 / span)
}

/// The object's state on every frame.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectTrajectory {
    /// Frames per second.
    pub fps: f64,
    /// The frame at which each stage ends (its goal holds exactly there).
    pub stage_end_frames: Vec<usize>,
    /// One state per frame; frame 0 is the initial state.
    pub states: Vec<ObjectState>,
}

fn interpolate_state(a: &ObjectState, b: &ObjectState, s: f64) -> ObjectState {
    ObjectState {
        world_from_root: a.world_from_root.interpolate(&b.world_from_root, s),
        joint_values: a
            .joint_values
            .iter()
            .zip(&b.joint_values)
            .map(|(x, y)| x + (y - x) * s)
            .collect(),
    }
}

impl ObjectTrajectory {
    /// Samples the goal sequence at `fps`.
    pub fn new(goals: &GoalSequence, fps: f64) -> Result<Self, TrajectoryError> {
        let expected = goals.initial.joint_values.len();
        if let Some((stage, g)) = goals
            .stages
            .iter()
            .enumerate()
            .find(|(_, g)| g.end.joint_values.len() != expected)
        {
            return Err(TrajectoryError::JointCount {
                stage,
                expected,
                found: g.end.joint_values.len(),
            });
        }
        let durations: Vec<f64> = goals.stages.iter().map(|s| s.duration_secs).collect();
        let ends = stage_end_frames(&durations, fps)?;
        let mut states = Vec::with_capacity(ends.last().map_or(1, |e| e + 1));
        states.push(goals.initial.clone());
        let mut start_frame = 0;
        let mut start_state = &goals.initial;
        for (stage, end_frame) in goals.stages.iter().zip(&ends) {
            let span = (end_frame - start_frame) as f64;
            for frame in start_frame + 1..*end_frame {
                let s = bezier_ease((frame - start_frame) as f64 / span);
                states.push(interpolate_state(start_state, &stage.end, s));
            }
            // The goal itself, exactly, at the stage boundary.
            states.push(stage.end.clone());
            start_frame = *end_frame;
            start_state = &stage.end;
        }
        Ok(Self {
            fps,
            stage_end_frames: ends,
            states,
        })
    }

    /// Number of frames (the initial frame included).
    pub fn num_frames(&self) -> usize {
        self.states.len()
    }

    /// The stage a frame belongs to and its normalized time in it (see [`stage_of_frame`]).
    pub fn stage_of_frame(&self, frame: usize) -> (usize, f64) {
        stage_of_frame(&self.stage_end_frames, frame)
    }

    /// Every part's world pose on a frame.
    ///
    /// # Panics
    /// If `frame` is not a frame of the trajectory.
    pub fn part_poses(&self, object: &ArticulatedObject, frame: usize) -> Vec<Rigid> {
        object.part_poses(&self.states[frame])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stage_ends_from_files_are_checked() {
        assert!(check_stage_ends(&[44, 119], 120).is_ok());
        for bad in [&[][..], &[0, 75], &[44, 44], &[50, 40], &[44, 120]] {
            assert!(check_stage_ends(bad, 120).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn easing_is_monotone_with_exact_ends() {
        assert_eq!(bezier_ease(0.0), 0.0);
        assert_eq!(bezier_ease(1.0), 1.0);
        assert!((bezier_ease(0.5) - 0.5).abs() < 1e-12, "symmetric curve");
        let mut last = 0.0;
        for i in 1..=1000 {
            let y = bezier_ease(i as f64 / 1000.0);
            assert!(y >= last, "monotone at {i}");
            last = y;
        }
        // Slow in, slow out: an ease, not a line.
        assert!(bezier_ease(0.1) < 0.05 && bezier_ease(0.9) > 0.95);
    }

    #[test]
    fn stage_boundaries_round_without_drift() {
        assert_eq!(stage_end_frames(&[1.0, 1.5], 30.0).unwrap(), vec![30, 75]);
        // Thirds of a second at 10 fps: 3.33 frames each, boundaries 3, 7, 10.
        assert_eq!(stage_end_frames(&[1.0 / 3.0; 3], 10.0).unwrap(), vec![3, 7, 10]);
        assert!(matches!(
            stage_end_frames(&[1.0, 0.01], 30.0),
            Err(TrajectoryError::StageTooShort { stage: 1, .. })
        ));
        assert!(matches!(stage_end_frames(&[1.0], 0.0), Err(TrajectoryError::BadFps(_))));
        assert!(matches!(
            stage_end_frames(&[-1.0], 30.0),
            Err(TrajectoryError::StageTooShort { .. })
        ));
        // A duration in the wrong unit is refused, not allocated.
        assert!(matches!(
            stage_end_frames(&[1.0, 1e12], 30.0),
            Err(TrajectoryError::TooLong { stage: 1, .. })
        ));
    }

    #[test]
    fn goals_keep_the_initial_states_joint_count() {
        let initial = ObjectState {
            world_from_root: crate::object::Rigid::IDENTITY,
            joint_values: vec![0.0],
        };
        let stage = |joint_values: Vec<f64>| StageGoal {
            name: "open".into(),
            duration_secs: 1.0,
            end: ObjectState {
                world_from_root: crate::object::Rigid::IDENTITY,
                joint_values,
            },
        };
        let mut goals = GoalSequence {
            initial,
            stages: vec![stage(vec![1.0])],
        };
        assert_eq!(ObjectTrajectory::new(&goals, 30.0).unwrap().num_frames(), 31);
        goals.stages.push(stage(vec![]));
        assert!(matches!(
            ObjectTrajectory::new(&goals, 30.0),
            Err(TrajectoryError::JointCount {
                stage: 1,
                expected: 1,
                found: 0
            })
        ));
    }
}
