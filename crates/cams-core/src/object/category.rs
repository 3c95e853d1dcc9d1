//! The five object categories of the paper (Table 1) and their conventions.

use std::f64::consts::PI;

/// A known object category.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum Category {
    /// Base and lid on a hinge; task: open the laptop.
    Laptop,
    /// Body and an arched handle on two pivots; task: lift the handle.
    Bucket,
    /// Two blades with finger loops on a pivot; task: open the scissors.
    Scissors,
    /// Two handles with jaws on a pivot; task: clamp.
    Pliers,
    /// One rigid part; task: pick and place.
    Kettle,
}

/// What a stage does to the object by default, relative to where the last one left it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DefaultGoal {
    /// The object stays where it is (the hand approaches).
    Stay,
    /// The moving part's joint goes to this value (radians).
    Joint(f64),
    /// The whole object moves by this world offset, metres.
    MoveRoot([f64; 3]),
}

/// A stage of a category's task: the motion between two goals.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StageInfo {
    /// Short name, e.g. `open`.
    pub name: &'static str,
    /// What happens, for people.
    pub description: &'static str,
    /// Default duration, seconds.
    pub default_duration_secs: f64,
    /// Default goal at the stage's end.
    pub default_goal: DefaultGoal,
}

/// What a category is made of and what its task does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CategoryInfo {
    /// Lower-case name.
    pub name: &'static str,
    /// The task, as the paper's Table 1 names it.
    pub task: &'static str,
    /// Part names, root first.
    pub parts: &'static [&'static str],
    /// The part the task moves relative to the root (`None` for a rigid object).
    pub moving_part: Option<usize>,
    /// The canonical frame every instance is built in (and NPCS is aligned with).
    pub axes: &'static str,
    /// The stages of the task.
    pub stages: &'static [StageInfo],
    /// The joint's value range, radians (rigid objects: none).
    pub joint_limits: Option<[f64; 2]>,
}

const LAPTOP: CategoryInfo = CategoryInfo {
    name: "laptop",
    task: "open the laptop",
    parts: &["base", "lid"],
    moving_part: Some(1),
    axes: "y up, base resting on y = 0; x along the hinge (the keyboard's width); +z toward the user; \
           the hinge at the back edge (-z); joint 0 = closed, positive opens",
    stages: &[
        StageInfo {
            name: "approach",
            description: "the hand reaches the closed lid",
            default_duration_secs: 1.0,
            default_goal: DefaultGoal::Stay,
        },
        StageInfo {
            name: "open",
            description: "the lid swings open about the hinge",
            default_duration_secs: 1.5,
            default_goal: DefaultGoal::Joint(0.6 * PI),
        },
    ],
    joint_limits: Some([0.0, 0.75 * PI]),
};

const BUCKET: CategoryInfo = CategoryInfo {
    name: "bucket",
    task: "lift the handle",
    parts: &["body", "handle"],
    moving_part: Some(1),
    axes: "y up along the body's axis, bottom on y = 0; the handle's pivots on the rim at -x and +x; \
           joint 0 = handle folded down on the +z side, positive lifts it over the top",
    stages: &[
        StageInfo {
            name: "approach",
            description: "the hand reaches the folded handle",
            default_duration_secs: 1.0,
            default_goal: DefaultGoal::Stay,
        },
        StageInfo {
            name: "lift",
            description: "the handle swings up to stand over the bucket",
            default_duration_secs: 1.5,
            default_goal: DefaultGoal::Joint(0.5 * PI),
        },
    ],
    joint_limits: Some([0.0, 0.55 * PI]),
};

const SCISSORS: CategoryInfo = CategoryInfo {
    name: "scissors",
    task: "open the scissors",
    parts: &["lower", "upper"],
    moving_part: Some(1),
    axes: "lying flat: y up (the pivot's axis), blades toward +x, finger loops toward -x, pivot at the origin; \
           joint 0 = closed, positive opens the upper half counter-clockwise seen from above",
    stages: &[
        StageInfo {
            name: "approach",
            description: "the hand puts thumb and fingers to the loops",
            default_duration_secs: 1.0,
            default_goal: DefaultGoal::Stay,
        },
        StageInfo {
            name: "open",
            description: "the blades open about the pivot",
            default_duration_secs: 1.2,
            default_goal: DefaultGoal::Joint(0.25 * PI),
        },
    ],
    joint_limits: Some([0.0, PI / 3.0]),
};

const PLIERS: CategoryInfo = CategoryInfo {
    name: "pliers",
    task: "clamp",
    parts: &["lower", "upper"],
    moving_part: Some(1),
    axes: "lying flat: y up (the pivot's axis), jaws toward +x, handles toward -x, pivot at the origin; \
           joint 0 = closed, positive opens the upper half counter-clockwise seen from above",
    stages: &[
        StageInfo {
            name: "approach",
            description: "the hand grasps the two handles",
            default_duration_secs: 1.0,
            default_goal: DefaultGoal::Stay,
        },
        StageInfo {
            name: "open",
            description: "the handles spread and the jaws open",
            default_duration_secs: 1.0,
            default_goal: DefaultGoal::Joint(0.2 * PI),
        },
        StageInfo {
            name: "clamp",
            description: "the handles squeeze and the jaws close",
            default_duration_secs: 1.0,
            default_goal: DefaultGoal::Joint(0.02 * PI),
        },
    ],
    joint_limits: Some([0.0, 0.25 * PI]),
};

const KETTLE: CategoryInfo = CategoryInfo {
    name: "kettle",
    task: "pick and place",
    parts: &["kettle"],
    moving_part: None,
    axes: "y up, bottom on y = 0, centred on the body's axis; spout toward +x, handle toward -x",
    stages: &[
        StageInfo {
            name: "approach",
            description: "the hand reaches the handle",
            default_duration_secs: 1.0,
            default_goal: DefaultGoal::Stay,
        },
        StageInfo {
            name: "pick",
            description: "the kettle is lifted off the table",
            default_duration_secs: 1.2,
            default_goal: DefaultGoal::MoveRoot([0.0, 0.15, 0.0]),
        },
        StageInfo {
            name: "place",
            description: "the kettle moves and is set down again",
            default_duration_secs: 1.5,
            default_goal: DefaultGoal::MoveRoot([0.2, -0.15, 0.05]),
        },
    ],
    joint_limits: None,
};

impl Category {
    /// All categories.
    pub const ALL: [Category; 5] = [
        Category::Laptop,
        Category::Bucket,
        Category::Scissors,
        Category::Pliers,
        Category::Kettle,
    ];

    /// The category's descriptor.
    pub fn info(self) -> &'static CategoryInfo {
        match self {
            Category::Laptop => &LAPTOP,
            Category::Bucket => &BUCKET,
            Category::Scissors => &SCISSORS,
            Category::Pliers => &PLIERS,
            Category::Kettle => &KETTLE,
        }
    }

    /// Lower-case name.
    pub fn name(self) -> &'static str {
        self.info().name
    }

    /// The category of a lower-case name.
    pub fn from_name(name: &str) -> Option<Category> {
        Category::ALL.into_iter().find(|c| c.name() == name)
    }

    /// Whether the category has more than one part.
    pub fn is_articulated(self) -> bool {
        self.info().parts.len() > 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptors_are_consistent() {
        for c in Category::ALL {
            let info = c.info();
            assert_eq!(Category::from_name(info.name), Some(c));
            assert_eq!(info.moving_part.is_some(), c.is_articulated());
            assert_eq!(info.joint_limits.is_some(), c.is_articulated());
            assert!(info.stages.len() >= 2 && info.stages[0].name == "approach");
        }
    }
}
