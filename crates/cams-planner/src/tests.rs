//! Tests on a tiny configuration with synthetic plans on a generated laptop (2 parts).

use burn::prelude::*;
use cams_core::hand::HandParams;
use cams_core::object::{ArticulatedObject, Category, Rigid};
use cams_core::plan::{CamsPlan, ContactTarget, FingerEmbedding, FingerState, StagePlan};
use cams_core::rng::Rng;
use cams_core::so3;
use glam::DVec3;

use crate::data::STATE_LEN;
use crate::loss::{Batch, LossTerms};
use crate::planner::cpu;
use crate::train::loss_terms;
use crate::*;

fn tiny(num_stages: usize) -> PlannerConfig {
    PlannerConfig::new(2, num_stages)
        .with_point_widths(vec![8, 16])
        .with_condition_width(8)
        .with_encoder_widths(vec![32])
        .with_decoder_widths(vec![32])
        .with_latent(8)
}

fn laptop() -> ArticulatedObject {
    cams_shapes::generate(Category::Laptop, 3, &cams_shapes::Overrides::default())
}

/// A random plan: each finger touches each part at each transition with probability 1/2.
fn synthetic_plan(num_stages: usize, seed: u64) -> CamsPlan {
    let mut rng = Rng::new(seed);
    let mut v3 = |s: f64| DVec3::new(rng.range(-s, s), rng.range(-s, s), rng.range(-s, s));
    let contacts = (0..num_stages)
        .map(|_| {
            (0..2)
                .map(|_| {
                    std::array::from_fn(|_| {
                        (v3(1.0).x > 0.0).then(|| ContactTarget {
                            npcs: v3(0.5) + 0.5,
                            normal_npcs: v3(1.0).normalize_or(DVec3::Y),
                        })
                    })
                })
                .collect()
        })
        .collect();
    let mut state = || {
        let mut e = || FingerEmbedding {
            tip_offset: v3(0.03),
            directions: std::array::from_fn(|_| v3(1.0).normalize_or(DVec3::X)),
        };
        FingerState {
            start: e(),
            end: e(),
            contact: f64::from(u8::from(v3(1.0).x > 0.0)),
            near: 1.0,
        }
    };
    let stages = (0..num_stages)
        .map(|_| StagePlan {
            times: vec![0.0, 0.5, 1.0],
            states: (0..3)
                .map(|_| (0..2).map(|_| std::array::from_fn(|_| state())).collect())
                .collect(),
        })
        .collect();
    CamsPlan {
        num_parts: 2,
        contacts,
        stages,
    }
}

fn samples(n: usize, num_stages: usize) -> Vec<TrainingSample> {
    let object = laptop();
    let state = object.rest_state(Rigid::IDENTITY);
    let hand = HandParams::flat(DVec3::new(0.0, 0.15, 0.1));
    (0..n as u64)
        .map(|i| TrainingSample::from_plan(&object, &state, &hand, &synthetic_plan(num_stages, i), 64, i).unwrap())
        .collect()
}

fn batch(config: &PlannerConfig, samples: &[TrainingSample]) -> Batch {
    let picked: Vec<&TrainingSample> = samples.iter().collect();
    Batch::new(&picked, config, &cpu()).unwrap()
}

fn terms_of(config: &PlannerConfig, samples: &[TrainingSample]) -> LossTerms {
    loss_terms(&config.init(&cpu(), 5), &batch(config, samples), None)
}

fn scalar(t: &Tensor<1>) -> f32 {
    t.clone().into_scalar::<f32>()
}

#[test]
fn a_sample_holds_the_plans_numbers_and_the_hand_in_each_part_frame() {
    let object = laptop();
    let mut state = object.rest_state(Rigid::IDENTITY);
    state.joint_values[0] = 0.7;
    let mut hand = HandParams::flat(DVec3::new(0.05, 0.2, 0.1));
    hand.set_joint(0, DVec3::new(0.3, -0.2, 0.5));
    let plan = synthetic_plan(2, 1);
    let s = TrainingSample::from_plan(&object, &state, &hand, &plan, 100, 9).unwrap();
    s.check(2, 2).unwrap();
    assert_eq!(s.condition.points[1].len(), 100);
    assert_eq!(
        s.contacts[1][0][3][0],
        f32::from(u8::from(plan.contacts[1][0][3].is_some()))
    );
    // The control input is the hand in the part frame: moving it back by the part's world
    // pose gives the world wrist.
    for (p, pose) in object.part_poses(&state).iter().enumerate() {
        let c = &s.condition.control[p];
        let wrist = DVec3::new(c[48].into(), c[49].into(), c[50].into());
        assert!((pose.transform_point(wrist) - hand.wrist).length() < 1e-6);
        let orient = DVec3::new(c[0].into(), c[1].into(), c[2].into());
        let world = pose.rotation_matrix() * so3::exp(orient);
        assert!(world.abs_diff_eq(so3::exp(hand.global_orient()), 1e-6));
        assert_eq!(
            c[3..48],
            hand.pose[3..48].iter().map(|v| *v as f32).collect::<Vec<_>>()[..]
        );
    }
    let times = &s.stages[0].times;
    assert!(times.windows(2).all(|w| w[0] < w[1]) && times[0] >= 0.0 && times[9] <= 1.0);
    let at = plan.sample(0, f64::from(times[4]));
    assert!((s.stages[0].states[4][1][2][STATE_LEN - 2] - at[1][2].contact as f32).abs() < 1e-6);
    assert_eq!(
        s,
        TrainingSample::from_plan(&object, &state, &hand, &plan, 100, 9).unwrap()
    );
}

#[test]
fn outputs_have_the_documented_shapes_and_decode_into_a_valid_plan() {
    let config = tiny(3);
    let device = cpu();
    let model = config.init(&device, 1);
    let data = samples(3, 3);
    let picked: Vec<&TrainingSample> = data.iter().collect();
    let batch = Batch::new(&picked, &config, &device).unwrap();
    let condition = model.condition(&batch.points, batch.control.clone());
    assert_eq!(condition.dims(), [3, 16]);
    let (mu, logvar) = model.encode(condition.clone(), batch.contacts.clone(), batch.states.clone());
    assert_eq!(mu.dims(), [3, 8]);
    assert_eq!(logvar.dims(), [3, 8]);
    let decoded = model.decode(condition, mu, batch.temporal.clone());
    assert_eq!(decoded.contacts.dims(), [3, 3 * 2 * 5, 7]);
    assert_eq!(decoded.states.dims(), [3, 3 * 10, 2 * 5, 32]);

    let planner = Planner::new(config, 1);
    let plan = planner.sample(&data[0].condition, &Latent::Seed(4)).unwrap();
    plan.check(3, 2).unwrap();
    assert_eq!(plan.stages[2].times.len(), 100);
    assert!(
        plan.stages
            .iter()
            .flat_map(|s| s.states.iter().flatten().flatten())
            .all(|f| { (0.0..=1.0).contains(&f.contact) && (0.0..=1.0).contains(&f.near) })
    );
    assert_ne!(plan, planner.sample(&data[0].condition, &Latent::Seed(5)).unwrap());
    assert!(matches!(
        planner.sample(&data[0].condition, &Latent::Given(vec![0.0; 3])),
        Err(PlannerError::Shape {
            expected: 8,
            found: 3,
            ..
        })
    ));
    let mut one_part = data[0].condition.clone();
    one_part.points.pop();
    one_part.control.pop();
    assert!(planner.sample(&one_part, &Latent::Seed(0)).is_err());
}

#[test]
fn masked_terms_vanish_without_their_mask_and_follow_their_unmasked_targets() {
    let config = tiny(2);
    let data = samples(2, 2);
    // No contact anywhere: every masked term is exactly zero.
    let mut none = data.clone();
    for s in &mut none {
        s.contacts
            .iter_mut()
            .flatten()
            .flatten()
            .for_each(|row| *row = [0.0; 7]);
    }
    let t = terms_of(&config, &none);
    for term in [&t.position, &t.normal, &t.tip, &t.directions] {
        assert_eq!(scalar(term), 0.0);
    }
    assert!(scalar(&t.flags) > 0.0 && scalar(&t.kl) > 0.0);

    // Find a finger with a contact at transition 0 and one without.
    let rows = &data[0].contacts[0][0];
    let with = rows.iter().position(|r| r[0] == 1.0).unwrap();
    let without = rows.iter().position(|r| r[0] == 0.0).unwrap();
    // One prediction (the encoder sees the targets too, so keep it fixed), scored against
    // edited targets.
    let model = config.init(&cpu(), 5);
    let b = batch(&config, &data);
    let condition = model.condition(&b.points, b.control.clone());
    let (mu, logvar) = model.encode(condition.clone(), b.contacts.clone(), b.states.clone());
    let decoded = model.decode(condition, mu.clone(), b.temporal.clone());
    let score = |d: &[TrainingSample]| LossTerms::new(&decoded, &batch(&config, d), mu.clone(), logvar.clone());
    let base = score(&data);
    let changed = |edit: &dyn Fn(&mut Vec<TrainingSample>)| {
        let mut d = data.clone();
        edit(&mut d);
        score(&d)
    };
    // Contact point and normal: only where the true flag is 1.
    let t = changed(&|d| d[0].contacts[0][0][without][1..7].copy_from_slice(&[9.0; 6]));
    assert_eq!(scalar(&t.position), scalar(&base.position));
    assert_eq!(scalar(&t.normal), scalar(&base.normal));
    let t = changed(&|d| d[0].contacts[0][0][with][1] += 0.5);
    assert_ne!(scalar(&t.position), scalar(&base.position));
    assert_eq!(scalar(&t.normal), scalar(&base.normal));
    let t = changed(&|d| d[0].contacts[0][0][with][5] += 0.5);
    assert_ne!(scalar(&t.normal), scalar(&base.normal));

    // Embeddings: stage 0 has no start contact, so its start embedding never counts.
    let t = changed(&|d| d[0].stages[0].states[3][0][with][0] += 0.5);
    assert_eq!(scalar(&t.tip), scalar(&base.tip));
    // Its end embedding counts where transition 0 has the contact and the finger is near ...
    let t = changed(&|d| d[0].stages[0].states[3][0][with][15] += 0.5);
    assert_ne!(scalar(&t.tip), scalar(&base.tip));
    assert_eq!(scalar(&t.directions), scalar(&base.directions));
    let t = changed(&|d| d[0].stages[0].states[3][0][with][18] += 0.5);
    assert_ne!(scalar(&t.directions), scalar(&base.directions));
    // ... not where there is no contact ...
    let t = changed(&|d| d[0].stages[0].states[3][0][without][15..30].copy_from_slice(&[9.0; 15]));
    assert_eq!(scalar(&t.tip), scalar(&base.tip));
    assert_eq!(scalar(&t.directions), scalar(&base.directions));
    // ... nor where the finger is far (the near flag 0 drops that time only).
    let mut far = data.clone();
    far[0].stages[0].states[3][0][with][STATE_LEN - 1] = 0.0;
    let mut edited = far.clone();
    edited[0].stages[0].states[3][0][with][15] += 0.5;
    assert_eq!(scalar(&score(&edited).tip), scalar(&score(&far).tip));
}

fn quick(config: PlannerConfig, epochs: usize) -> TrainConfig {
    TrainConfig::new(config)
        .with_epochs(epochs)
        .with_batch_size(4)
        .with_learning_rate(3e-3)
        .with_kl_warmup_epochs(0)
}

#[test]
fn training_steps_reduce_the_loss_on_a_fixed_batch() {
    let data = samples(4, 2);
    let (_, history) = train(&quick(tiny(2), 40), &data, &data[..2], 1, |_| {}).unwrap();
    let first = &history.epochs[0];
    let last = history.epochs.last().unwrap();
    assert_eq!(history.epochs.len(), 40);
    assert!(last.train.total < 0.5 * first.train.total, "{first:?} -> {last:?}");
    let (v0, v1) = (first.validation.unwrap(), last.validation.unwrap());
    assert!(v1.total < v0.total, "{v0:?} -> {v1:?}");
}

#[test]
fn training_is_deterministic_per_seed_and_weights_reload_bit_identically() {
    let data = samples(4, 2);
    let dir = tempfile::tempdir().unwrap();
    let config = quick(tiny(2), 2)
        .with_checkpoint_every(1)
        .with_checkpoint_dir(Some(dir.path().join("ckpt")))
        .with_loss_plot(Some(dir.path().join("loss.png")));
    let mut seen = Vec::new();
    let (a, ha) = train(&config, &data, &data[..1], 7, |e| seen.push(e.epoch)).unwrap();
    assert_eq!(seen, [0, 1]);
    let (b, hb) = train(&quick(tiny(2), 2), &data, &data[..1], 7, |_| {}).unwrap();
    let (c, _) = train(&quick(tiny(2), 2), &data, &data[..1], 8, |_| {}).unwrap();
    let z = Latent::Seed(3);
    let plan = a.sample(&data[0].condition, &z).unwrap();
    assert_eq!(plan, b.sample(&data[0].condition, &z).unwrap());
    assert_eq!(
        ha.epochs.iter().map(|e| e.train.total).collect::<Vec<_>>(),
        hb.epochs.iter().map(|e| e.train.total).collect::<Vec<_>>()
    );
    assert_ne!(plan, c.sample(&data[0].condition, &z).unwrap());

    // Checkpoints, the configuration beside them, the picture.
    let ckpt = dir.path().join("ckpt");
    let saved = PlannerConfig::load(ckpt.join("planner.json")).unwrap();
    assert_eq!(saved, tiny(2));
    let last = Planner::load(saved, &ckpt.join("epoch-0002.bpk")).unwrap();
    assert_eq!(last.sample(&data[0].condition, &z).unwrap(), plan);
    let png = std::fs::read(dir.path().join("loss.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");

    // Save and load round trip; weights of another shape are refused clearly.
    let path = dir.path().join("planner.bpk");
    a.save(&path).unwrap();
    let back = Planner::load(tiny(2), &path).unwrap();
    assert_eq!(back.sample(&data[0].condition, &z).unwrap(), plan);
    for other in [tiny(3), tiny(2).with_decoder_widths(vec![16]), PlannerConfig::new(1, 2)] {
        let err = Planner::load(other, &path).unwrap_err();
        assert!(matches!(err, PlannerError::Weights { .. }), "{err}");
        assert!(err.to_string().contains("planner.bpk"), "{err}");
    }
    assert!(matches!(
        Planner::load(tiny(2), &dir.path().join("missing.bpk")),
        Err(PlannerError::File { .. })
    ));
}

#[test]
fn training_refuses_samples_of_another_shape() {
    let data = samples(2, 3);
    let err = train(&quick(tiny(2), 1), &data, &[], 0, |_| {}).unwrap_err();
    assert!(
        matches!(
            err,
            PlannerError::Shape {
                expected: 2,
                found: 3,
                ..
            }
        ),
        "{err}"
    );
}

#[test]
fn weights_round_trip_through_bytes_and_garbage_is_refused() {
    let data = samples(2, 2);
    let (a, _) = train(&quick(tiny(2), 1), &data, &[], 5, |_| {}).unwrap();
    let bytes = a.to_bytes().unwrap();
    let (again, _) = train(&quick(tiny(2), 1), &data, &[], 5, |_| {}).unwrap();
    assert!(
        again.to_bytes().unwrap() == bytes,
        "the same training, the same file bytes"
    );
    let origin = std::path::Path::new("in-memory.bpk");
    let back = Planner::from_bytes(tiny(2), &bytes, origin).unwrap();
    let z = Latent::Seed(11);
    assert_eq!(
        back.sample(&data[0].condition, &z).unwrap(),
        a.sample(&data[0].condition, &z).unwrap()
    );
    let err = Planner::from_bytes(tiny(2), b"not burnpack", origin).unwrap_err();
    assert!(matches!(err, PlannerError::File { .. }), "{err}");
    assert!(err.to_string().contains("in-memory.bpk"), "{err}");
}

/// Sets the first three weights of the first weight tensor it maps to NaN, +inf and -inf.
#[derive(Default)]
struct Poison {
    done: bool,
}

impl burn::module::ModuleMapper for Poison {
    fn map_float<const D: usize>(&mut self, param: burn::module::Param<Tensor<D>>) -> burn::module::Param<Tensor<D>> {
        let (id, tensor, _) = param.consume();
        let tensor = if std::mem::replace(&mut self.done, true) {
            tensor
        } else {
            let shape = tensor.shape();
            let mut values = tensor.into_data().try_into_vec::<f32>().unwrap();
            values[..3].copy_from_slice(&[f32::NAN, f32::INFINITY, f32::NEG_INFINITY]);
            Tensor::from_data(TensorData::new(values, shape), &cpu())
        };
        burn::module::Param::initialized(id, tensor)
    }
}

#[test]
fn weights_that_are_not_finite_are_counted_and_refused() {
    assert_eq!(Planner::new(tiny(2), 5).non_finite_weights(), 0);
    let poisoned = Planner::from_model(tiny(2), tiny(2).init(&cpu(), 5).map(&mut Poison::default()));
    assert_eq!(poisoned.non_finite_weights(), 3);
    let origin = std::path::Path::new("in-memory.bpk");
    let err = Planner::from_bytes(tiny(2), &poisoned.to_bytes().unwrap(), origin).unwrap_err();
    assert!(err.to_string().contains("3 weights are not finite"), "{err}");
}

#[test]
fn every_category_ships_a_planner_that_fits_its_objects() {
    for category in [
        Category::Laptop,
        Category::Bucket,
        Category::Scissors,
        Category::Pliers,
        Category::Kettle,
    ] {
        let planner = crate::shipped::planner(category).unwrap();
        let object = cams_shapes::generate(category, 1, &Default::default());
        let stages = category.info().stages.len();
        let c = planner.config();
        assert_eq!(
            (c.num_parts, c.num_stages),
            (object.parts.len(), stages),
            "{category:?}"
        );
        let start = object.rest_state(Rigid::IDENTITY);
        let hand = HandParams::flat(glam::DVec3::new(0.0, 0.15, 0.2));
        let condition = Condition::new(&object, &start, &hand, c.points_per_part, 0);
        let plan = planner.sample(&condition, &Latent::Seed(0)).unwrap();
        plan.check(stages, object.parts.len()).unwrap();
        // A trained planner puts some finger in contact at the grasp.
        assert!(
            plan.contact_fingers(0).iter().any(|f| *f),
            "{category:?}: no contact at the grasp"
        );
    }
}
