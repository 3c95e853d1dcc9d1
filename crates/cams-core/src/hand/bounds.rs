//! Conservative bounds of the skinned hand without skinning it: vertices grouped by the
//! bones that move them, so that a query can skip every group whose box misses what it
//! looks for.

use glam::DVec3;

use super::kinematics::{Hand, PosedHand};

/// Slack added to every group's radius, metres: covers weights that sum to one only to
/// rounding (a vertex is then off the convex combination by far less than this).
const SLACK_M: f64 = 1e-6;

/// Groups of one bone set larger than this are split in space (halves along the longest
/// side of their rest box), so that a palm is not one box that some part always meets.
const MAX_GROUP_VERTICES: usize = 128;

/// Each group is split the same way into clusters of at most this many vertices, whose
/// boxes a query asks only inside a group that meets what it looks for. On the open hand
/// in the synth bench, 128 and 8 left the penetration guard the least work (32 and 8:
/// 6 % more; 64 and 16: 5 %; 128 and 4: 1 %).
const MAX_CLUSTER_VERTICES: usize = 8;

/// The hand's vertices grouped by the set of bones that skin them (a large set split in
/// space), each group split again into small clusters, every group and cluster with the
/// sphere around its rest vertices.
///
/// Skinning moves a vertex `x` to `sum_k w_k T_k x`, a convex combination of its bones'
/// rigid images of `x`. A rigid motion keeps distances, so every `T_k x` of a group lies
/// within the group's radius of `T_k c` (its rest centre moved by bone `k`), and so does the
/// vertex: [`PosedHand::group_boxes`] gives boxes that hold every vertex of the group.
#[derive(Clone, Debug)]
pub struct SkinGroups {
    groups: Vec<Group>,
    clusters: Vec<Group>,
    group_of_vertex: Vec<u16>,
    /// Every cluster's vertices, increasing, one cluster after another; a group's
    /// clusters are consecutive.
    members: Vec<u32>,
}

#[derive(Clone, Debug)]
struct Group {
    bones: Vec<u8>,
    rest_centre: DVec3,
    radius: f64,
    /// A cluster's vertices: `members[first..first + count]`; a group's clusters:
    /// `clusters[first..first + count]`.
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
        let sphere = |vertices: &[usize]| {
            let (lo, hi) = rest_box(rest, vertices);
            let centre = (lo + hi) * 0.5;
            let radius = vertices.iter().map(|&i| rest[i].distance(centre)).fold(0.0, f64::max) + SLACK_M;
            (centre, radius)
        };
        let mut groups = Vec::new();
        let mut clusters = Vec::new();
        let mut members = Vec::with_capacity(rest.len());
        let mut group_of_vertex = vec![0u16; rest.len()];
        for (bones, vertices) in bone_sets.into_iter().zip(by_set) {
            for group in split_in_space(rest, vertices, MAX_GROUP_VERTICES) {
                let g = u16::try_from(groups.len()).ok()?;
                let first = clusters.len();
                let (group_centre, group_radius) = sphere(&group);
                for cluster in split_in_space(rest, group, MAX_CLUSTER_VERTICES) {
                    let (rest_centre, radius) = sphere(&cluster);
                    for &i in &cluster {
                        group_of_vertex[i] = g;
                    }
                    clusters.push(Group {
                        bones: bones.clone(),
                        rest_centre,
                        radius,
                        first: members.len(),
                        count: cluster.len(),
                    });
                    members.extend(cluster.iter().map(|&i| i as u32));
                }
                groups.push(Group {
                    bones: bones.clone(),
                    rest_centre: group_centre,
                    radius: group_radius,
                    first,
                    count: clusters.len() - first,
                });
            }
        }
        Some(Self {
            groups,
            clusters,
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

    /// The clusters of group `g` (indices for [`Self::cluster_members`] and
    /// [`PosedHand::cluster_box`]).
    pub fn clusters(&self, g: usize) -> std::ops::Range<usize> {
        let group = &self.groups[g];
        group.first..group.first + group.count
    }

    /// The vertices of cluster `c`, increasing.
    pub fn cluster_members(&self, c: usize) -> &[u32] {
        let cluster = &self.clusters[c];
        &self.members[cluster.first..cluster.first + cluster.count]
    }
}

/// The box `(min, max)` of some rest vertices.
fn rest_box(rest: &[DVec3], vertices: &[usize]) -> (DVec3, DVec3) {
    vertices
        .iter()
        .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &i| {
            (lo.min(rest[i]), hi.max(rest[i]))
        })
}

/// `vertices` in parts of at most `max`, each increasing: halves along the longest side
/// of their rest box until small enough.
fn split_in_space(rest: &[DVec3], vertices: Vec<usize>, max: usize) -> Vec<Vec<usize>> {
    let mut done = Vec::new();
    let mut pending = vec![vertices];
    while let Some(mut vertices) = pending.pop() {
        if vertices.len() <= max {
            vertices.sort_unstable();
            done.push(vertices);
            continue;
        }
        let (lo, hi) = rest_box(rest, &vertices);
        let axis = (hi - lo).max_position();
        vertices.sort_by(|&a, &b| rest[a][axis].total_cmp(&rest[b][axis]).then(a.cmp(&b)));
        let upper = vertices.split_off(vertices.len() / 2);
        pending.push(upper);
        pending.push(vertices);
    }
    done
}

impl PosedHand<'_> {
    /// One box `(min, max)` per group of `groups` (world frame) that holds every vertex of
    /// the group in this pose; costs a few bone transforms per group, no skinning.
    pub fn group_boxes(&self, groups: &SkinGroups, out: &mut Vec<(DVec3, DVec3)>) {
        out.clear();
        out.extend(groups.groups.iter().map(|g| self.box_of(g)));
    }

    /// The box (world frame) that holds every vertex of cluster `c` of `groups` in this
    /// pose.
    pub fn cluster_box(&self, groups: &SkinGroups, c: usize) -> (DVec3, DVec3) {
        self.box_of(&groups.clusters[c])
    }

    fn box_of(&self, g: &Group) -> (DVec3, DVec3) {
        let (lo, hi) = g
            .bones
            .iter()
            .fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), &k| {
                let c = self.world_from_rest(k as usize, g.rest_centre);
                (lo.min(c), hi.max(c))
            });
        (lo - g.radius, hi + g.radius)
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
        // The clusters partition the vertices, each increasing and small, inside its group.
        let mut seen = vec![false; hand.num_vertices()];
        for g in 0..groups.len() {
            let clusters = groups.clusters(g);
            assert!(!clusters.is_empty());
            let in_group: usize = clusters.clone().map(|c| groups.cluster_members(c).len()).sum();
            assert!(in_group <= MAX_GROUP_VERTICES, "group {g} has {in_group} vertices");
            for c in clusters {
                let members = groups.cluster_members(c);
                assert!(!members.is_empty() && members.len() <= MAX_CLUSTER_VERTICES);
                assert!(members.windows(2).all(|w| w[0] < w[1]), "cluster {c} not increasing");
                for &i in members {
                    assert_eq!(groups.group_of(i as usize), g);
                    assert!(!std::mem::replace(&mut seen[i as usize], true), "vertex {i} twice");
                }
            }
        }
        assert!(seen.iter().all(|&s| s), "every vertex has a cluster");
        let mut boxes = Vec::new();
        let mut tight = 0.0f64;
        for preset in Preset::ALL {
            let pose = preset.pose(DVec3::new(0.4, -1.1, 0.7), DVec3::new(0.1, -0.2, 0.3));
            let posed = hand.pose(&hand.anatomical_frames().to_params(&pose));
            posed.group_boxes(&groups, &mut boxes);
            let vertices = posed.vertices();
            for (i, v) in vertices.iter().enumerate() {
                let (lo, hi) = boxes[groups.group_of(i)];
                assert!(v.cmpge(lo).all() && v.cmple(hi).all(), "vertex {i} outside its box");
                tight = tight.max((hi - lo).max_element());
            }
            for g in 0..groups.len() {
                for c in groups.clusters(g) {
                    let (lo, hi) = posed.cluster_box(&groups, c);
                    for &i in groups.cluster_members(c) {
                        let v = vertices[i as usize];
                        assert!(
                            v.cmpge(lo).all() && v.cmple(hi).all(),
                            "vertex {i} outside its cluster's box"
                        );
                    }
                }
            }
        }
        // The bound is useful: no group's box is larger than a hand.
        assert!(tight < 0.25, "largest box {tight} m");
    }
}
