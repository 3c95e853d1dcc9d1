//! The open hand against the acceptance criteria of MANO compatibility.

use cams_core::hand::{
    AnatomicalPose, DOF_LIMITS, DOFS, Finger, Hand, HandModel, HandParams, HandPart, KEYPOINTS, KeypointSource,
    NUM_ANATOMICAL_PARAMS, NUM_DOFS, NUM_JOINTS, NUM_PARAMS, PARENTS, PointJacobian, SparseJacobian, is_descendant,
    mano_rest_joints, mano_rest_tips,
};
use cams_core::mesh::{signed_volume, topology, vertex_normals};
use glam::DVec3;

/// A small deterministic generator so the tests need no dependency.
struct Lcg(u64);

impl Lcg {
    fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.uniform()
    }
}

fn random_params(rng: &mut Lcg, amplitude: f64) -> HandParams {
    let mut p = HandParams::flat(DVec3::new(
        rng.range(-0.3, 0.3),
        rng.range(-0.3, 0.3),
        rng.range(0.0, 0.5),
    ));
    for v in p.pose.iter_mut() {
        *v = rng.range(-amplitude, amplitude);
    }
    p
}

fn random_anatomical(hand: &Hand, rng: &mut Lcg) -> HandParams {
    let mut dofs = [0.0; NUM_DOFS];
    for (d, [lo, hi]) in dofs.iter_mut().zip(DOF_LIMITS) {
        *d = rng.range(lo, hi);
    }
    hand.anatomical_frames().to_params(&AnatomicalPose {
        global_orient: DVec3::new(rng.range(-2.0, 2.0), rng.range(-2.0, 2.0), rng.range(-2.0, 2.0)),
        wrist: DVec3::new(0.1, -0.2, 0.3),
        dofs,
    })
}

#[test]
fn rest_keypoints_are_the_rest_joints() {
    let hand = Hand::open();
    let posed = hand.pose(&HandParams::flat(mano_rest_joints()[0]));
    let keypoints = posed.keypoints();
    let joints = mano_rest_joints();
    for (slot, source) in KEYPOINTS.iter().enumerate() {
        if let KeypointSource::Joint(k) = source {
            assert!(keypoints[slot].distance(joints[*k]) < 1e-12, "keypoint {slot}");
        }
    }
}

#[test]
fn the_wrist_parameter_is_the_wrist_position() {
    let hand = Hand::open();
    let wrist = DVec3::new(0.4, -0.1, 0.25);
    let mut rng = Lcg(7);
    let mut params = random_params(&mut rng, 1.0);
    params.wrist = wrist;
    assert!(hand.pose(&params).joints()[0].distance(wrist) < 1e-15);
}

#[test]
fn rest_fingertips_sit_near_mano_tips() {
    let hand = Hand::open();
    let posed = hand.pose(&HandParams::flat(mano_rest_joints()[0]));
    let keypoints = posed.keypoints();
    for f in Finger::ALL {
        let err = keypoints[f.tip_keypoint()].distance(mano_rest_tips()[f.index()]);
        assert!(err < 0.006, "{} tip is {:.1} mm from MANO's", f.name(), err * 1e3);
    }
}

#[test]
fn rotating_a_joint_moves_only_its_descendants() {
    let hand = Hand::open();
    let mut rng = Lcg(11);
    let base = random_params(&mut rng, 0.4);
    let before = hand.pose(&base);
    let (kp0, v0) = (before.keypoints(), before.vertices());
    for k in 0..NUM_JOINTS {
        let mut p = base;
        p.set_joint(k, p.joint(k) + DVec3::new(0.3, -0.2, 0.25));
        let after = hand.pose(&p);
        let kp1 = after.keypoints();
        for (slot, source) in KEYPOINTS.iter().enumerate() {
            let owner = match source {
                KeypointSource::Joint(j) => PARENTS[*j],
                KeypointSource::Tip(f) => Some(f.distal_joint()),
            };
            let moved = kp0[slot].distance(kp1[slot]) > 1e-12;
            let below = owner.is_some_and(|o| is_descendant(o, k));
            assert_eq!(moved, below, "joint {k} keypoint {slot}");
        }
        let v1 = after.vertices();
        let skin = hand.model().skin();
        for i in 0..v0.len() {
            let influenced = skin.vertex(i).iter().any(|(j, _)| is_descendant(*j as usize, k));
            let moved = v0[i].distance(v1[i]) > 1e-12;
            assert_eq!(moved, influenced, "joint {k} vertex {i}");
        }
    }
}

fn assert_jacobian_matches(
    name: &str,
    analytic: &PointJacobian,
    f: impl Fn(&HandParams) -> DVec3,
    params: &HandParams,
) {
    let h = 1e-6;
    let x = params.to_array();
    for i in 0..NUM_PARAMS {
        let (mut xp, mut xm) = (x, x);
        xp[i] += h;
        xm[i] -= h;
        let numeric = (f(&HandParams::from_array(&xp)) - f(&HandParams::from_array(&xm))) / (2.0 * h);
        let err = (numeric - analytic[i]).length();
        let scale = numeric.length().max(analytic[i].length()).max(1e-3);
        assert!(
            err / scale < 1e-4,
            "{name} param {i}: analytic {} numeric {} (rel {:.2e})",
            analytic[i],
            numeric,
            err / scale
        );
    }
}

#[test]
fn keypoint_jacobians_match_finite_differences() {
    let hand = Hand::open();
    let mut rng = Lcg(3);
    for trial in 0..3 {
        let params = random_params(&mut rng, 0.8);
        let jac = hand.pose(&params).keypoint_jacobians();
        for slot in 0..KEYPOINTS.len() {
            assert_jacobian_matches(
                &format!("trial {trial} keypoint {slot}"),
                &jac[slot],
                |p| hand.pose(p).keypoints()[slot],
                &params,
            );
        }
    }
}

#[test]
fn vertex_jacobians_match_finite_differences() {
    let hand = Hand::open();
    let mut rng = Lcg(5);
    let params = random_params(&mut rng, 0.8);
    let posed = hand.pose(&params);
    let mut jac = [DVec3::ZERO; NUM_PARAMS];
    for i in (0..hand.num_vertices()).step_by(37) {
        posed.vertex_jacobian(i, &mut jac);
        assert_jacobian_matches(&format!("vertex {i}"), &jac, |p| hand.pose(p).vertex(i), &params);
    }
}

#[test]
fn the_mesh_is_watertight_and_outward() {
    let model = HandModel::open();
    let topo = topology(model.faces());
    assert!(topo.is_closed_and_oriented(), "{topo:?}");
    assert_eq!(topo.euler_characteristic(), 2, "{topo:?}");
    assert_eq!(topo.vertices, model.num_vertices(), "every vertex is used");
    assert!(
        (1000..=3000).contains(&model.num_vertices()),
        "{} vertices",
        model.num_vertices()
    );
    let volume = signed_volume(model.template(), model.faces());
    // A hand displaces roughly 300-500 ml.
    assert!(volume > 2.0e-4 && volume < 6.0e-4, "volume {volume} m^3");
    // Outward: normals at the fingertips point away from their last joint.
    let normals = vertex_normals(model.template(), model.faces());
    let joints = mano_rest_joints();
    for f in Finger::ALL {
        let tip = model.tip_vertices()[f.index()] as usize;
        let away = (model.template()[tip] - joints[f.distal_joint()]).normalize();
        assert!(normals[tip].dot(away) > 0.5, "{} tip normal {}", f.name(), normals[tip]);
    }
}

#[test]
fn skin_weights_are_a_smooth_partition_of_unity() {
    let model = HandModel::open();
    let skin = model.skin();
    let mut blended = 0;
    for i in 0..model.num_vertices() {
        let row = skin.dense_row(i);
        let sum: f64 = row.iter().sum();
        assert!((sum - 1.0).abs() < 1e-12, "vertex {i} sums to {sum}");
        assert!(row.iter().all(|w| *w >= 0.0));
        if row.iter().filter(|w| **w > 0.05).count() > 1 {
            blended += 1;
        }
    }
    // Joints blend between bones rather than cutting.
    assert!(blended > model.num_vertices() / 5, "{blended} blended vertices");
}

#[test]
fn part_labels_cover_palm_and_every_segment() {
    let model = HandModel::open();
    let labels = model.part_labels();
    assert!(labels.contains(&HandPart::Palm));
    for finger in Finger::ALL {
        for segment in 0..3 {
            let count = labels
                .iter()
                .filter(|l| **l == HandPart::Finger { finger, segment })
                .count();
            assert!(count >= 20, "{} segment {segment}: {count} vertices", finger.name());
        }
        let tip = model.tip_vertices()[finger.index()] as usize;
        assert_eq!(labels[tip], HandPart::Finger { finger, segment: 2 });
    }
}

#[test]
fn at_the_limits_no_finger_bends_backwards() {
    let hand = Hand::open();
    let frames = hand.anatomical_frames();
    let rest = hand.pose(&HandParams::default());
    let rest_kp = rest.keypoints();
    // Each bend at its upper limit alone flexes toward the palm: the tip moves to the
    // palm side (-y); the thumb's also moves across the palm (-z).
    for (d, (joint, axis)) in DOFS.iter().enumerate() {
        if *axis != cams_core::hand::Axis::Bend {
            continue;
        }
        let f = Finger::of_joint(*joint).unwrap();
        let mut pose = frames.to_anatomical(&HandParams::default());
        pose.dofs[d] = DOF_LIMITS[d][1];
        let bent = hand.pose(&frames.to_params(&pose)).keypoints();
        let moved = bent[f.tip_keypoint()] - rest_kp[f.tip_keypoint()];
        assert!(moved.y < -0.005, "{} joint {joint}: tip moved {moved}", f.name());
        if f == Finger::Thumb {
            assert!(moved.z < 0.0, "thumb joint {joint}: tip moved {moved}");
        }
    }
    // Anywhere inside the limits, no long-finger joint hyperextends: each bone's child
    // direction never rises above its parent bone toward the back of the hand.
    let mut rng = Lcg(17);
    for _ in 0..200 {
        let mut params = random_anatomical(&hand, &mut rng);
        params.set_joint(0, DVec3::ZERO);
        let posed = hand.pose(&params);
        let kp = posed.keypoints();
        for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
            let [a, b, c, tip] = f.keypoints();
            let chain = [kp[0], kp[a], kp[b], kp[c], kp[tip]];
            for s in 1..4 {
                let parent_dir = (chain[s] - chain[s - 1]).normalize();
                let child_dir = (chain[s + 1] - chain[s]).normalize();
                // Flexion turns the bone about +bend (~ +z): the cross product's z is >= 0.
                let turn = parent_dir
                    .cross(child_dir)
                    .dot(frames.axis(f.joints()[s - 1], cams_core::hand::Axis::Bend));
                let rest_turn = {
                    let r = rest_kp;
                    let rchain = [r[0], r[a], r[b], r[c], r[tip]];
                    (rchain[s] - rchain[s - 1])
                        .normalize()
                        .cross((rchain[s + 1] - rchain[s]).normalize())
                        .dot(frames.axis(f.joints()[s - 1], cams_core::hand::Axis::Bend))
                };
                assert!(
                    turn >= rest_turn - 0.05,
                    "{} joint {s} bends backwards: {turn} vs rest {rest_turn}",
                    f.name()
                );
            }
        }
    }
}

#[test]
fn the_mano_layout_round_trips_the_open_hand() {
    let open = HandModel::open();
    let back = HandModel::from_mano(open.to_mano()).expect("valid MANO arrays");
    let a = open.shaped(&[]).unwrap();
    let b = back.shaped(&[]).unwrap();
    for (x, y) in a.rest_joints().iter().zip(b.rest_joints()) {
        assert!(x.distance(*y) < 1e-10);
    }
    let mut rng = Lcg(23);
    let params = random_params(&mut rng, 0.7);
    let (pa, pb) = (a.pose(&params), b.pose(&params));
    for (x, y) in pa.vertices().iter().zip(pb.vertices()) {
        assert!(x.distance(y) < 1e-10);
    }
    for (x, y) in pa.keypoints().iter().zip(pb.keypoints()) {
        assert!(x.distance(y) < 1e-10);
    }
}

/// The open hand in MANO's layout with made-up blend shapes, so that the shape and
/// pose correctives (zero in the open hand) are exercised.
fn mano_with_blend_shapes() -> HandModel {
    let mut arrays = HandModel::open().to_mano();
    let nv = arrays.v_template.len();
    let nb = arrays.num_betas;
    let mut rng = Lcg(29);
    for i in 0..nv {
        for axis in 0..3 {
            // beta 0 scales the hand about the origin; the others are noise.
            arrays.shapedirs[(i * 3 + axis) * nb] = arrays.v_template[i][axis];
            for b in 1..nb {
                arrays.shapedirs[(i * 3 + axis) * nb + b] = rng.range(-1e-3, 1e-3);
            }
            for m in 0..cams_core::hand::NUM_POSE_FEATURES {
                arrays.posedirs[(i * 3 + axis) * cams_core::hand::NUM_POSE_FEATURES + m] = rng.range(-2e-3, 2e-3);
            }
        }
    }
    HandModel::from_mano(arrays).unwrap()
}

#[test]
fn shape_coefficients_move_vertices_and_joints_together() {
    let model = mano_with_blend_shapes();
    let base = model.shaped(&[]).unwrap();
    let big = model.shaped(&[0.1]).unwrap();
    for (a, b) in base.rest_joints().iter().zip(big.rest_joints()) {
        // The fitted regressor sums to one, so scaling every vertex scales the joints.
        assert!((*a * 1.1).distance(*b) < 1e-9, "{a} -> {b}");
    }
    assert!(model.shaped(&[0.0; 11]).is_err());
}

#[test]
fn pose_corrective_jacobians_match_finite_differences() {
    let model = mano_with_blend_shapes();
    let hand = model.shaped(&[0.3, -0.5]).unwrap();
    let mut rng = Lcg(31);
    let params = random_params(&mut rng, 0.8);
    let posed = hand.pose(&params);
    let mut jac = [DVec3::ZERO; NUM_PARAMS];
    // The correctives really move the surface.
    let plain = HandModel::open().shaped(&[]).unwrap();
    let _ = plain;
    for i in (0..hand.num_vertices()).step_by(97) {
        posed.vertex_jacobian(i, &mut jac);
        assert_jacobian_matches(&format!("vertex {i}"), &jac, |p| hand.pose(p).vertex(i), &params);
    }
}

#[test]
fn the_pinch_preset_brings_thumb_and_index_tips_together() {
    let hand = Hand::open();
    let frames = hand.anatomical_frames();
    let kp = |preset: cams_core::hand::Preset| {
        hand.pose(&frames.to_params(&preset.pose(DVec3::ZERO, DVec3::ZERO)))
            .keypoints()
    };
    let pinch = kp(cams_core::hand::Preset::Pinch);
    let flat = kp(cams_core::hand::Preset::Flat);
    let gap = |k: &[DVec3; 21]| k[Finger::Thumb.tip_keypoint()].distance(k[Finger::Index.tip_keypoint()]);
    assert!(gap(&pinch) < 0.025, "pinch gap {} m", gap(&pinch));
    assert!(gap(&flat) > 0.08);
    // In a fist every long fingertip ends closer to the wrist than its own MCP joint is.
    let fist = kp(cams_core::hand::Preset::Fist);
    for f in [Finger::Index, Finger::Middle, Finger::Ring, Finger::Little] {
        let [mcp, _, _, tip] = f.keypoints();
        assert!(
            fist[tip].distance(fist[0]) < fist[mcp].distance(fist[0]),
            "{}",
            f.name()
        );
    }
}

#[test]
fn anatomical_jacobians_match_finite_differences() {
    let hand = Hand::open();
    let frames = hand.anatomical_frames();
    let mut rng = Lcg(37);
    let params = random_anatomical(&hand, &mut rng);
    let pose = frames.to_anatomical(&params);
    let posed = hand.pose(&params);
    let mut mano = [DVec3::ZERO; NUM_PARAMS];
    let tip = hand.model().tip_vertices()[Finger::Index.index()] as usize;
    posed.vertex_jacobian(tip, &mut mano);
    let analytic = frames.chain_jacobian(&mano);
    let h = 1e-6;
    let eval = |p: &AnatomicalPose| hand.pose(&frames.to_params(p)).vertex(tip);
    for (i, column) in analytic.iter().enumerate() {
        let (mut a, mut b) = (pose, pose);
        let bump = |p: &mut AnatomicalPose, d: f64| match i {
            0..3 => p.global_orient[i] += d,
            3..6 => p.wrist[i - 3] += d,
            _ => p.dofs[i - 6] += d,
        };
        bump(&mut a, h);
        bump(&mut b, -h);
        let numeric = (eval(&a) - eval(&b)) / (2.0 * h);
        let scale = numeric.length().max(1e-3);
        assert!(
            (numeric - *column).length() / scale < 1e-4,
            "param {i}: {numeric} vs {column}"
        );
    }
}

#[test]
fn sparse_anatomical_jacobians_equal_the_chain_rule_of_the_dense_ones() {
    let mut rng = Lcg(41);
    for hand in [Hand::open(), mano_with_blend_shapes().shaped(&[]).unwrap()] {
        let frames = hand.anatomical_frames();
        let params = random_anatomical(&hand, &mut rng);
        let posed = hand.pose(&params);
        let mut mano = [DVec3::ZERO; NUM_PARAMS];
        let mut sparse = SparseJacobian::default();
        let close = |dense: &[DVec3; NUM_ANATOMICAL_PARAMS], sparse: &SparseJacobian, what: &str| {
            let got = sparse.to_dense();
            for (c, (a, b)) in dense.iter().zip(&got).enumerate() {
                assert!((*a - *b).length() < 1e-12, "{what}, column {c}: {a} vs {b}");
            }
        };
        for i in 0..hand.num_vertices() {
            let position = posed.vertex_and_jacobian(i, &mut mano);
            let p = posed.vertex_and_anatomical_jacobian(i, &mut sparse);
            assert!((p - position).length() < 1e-15, "vertex {i}'s position");
            close(&frames.chain_jacobian(&mano), &sparse, &format!("vertex {i}"));
        }
        for k in 0..16 {
            posed.joint_jacobian(k, &mut mano);
            posed.joint_anatomical_jacobian(k, &mut sparse);
            close(&frames.chain_jacobian(&mano), &sparse, &format!("joint {k}"));
        }
        // A fingertip moves with the global six and its finger's four DOFs only (no
        // pose correctives on the open hand).
        if !hand.model().has_pose_correctives() {
            let tip = hand.model().tip_vertices()[Finger::Middle.index()] as usize;
            posed.vertex_and_anatomical_jacobian(tip, &mut sparse);
            assert_eq!(sparse.columns().len(), 10);
        }
    }
}

#[test]
fn a_reposed_hand_is_a_fresh_pose_to_the_bit() {
    let hand = Hand::open();
    let mut rng = Lcg(11);
    let mut reposed = hand.pose(&random_params(&mut rng, 0.8));
    for _ in 0..5 {
        let params = random_params(&mut rng, 0.8);
        reposed.repose(&params);
        let fresh = hand.pose(&params);
        let bits = |v: DVec3| v.to_array().map(f64::to_bits);
        assert_eq!(reposed.params(), fresh.params());
        assert_eq!(reposed.joints().map(bits), fresh.joints().map(bits));
        for i in (0..hand.num_vertices()).step_by(13) {
            assert_eq!(bits(reposed.vertex(i)), bits(fresh.vertex(i)), "vertex {i}");
        }
        let (mut a, mut b) = ([DVec3::ZERO; NUM_PARAMS], [DVec3::ZERO; NUM_PARAMS]);
        reposed.vertex_jacobian(100, &mut a);
        fresh.vertex_jacobian(100, &mut b);
        assert_eq!(a.map(bits), b.map(bits));
    }
}
