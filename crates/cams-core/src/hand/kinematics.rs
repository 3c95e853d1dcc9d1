//! Forward kinematics, linear blend skinning and their analytic derivatives.

use glam::{DMat3, DVec3};

use super::anatomy::{AnatomicalFrames, DOFS, NUM_DOFS, SparseJacobian};
use super::bounds::SkinGroups;
use super::model::{HandModel, HandModelError, NUM_POSE_FEATURES, pose_features};
use super::params::HandParams;
use super::skeleton::{KEYPOINTS, KeypointSource, NUM_JOINTS, NUM_KEYPOINTS, NUM_PARAMS, NUM_POSE, PARENTS};
use crate::so3;

/// A hand with its shape fixed: rest vertices and joints, ready to pose.
#[derive(Clone, Debug)]
pub struct Hand {
    model: HandModel,
    rest_vertices: Vec<DVec3>,
    rest_joints: [DVec3; NUM_JOINTS],
    frames: AnatomicalFrames,
    skin_groups: Option<SkinGroups>,
}

/// The derivative of one point with respect to the 51 hand parameters: column `i` is
/// `d point / d param_i` ([`HandParams::to_array`] order).
pub type PointJacobian = [DVec3; NUM_PARAMS];

impl Hand {
    /// The open hand (no shape coefficients).
    pub fn open() -> Self {
        HandModel::open()
            .shaped(&[])
            .expect("the open hand takes no shape coefficients")
    }

    /// The model this hand was shaped from.
    pub fn model(&self) -> &HandModel {
        &self.model
    }

    /// Rest (flat-pose) vertices, metres, in the model frame.
    pub fn rest_vertices(&self) -> &[DVec3] {
        &self.rest_vertices
    }

    /// Rest joint centres, metres, in the model frame.
    pub fn rest_joints(&self) -> &[DVec3; NUM_JOINTS] {
        &self.rest_joints
    }

    /// The (twist, spread, bend) frames of this hand's finger joints.
    pub fn anatomical_frames(&self) -> &AnatomicalFrames {
        &self.frames
    }

    /// Number of vertices.
    pub fn num_vertices(&self) -> usize {
        self.rest_vertices.len()
    }

    /// The vertices grouped for bounds without skinning ([`SkinGroups::new`], made with
    /// the hand); `None` where the bound does not hold.
    pub fn skin_groups(&self) -> Option<&SkinGroups> {
        self.skin_groups.as_ref()
    }

    /// Poses the hand: joint transforms only; vertices are skinned on request.
    pub fn pose(&self, params: &HandParams) -> PosedHand<'_> {
        // Filled in place: arrays built apart and moved in cost copies of kilobytes.
        let mut out = PosedHand {
            hand: self,
            params: *params,
            local: [DMat3::IDENTITY; NUM_JOINTS],
            world_rot: [DMat3::IDENTITY; NUM_JOINTS],
            joints: [DVec3::ZERO; NUM_JOINTS],
            omega: [DMat3::IDENTITY; NUM_JOINTS],
            dof_axes: [DVec3::ZERO; NUM_DOFS],
            features: None,
        };
        out.repose(params);
        out
    }
}

impl HandModel {
    /// Fixes the shape: `betas` are MANO's shape coefficients (none for the open hand;
    /// fewer than the model has are padded with zeros).
    pub fn shaped(&self, betas: &[f64]) -> Result<Hand, HandModelError> {
        let (rest_vertices, rest_joints) = self.shape(betas)?;
        let tips = self.tip_vertices().map(|v| rest_vertices[v as usize]);
        let mut hand = Hand {
            model: self.clone(),
            frames: AnatomicalFrames::from_rest(&rest_joints, &tips),
            rest_vertices,
            rest_joints,
            skin_groups: None,
        };
        hand.skin_groups = SkinGroups::new(&hand);
        Ok(hand)
    }
}

/// A posed hand: world joint transforms, with skinning and derivatives on demand.
#[derive(Clone, Debug)]
pub struct PosedHand<'a> {
    hand: &'a Hand,
    params: HandParams,
    local: [DMat3; NUM_JOINTS],
    world_rot: [DMat3; NUM_JOINTS],
    joints: [DVec3; NUM_JOINTS],
    /// World angular velocity of joint k's frame per unit change of its three pose numbers.
    omega: [DMat3; NUM_JOINTS],
    /// World rotation axis of each anatomical degree of freedom (its joint's `omega`
    /// times its axis): the derivative by a DOF is this axis crossed with the lever.
    dof_axes: [DVec3; NUM_DOFS],
    features: Option<[f64; NUM_POSE_FEATURES]>,
}

impl PosedHand<'_> {
    /// Poses the same hand again at `params`, in place: what [`Hand::pose`] makes, to the
    /// bit, without building and moving a new one (kilobytes of joint frames).
    pub fn repose(&mut self, params: &HandParams) {
        let hand = self.hand;
        self.params = *params;
        for (k, parent) in PARENTS.iter().enumerate() {
            let theta = params.joint(k);
            let (rotation, left_jacobian) = so3::exp_and_left_jacobian(theta);
            self.local[k] = rotation;
            let (parent_rot, position) = match *parent {
                None => (DMat3::IDENTITY, params.wrist),
                Some(p) => (
                    self.world_rot[p],
                    self.joints[p] + self.world_rot[p] * (hand.rest_joints[k] - hand.rest_joints[p]),
                ),
            };
            self.world_rot[k] = parent_rot * rotation;
            self.joints[k] = position;
            self.omega[k] = parent_rot * left_jacobian;
        }
        self.features = hand.model.data.pose_dirs.is_some().then(|| pose_features(&self.local));
        for (dof, axis_out) in self.dof_axes.iter_mut().enumerate() {
            let (joint, axis) = hand.frames.dof_axis(dof);
            *axis_out = self.omega[joint] * axis;
        }
    }

    /// The hand this is a pose of.
    pub fn hand(&self) -> &Hand {
        self.hand
    }

    /// The parameters this pose was made from.
    pub fn params(&self) -> &HandParams {
        &self.params
    }

    /// World positions of the 16 joints.
    pub fn joints(&self) -> &[DVec3; NUM_JOINTS] {
        &self.joints
    }

    /// World rotation of each joint's frame (`world_from_joint` without translation).
    pub fn joint_rotations(&self) -> &[DMat3; NUM_JOINTS] {
        &self.world_rot
    }

    /// Joint `k`'s rotation relative to its parent (the Rodrigues matrix of its
    /// axis-angle vector).
    pub fn local_rotation(&self, k: usize) -> DMat3 {
        self.local[k]
    }

    /// Maps a rest-pose point rigidly attached to joint `k`'s bone into the world.
    pub fn world_from_rest(&self, k: usize, rest_point: DVec3) -> DVec3 {
        self.world_rot[k] * (rest_point - self.hand.rest_joints[k]) + self.joints[k]
    }

    /// Vertex `i` before skinning: the rest vertex plus its pose correctives.
    fn corrected_rest_vertex(&self, i: usize) -> DVec3 {
        let rest = self.hand.rest_vertices[i];
        match (&self.features, &self.hand.model.data.pose_dirs) {
            (Some(features), Some(dirs)) => {
                let mut v = rest;
                for axis in 0..3 {
                    let row = &dirs[(i * 3 + axis) * NUM_POSE_FEATURES..][..NUM_POSE_FEATURES];
                    v[axis] += row.iter().zip(features).map(|(a, b)| a * b).sum::<f64>();
                }
                v
            }
            _ => rest,
        }
    }

    /// World position of vertex `i`.
    pub fn vertex(&self, i: usize) -> DVec3 {
        let x = self.corrected_rest_vertex(i);
        self.hand
            .model
            .skin()
            .vertex(i)
            .iter()
            .map(|(j, w)| self.world_from_rest(*j as usize, x) * *w)
            .sum()
    }

    /// World positions of all vertices.
    pub fn vertices(&self) -> Vec<DVec3> {
        (0..self.hand.num_vertices()).map(|i| self.vertex(i)).collect()
    }

    /// The 21 keypoints in the paper's order (see [`KEYPOINTS`]).
    pub fn keypoints(&self) -> [DVec3; NUM_KEYPOINTS] {
        let tips = self.hand.model.tip_vertices();
        KEYPOINTS.map(|source| match source {
            KeypointSource::Joint(k) => self.joints[k],
            KeypointSource::Tip(f) => self.vertex(tips[f.index()] as usize),
        })
    }

    /// The derivative of vertex `i`'s world position with respect to the 51 parameters.
    pub fn vertex_jacobian(&self, i: usize, out: &mut PointJacobian) {
        self.vertex_and_jacobian(i, out);
    }

    /// Vertex `i`'s world position and (into `out`) its derivative: one skinning pass for
    /// both, for solvers that need the two together.
    pub fn vertex_and_jacobian(&self, i: usize, out: &mut PointJacobian) -> DVec3 {
        out.fill(DVec3::ZERO);
        let mut lever = [DVec3::ZERO; NUM_JOINTS];
        let (position, weight_sum) = self.skinned_levers(i, &mut lever);
        for k in 0..NUM_JOINTS {
            if lever[k] != DVec3::ZERO {
                for c in 0..3 {
                    out[3 * k + c] = self.omega[k].col(c).cross(lever[k]);
                }
            }
        }
        for c in 0..3 {
            out[NUM_POSE + c][c] = weight_sum;
        }
        self.add_corrective_jacobian(i, self.hand.model.skin().vertex(i), out);
        position
    }

    /// Vertex `i`'s world position, its skin weights' sum and, per joint `k`, the lever
    /// about which rotating `k` moves it (added into `lever`, zero on entry): for each
    /// joint above a weighted bone `j`, rotating it moves `j`'s share of the vertex about
    /// its centre, so `d v = omega_k d theta_k x sum_j w_j (v_j - p_k)`. The levers are
    /// written in place: returned, they cost a copy per call.
    fn skinned_levers(&self, i: usize, lever: &mut [DVec3; NUM_JOINTS]) -> (DVec3, f64) {
        let x = self.corrected_rest_vertex(i);
        let mut weight_sum = 0.0;
        let mut position = DVec3::ZERO;
        for (j, w) in self.hand.model.skin().vertex(i) {
            let j = *j as usize;
            let posed = self.world_from_rest(j, x);
            weight_sum += w;
            position += posed * *w;
            let mut k = Some(j);
            while let Some(kk) = k {
                lever[kk] += (posed - self.joints[kk]) * *w;
                k = PARENTS[kk];
            }
        }
        (position, weight_sum)
    }

    /// Vertex `i`'s world position and (into `out`) its derivative with respect to the
    /// anatomical parameters, only the columns that move it: what
    /// [`AnatomicalFrames::chain_jacobian`] of [`Self::vertex_and_jacobian`] gives, without
    /// the 51 MANO columns in between. A model with pose correctives moves every vertex
    /// with every joint, so there all 26 columns are kept.
    pub fn vertex_and_anatomical_jacobian(&self, i: usize, out: &mut SparseJacobian) -> DVec3 {
        if self.features.is_some() {
            let mut mano = [DVec3::ZERO; NUM_PARAMS];
            let position = self.vertex_and_jacobian(i, &mut mano);
            *out = SparseJacobian::from_dense(&self.hand.frames.chain_jacobian(&mano));
            return position;
        }
        let mut lever = [DVec3::ZERO; NUM_JOINTS];
        let (position, weight_sum) = self.skinned_levers(i, &mut lever);
        self.anatomical_columns(&lever, weight_sum, out);
        position
    }

    /// Joint `k`'s derivative with respect to the anatomical parameters (into `out`),
    /// only the columns of the joints above it.
    pub fn joint_anatomical_jacobian(&self, k: usize, out: &mut SparseJacobian) {
        let mut lever = [DVec3::ZERO; NUM_JOINTS];
        let mut a = PARENTS[k];
        while let Some(anc) = a {
            lever[anc] = self.joints[k] - self.joints[anc];
            a = PARENTS[anc];
        }
        self.anatomical_columns(&lever, 1.0, out);
    }

    /// The columns of a point moved about each joint `k` by `lever[k]` (zero: not at
    /// all) and translated with the wrist times `weight_sum`.
    fn anatomical_columns(&self, lever: &[DVec3; NUM_JOINTS], weight_sum: f64, out: &mut SparseJacobian) {
        out.clear();
        for c in 0..3 {
            out.push(c, self.omega[0].col(c).cross(lever[0]));
        }
        for c in 0..3 {
            let mut d = DVec3::ZERO;
            d[c] = weight_sum;
            out.push(3 + c, d);
        }
        for (dof, (joint, _)) in DOFS.iter().enumerate() {
            if lever[*joint] != DVec3::ZERO {
                out.push(6 + dof, self.dof_axes[dof].cross(lever[*joint]));
            }
        }
    }

    /// Adds the pose blend shapes' share of the derivative: the corrective offset of a
    /// vertex depends on each joint's rotation matrix and is then skinned.
    fn add_corrective_jacobian(&self, i: usize, skin: &[(u8, f64)], out: &mut PointJacobian) {
        let Some(dirs) = &self.hand.model.data.pose_dirs else {
            return;
        };
        let skin_rot: DMat3 = skin
            .iter()
            .map(|(j, w)| self.world_rot[*j as usize] * *w)
            .fold(DMat3::ZERO, |a, b| a + b);
        let rows: [&[f64]; 3] =
            std::array::from_fn(|axis| &dirs[(i * 3 + axis) * NUM_POSE_FEATURES..][..NUM_POSE_FEATURES]);
        for k in 1..NUM_JOINTS {
            let jl = so3::left_jacobian(self.params.joint(k));
            for c in 0..3 {
                // d R_k = skew(J_l e_c) R_k in the parent frame.
                let d_rot = so3::skew(jl.col(c)) * self.local[k];
                let mut d_rest = DVec3::ZERO;
                for (axis, row) in rows.iter().enumerate() {
                    let mut s = 0.0;
                    for r in 0..3 {
                        for cc in 0..3 {
                            s += row[9 * (k - 1) + 3 * r + cc] * d_rot.col(cc)[r];
                        }
                    }
                    d_rest[axis] = s;
                }
                out[3 * k + c] += skin_rot * d_rest;
            }
        }
    }

    /// The derivative of joint `k`'s world position with respect to the 51 parameters.
    pub fn joint_jacobian(&self, k: usize, out: &mut PointJacobian) {
        out.fill(DVec3::ZERO);
        let p = self.joints[k];
        let mut a = PARENTS[k];
        while let Some(anc) = a {
            let lever = p - self.joints[anc];
            for c in 0..3 {
                out[3 * anc + c] = self.omega[anc].col(c).cross(lever);
            }
            a = PARENTS[anc];
        }
        for c in 0..3 {
            out[NUM_POSE + c][c] = 1.0;
        }
    }

    /// The derivatives of the 21 keypoints with respect to the 51 parameters.
    pub fn keypoint_jacobians(&self) -> Box<[PointJacobian; NUM_KEYPOINTS]> {
        let mut out = Box::new([[DVec3::ZERO; NUM_PARAMS]; NUM_KEYPOINTS]);
        let tips = self.hand.model.tip_vertices();
        for (slot, source) in KEYPOINTS.iter().enumerate() {
            match source {
                KeypointSource::Joint(k) => self.joint_jacobian(*k, &mut out[slot]),
                KeypointSource::Tip(f) => self.vertex_jacobian(tips[f.index()] as usize, &mut out[slot]),
            }
        }
        out
    }
}
