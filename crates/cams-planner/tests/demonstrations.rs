//! Real training samples: scripted demonstrations of generated instances, their plans
//! extracted from the motion, then a short training run and a sampled plan.

use cams_core::hand::Hand;
use cams_core::object::Category;
use cams_optim::{ExtractSettings, extract_plan};
use cams_planner::{Condition, Latent, PlannerConfig, TrainConfig, TrainingSample, train};
use cams_shapes::demo::{demonstrate_task, sample_task};

#[test]
fn demonstrations_train_a_planner_that_samples_valid_plans() {
    let hand = Hand::open();
    let category = Category::Laptop;
    let tasks: Vec<_> = (0..2).map(|v| sample_task(&hand, category, 11, v)).collect();
    let samples: Vec<TrainingSample> = tasks
        .iter()
        .map(|task| {
            let demo = demonstrate_task(&hand, task).unwrap();
            let plan = extract_plan(
                &hand,
                &demo.hand_params,
                &task.object,
                &task.trajectory.states,
                &task.trajectory.stage_end_frames,
                &ExtractSettings::default(),
            );
            TrainingSample::from_plan(
                &task.object,
                &task.trajectory.states[0],
                &task.initial_hand,
                &plan,
                128,
                1,
            )
            .unwrap()
        })
        .collect();
    let stages = category.info().stages.len();
    let parts = tasks[0].object.parts.len();
    for s in &samples {
        s.check(stages, parts).unwrap();
        // The demonstration grasps: some finger touches at the first transition, and its
        // target lies in the part's NPCS box.
        let touching: Vec<_> = s.contacts[0].iter().flatten().filter(|r| r[0] == 1.0).collect();
        assert!(!touching.is_empty());
        assert!(
            touching
                .iter()
                .all(|r| r[1..4].iter().all(|v| (-0.01..=1.01).contains(v)))
        );
    }
    let config = PlannerConfig::new(parts, stages)
        .with_point_widths(vec![16, 32])
        .with_encoder_widths(vec![64])
        .with_decoder_widths(vec![64]);
    let (planner, history) = train(
        &TrainConfig::new(config).with_epochs(3),
        &samples,
        &samples[..1],
        2,
        |_| {},
    )
    .unwrap();
    assert!(history.epochs.iter().all(|e| e.train.total.is_finite()));
    let task = &tasks[0];
    let condition = Condition::new(&task.object, &task.trajectory.states[0], &task.initial_hand, 128, 5);
    let plan = planner.sample(&condition, &Latent::Seed(0)).unwrap();
    plan.check(stages, parts).unwrap();
}
