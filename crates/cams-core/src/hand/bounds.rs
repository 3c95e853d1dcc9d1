//! Conservative bounds of the skinned hand without skinning it: vertices grouped by the
//! bones that move them, so that a query can skip every group whose box misses what it
//! looks for.

use glam::DVec3;

use super::kinematics::{Hand, PosedHand};

/// Slack added to every group's radius, metres: covers weights that sum to one only to
/// rounding (a vertex is then off the convex combination by far less than this).
const SLACK_M: f64 = 1e-6;

/// Groups of one bone set larger than this are split in space (halves along the longest
/// side of their rest box): a palm's few hundred vertices would otherwise be one box that
/// some part always meets. Smaller groups cost more boxes per pose; 32 skinned the fewest
/// vertices for the least box work on the open hand.
const MAX_GROUP_VERTICES: usize = 32;

/// The hand's vertices grouped by the set of bones that skin them (a large set split in
/// space), each group with the sphere around its rest vertices.
///
/// Skinning moves a vertex `x` to `sum_k w_k T_k x`, a convex combination of its bones'
/// rigid images of `x`. A rigid motion keeps distances, so every `T_k x` of a group lies
/// within the group's radius of `T_k c` (its rest centre moved by bone `k`), and so does the
/// vertex: [`PosedHand::group_boxes`] gives boxes that hold every vertex of the group.
#[derive(Clone, Debug)]
pub struct SkinGroups {
    groups: Vec<Group>,
    group_of_vertex: Vec<u16>,
    /// Every group's vertices, increasing, one group after another.
    members: Vec<u32>,
}

#[derive(Clone, Debug)]
struct Group {
    bones: Vec<u8>,
    rest_centre: DVec3,
    radius: f64,
    /// Its vertices: `members[first..first + count]`.
    first: usize,
    count: usize,
}

impl SkinGroups {
    /// The groups of a hand; `None` when the bound does not hold: pose correctives move
    /// the rest vertices with the pose, or some vertex's weights are negative or do not
    /// sum to one.
    pub fn new(hand: &Hand) -> Option<Self> {
        let model = hand.model();
        if model.has_pose_correctives() {
            return None;
        }
        let skin = model.skin();
        let rest = hand.rest_vertices();
        let mut bone_sets: Vec<Vec<u8>> = Vec::new();
        let mut by_set: Vec<Vec<usize>> = Vec::new();
        for i in 0..rest.len() {
            let weights = skin.vertex(i);
            let sum: f64 = weights.iter().map(|(_, w)| w).sum();
            if weights.iter().any(|(_, w)| *w < 0.0) || (sum - 1.0).abs() > 1e-9 {
                return None;
            }
            let mut bones: Vec<u8> = weights.iter().map(|(j, _)| *j).collect();
            bones.sort_unstable();
            match bone_sets.iter().position(|b| *b == bones) {
                Some(k) => by_set[k].push(i),
                None => {
                    bone_sets.push(bones);
                    by_set.push(vec![i]);
                }
            }
        }
        let mut groups = Vec::new();
        let mut members = Vec::with_capacity(rest.len());
        let mut group_of_vertex = vec![0u16; rest.len()];
        for (bones, vertices) in bone_sets.into_iter().zip(by_set) {
            let mut pending = vec![vertices];
            while let Some(mut vertices) = pending.pop() {
                let (lo, hi) = vertices
                    .iter()
                    .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &i| {
                        (lo.min(rest[i]), hi.max(rest[i]))
                    });
                if vertices.len() > MAX_GROUP_VERTICES {
                    let axis = (hi - lo).max_position();
                    vertices.sort_by(|&a, &b| rest[a][axis].total_cmp(&rest[b][axis]).then(a.cmp(&b)));
                    let upper = vertices.split_off(vertices.len() / 2);
                    pending.push(upper);
                    pending.push(vertices);
                    continue;
                }
                vertices.sort_unstable();
                let g = u16::try_from(groups.len()).ok()?;
                let rest_centre = (lo + hi) * 0.5;
                let radius = vertices
                    .iter()
                    .map(|&i| rest[i].distance(rest_centre))
                    .fold(0.0, f64::max)
                    + SLACK_M;
                for &i in &vertices {
                    group_of_vertex[i] = g;
                }
                groups.push(Group {
                    bones: bones.clone(),
                    rest_centre,
                    radius,
                    first: members.len(),
                    count: vertices.len(),
                });
                members.extend(vertices.iter().map(|&i| i as u32));
            }
        }
        Some(Self {
            groups,
            group_of_vertex,
            members,
        })
    }

    /// Number of groups.
    pub fn len(&self) -> usize {
        self.groups.len()
    }

    /// Whether there are no groups (a hand without vertices).
    pub fn is_empty(&self) -> bool {
        self.groups.is_empty()
    }

    /// The group vertex `i` belongs to.
    pub fn group_of(&self, i: usize) -> usize {
        self.group_of_vertex[i] as usize
    }

    /// The vertices of group `g`, increasing.
    pub fn members(&self, g: usize) -> &[u32] {
        let group = &self.groups[g];
        &self.members[group.first..group.first + group.count]
    }
}

impl PosedHand<'_> {
    /// One box `(min, max)` per group of `groups` (world frame) that holds every vertex of
    /// the group in this pose; costs a few bone transforms per group, no skinning.
    pub fn group_boxes(&self, groups: &SkinGroups, out: &mut Vec<(DVec3, DVec3)>) {
        out.clear();
        out.extend(groups.groups.iter().map(|g| {
            let (lo, hi) = g
                .bones
                .iter()
                .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &k| {
                    let c = self.world_from_rest(k as usize, g.rest_centre);
                    (lo.min(c), hi.max(c))
                });
            (lo - g.radius, hi + g.radius)
        }));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::hand::Preset;

    #[test]
    fn every_vertex_lies_in_its_group_box() {
        let hand = Hand::open();
        let groups = SkinGroups::new(&hand).expect("the open hand's weights are a partition of unity");
        assert!(groups.len() > 5 && groups.len() < hand.num_vertices());
        // The members partition the vertices, each group's increasing and small.
        let mut seen = vec![false; hand.num_vertices()];
        for g in 0..groups.len() {
            let members = groups.members(g);
            assert!(!members.is_empty() && members.len() <= MAX_GROUP_VERTICES);
            assert!(members.windows(2).all(|w| w[0] < w[1]), "group {g} not increasing");
            for &i in members {
                assert_eq!(groups.group_of(i as usize), g);
                assert!(
                    !std::mem::replace(&mut seen[i as usize], true),
                    "vertex {i} in two groups"
                );
            }
        }
        assert!(seen.iter().all(|&s| s), "every vertex has a group");
        let mut boxes = Vec::new();
        let mut tight = 0.0f64;
        for preset in Preset::ALL {
            let pose = preset.pose(DVec3::new(0.4, -1.1, 0.7), DVec3::new(0.1, -0.2, 0.3));
            let posed = hand.pose(&hand.anatomical_frames().to_params(&pose));
            posed.group_boxes(&groups, &mut boxes);
            for (i, v) in posed.vertices().iter().enumerate() {
                let (lo, hi) = boxes[groups.group_of(i)];
                assert!(v.cmpge(lo).all() && v.cmple(hi).all(), "vertex {i} outside its box");
                tight = tight.max((hi - lo).max_element());
            }
        }
        // The bound is useful: no group's box is larger than a hand.
        assert!(tight < 0.25, "largest box {tight} m");
    }
}
