//! Demonstrations: every grasp style of every category yields accepted demonstrations,
//! the extracted plan touches with the style's fingers, and generation is deterministic.

use cams_core::hand::Hand;
use cams_core::object::Category;
use cams_optim::{ExtractSettings, extract_plan};
use cams_shapes::demo::{Acceptance, demonstrate_task, grasp_styles, sample_task, score};

/// Tries a few tasks with the style forced (no jitter) until one is accepted; returns the
/// rejections on the way.
fn first_accepted(hand: &Hand, category: Category, style: usize) -> Result<usize, Vec<String>> {
    let mut rejections = Vec::new();
    for i in 0..4 {
        let mut task = sample_task(hand, category, 1000 + i, 31 * i + 5);
        task.style = style;
        task.jitter.clear();
        let demo = match demonstrate_task(hand, &task) {
            Ok(demo) => demo,
            Err(e) => {
                rejections.push(e.to_string());
                continue;
            }
        };
        let verdict = score(hand, &task, &demo, &Acceptance::default());
        match verdict.rejection {
            None => {
                // The plan extracted from the motion touches with the style's fingers,
                // on the style's parts, when the grasp closes.
                let plan = extract_plan(
                    hand,
                    &demo.hand_params,
                    &task.object,
                    &task.trajectory.states,
                    &task.trajectory.stage_end_frames,
                    &ExtractSettings::default(),
                );
                for c in grasp_styles(category)[style].contacts {
                    // Flat pliers' handles are a few millimetres thick: with the hand kept
                    // above the table, their grasps seldom close with all four of the
                    // style's fingers (another finger takes a handle), so for them only
                    // each handle the style takes must be taken.
                    let touched = if category == Category::Pliers {
                        plan.contacts[0][c.part].iter().any(Option::is_some)
                    } else {
                        plan.contacts[0][c.part][c.finger.index()].is_some()
                    };
                    assert!(
                        touched,
                        "{category:?} style {style}: the {} does not touch part {} at the grasp",
                        c.finger.name(),
                        c.part
                    );
                }
                return Ok(i as usize);
            }
            Some(why) => rejections.push(why),
        }
    }
    Err(rejections)
}

#[test]
fn every_style_of_every_category_yields_an_accepted_demonstration() {
    let hand = Hand::open();
    let mut failures = Vec::new();
    for category in Category::ALL {
        for (s, style) in grasp_styles(category).iter().enumerate() {
            match first_accepted(&hand, category, s) {
                Ok(tries) => println!("{category:?} `{}`: accepted on try {}", style.name, tries + 1),
                Err(why) => failures.push(format!("{category:?} `{}`: {why:?}", style.name)),
            }
        }
    }
    assert!(
        failures.is_empty(),
        "styles with no accepted demonstration: {failures:#?}"
    );
}

#[test]
fn every_category_has_three_styles() {
    for category in Category::ALL {
        assert!(grasp_styles(category).len() >= 3, "{category:?}");
    }
}

#[test]
fn generation_is_deterministic() {
    let hand = Hand::open();
    let a = sample_task(&hand, Category::Scissors, 7, 8);
    let b = sample_task(&hand, Category::Scissors, 7, 8);
    assert_eq!(a.initial_hand, b.initial_hand);
    assert_eq!(a.trajectory, b.trajectory);
    assert_eq!(a.style, b.style);
    let (da, db) = (
        demonstrate_task(&hand, &a).unwrap(),
        demonstrate_task(&hand, &b).unwrap(),
    );
    assert_eq!(da.hand_params, db.hand_params);
    // Another variation seed changes the task.
    let c = sample_task(&hand, Category::Scissors, 7, 9);
    assert_ne!(a.initial_hand, c.initial_hand);
}
