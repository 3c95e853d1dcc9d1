//! MANO's joint tree, joint order and the 21-keypoint layout.

use glam::DVec3;

/// Number of joints in MANO's kinematic tree (joint 0 is the wrist / global orientation).
pub const NUM_JOINTS: usize = 16;
/// Number of keypoints: the 16 joints plus one fingertip per finger.
pub const NUM_KEYPOINTS: usize = 21;
/// Number of MANO pose numbers: 16 joints times an axis-angle vector.
pub const NUM_POSE: usize = 3 * NUM_JOINTS;
/// Number of hand parameters: the 48 pose numbers, then the wrist position (3).
pub const NUM_PARAMS: usize = NUM_POSE + 3;

/// Joint names in MANO's order. Note the fingers run index, middle, **little, ring**, thumb.
pub const JOINT_NAMES: [&str; NUM_JOINTS] = [
    "wrist", "index1", "index2", "index3", "middle1", "middle2", "middle3", "little1", "little2", "little3", "ring1",
    "ring2", "ring3", "thumb1", "thumb2", "thumb3",
];

/// Parent of each joint in MANO's tree; the wrist has none.
pub const PARENTS: [Option<usize>; NUM_JOINTS] = [
    None,
    Some(0),
    Some(1),
    Some(2),
    Some(0),
    Some(4),
    Some(5),
    Some(0),
    Some(7),
    Some(8),
    Some(0),
    Some(10),
    Some(11),
    Some(0),
    Some(13),
    Some(14),
];

/// Joint centres of the mean MANO right hand (beta = 0) in its rest pose, metres.
/// x points from the fingertips toward the wrist, the dorsum faces +y, the thumb is at +z.
pub const MANO_REST_JOINTS: [[f64; 3]; NUM_JOINTS] = [
    [0.09567, 0.00638, 0.00619],
    [0.00757, 0.00118, 0.02687],
    [-0.02511, 0.00519, 0.02909],
    [-0.04726, 0.00389, 0.02898],
    [0.00101, 0.00490, 0.00283],
    [-0.03017, 0.00677, -0.00277],
    [-0.05308, 0.00551, -0.00671],
    [0.02688, -0.00356, -0.03702],
    [0.00987, -0.00350, -0.04952],
    [-0.00600, -0.00419, -0.05985],
    [0.01393, 0.00243, -0.02049],
    [-0.01438, 0.00449, -0.02559],
    [-0.03790, 0.00280, -0.03322],
    [0.07158, -0.00914, 0.03200],
    [0.05195, -0.00825, 0.05570],
    [0.02973, -0.01368, 0.07022],
];

/// Approximate fingertip surface points of the mean MANO hand, in [`Finger`] order
/// (thumb, index, middle, ring, little), metres.
pub const MANO_REST_TIPS: [[f64; 3]; 5] = [
    [0.00372, -0.01636, 0.09410],
    [-0.07239, 0.00295, 0.02766],
    [-0.07899, 0.00615, -0.01204],
    [-0.06249, 0.00243, -0.04067],
    [-0.02369, -0.00553, -0.06979],
];

/// MANO's fingertip vertex ids in its 778-vertex mesh, in [`Finger`] order.
pub const MANO_TIP_VERTICES: [u32; 5] = [745, 317, 444, 556, 673];

/// A finger, in the order of the paper's finger embedding and of the 21 keypoints.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[cfg_attr(feature = "serde", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum Finger {
    /// Finger 0.
    Thumb,
    /// Finger 1.
    Index,
    /// Finger 2.
    Middle,
    /// Finger 3.
    Ring,
    /// Finger 4.
    Little,
}

impl Finger {
    /// All fingers in keypoint order.
    pub const ALL: [Finger; 5] = [
        Finger::Thumb,
        Finger::Index,
        Finger::Middle,
        Finger::Ring,
        Finger::Little,
    ];

    /// The finger's position in [`Finger::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// Lower-case English name.
    pub fn name(self) -> &'static str {
        ["thumb", "index", "middle", "ring", "little"][self.index()]
    }

    /// The finger's three MANO joints, proximal first (MCP, PIP, DIP; for the thumb
    /// CMC, MCP, IP).
    pub fn joints(self) -> [usize; 3] {
        match self {
            Finger::Thumb => [13, 14, 15],
            Finger::Index => [1, 2, 3],
            Finger::Middle => [4, 5, 6],
            Finger::Ring => [10, 11, 12],
            Finger::Little => [7, 8, 9],
        }
    }

    /// The joint whose bone carries the fingertip (the distal segment).
    pub fn distal_joint(self) -> usize {
        self.joints()[2]
    }

    /// The keypoints this finger owns, proximal first, tip last: `4i+1 ..= 4i+4`.
    pub fn keypoints(self) -> [usize; 4] {
        let base = 4 * self.index() + 1;
        [base, base + 1, base + 2, base + 3]
    }

    /// The keypoint index of the fingertip.
    pub fn tip_keypoint(self) -> usize {
        4 * self.index() + 4
    }

    /// The finger a joint belongs to, or `None` for the wrist.
    pub fn of_joint(joint: usize) -> Option<Finger> {
        Finger::ALL.into_iter().find(|f| f.joints().contains(&joint))
    }
}

/// What a keypoint is: a MANO joint, or a finger's tip vertex.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum KeypointSource {
    /// The posed centre of this MANO joint.
    Joint(usize),
    /// The posed tip vertex of this finger.
    Tip(Finger),
}

/// The 21 keypoints in the paper's order: 0 wrist; then per finger (thumb, index,
/// middle, ring, little) its three joints proximal first and its tip.
pub const KEYPOINTS: [KeypointSource; NUM_KEYPOINTS] = {
    use KeypointSource::{Joint, Tip};
    [
        Joint(0),
        Joint(13),
        Joint(14),
        Joint(15),
        Tip(Finger::Thumb),
        Joint(1),
        Joint(2),
        Joint(3),
        Tip(Finger::Index),
        Joint(4),
        Joint(5),
        Joint(6),
        Tip(Finger::Middle),
        Joint(10),
        Joint(11),
        Joint(12),
        Tip(Finger::Ring),
        Joint(7),
        Joint(8),
        Joint(9),
        Tip(Finger::Little),
    ]
};

/// The mean MANO rest joints as vectors.
pub fn mano_rest_joints() -> [DVec3; NUM_JOINTS] {
    MANO_REST_JOINTS.map(DVec3::from_array)
}

/// The mean MANO rest fingertips as vectors, in [`Finger`] order.
pub fn mano_rest_tips() -> [DVec3; 5] {
    MANO_REST_TIPS.map(DVec3::from_array)
}

/// Whether `joint` is `ancestor` or lies below it in the tree.
pub fn is_descendant(joint: usize, ancestor: usize) -> bool {
    let mut j = Some(joint);
    while let Some(k) = j {
        if k == ancestor {
            return true;
        }
        j = PARENTS[k];
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parents_come_before_children() {
        for (k, p) in PARENTS.iter().enumerate() {
            if let Some(p) = p {
                assert!(*p < k);
            }
        }
    }

    #[test]
    fn finger_keypoints_follow_the_paper() {
        for f in Finger::ALL {
            let kp = f.keypoints();
            for (slot, joint) in f.joints().iter().enumerate() {
                assert_eq!(KEYPOINTS[kp[slot]], KeypointSource::Joint(*joint));
            }
            assert_eq!(KEYPOINTS[kp[3]], KeypointSource::Tip(f));
            assert_eq!(kp[3], f.tip_keypoint());
        }
        assert_eq!(KEYPOINTS[0], KeypointSource::Joint(0));
    }

    #[test]
    fn every_finger_chain_is_a_path_from_the_wrist() {
        for f in Finger::ALL {
            let [a, b, c] = f.joints();
            assert_eq!(PARENTS[a], Some(0));
            assert_eq!(PARENTS[b], Some(a));
            assert_eq!(PARENTS[c], Some(b));
            assert_eq!(Finger::of_joint(c), Some(f));
        }
    }
}
