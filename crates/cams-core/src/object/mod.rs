//! Objects: rigid and articulated parts, their categories, NPCS, goals and trajectories.

mod articulation;
mod category;
mod npcs;
mod rigid;
mod trajectory;

pub use articulation::{
    ArticulatedObject, JOINT_ANGLE_TOLERANCE, JOINT_DISTANCE_TOLERANCE, Joint, JointKind, ObjectError, ObjectState,
    Part,
};
pub use category::{Category, CategoryInfo, DefaultGoal, StageInfo};
pub use npcs::{Npcs, npcs_point_cloud};
pub use rigid::Rigid;
pub use trajectory::{
    GoalSequence, MAX_LAST_FRAME, ObjectTrajectory, StageGoal, TrajectoryError, bezier_ease, check_stage_ends,
    stage_end_frames, stage_of_frame,
};
