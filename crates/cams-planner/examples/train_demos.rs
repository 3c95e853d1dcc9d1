//! Trains the default-sized planner on scripted demonstrations of one category and prints
//! per-epoch losses and step times (the numbers behind the README's sizes).
//!
//! `cargo run --release -p cams-planner --example train_demos -- [category] [tasks] [epochs] [out_dir]`
//! (defaults: laptop, 24 tasks of 8 instances, 40 epochs, `target/planner-demo`).

use std::time::Instant;

use cams_core::hand::Hand;
use cams_core::object::Category;
use cams_optim::{ExtractSettings, extract_plan};
use cams_planner::{PlannerConfig, TrainConfig, TrainingSample, train};
use cams_shapes::demo::{demonstrate_task, sample_task};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let category = match args.first().map(String::as_str).unwrap_or("laptop") {
        "laptop" => Category::Laptop,
        "bucket" => Category::Bucket,
        "scissors" => Category::Scissors,
        "pliers" => Category::Pliers,
        "kettle" => Category::Kettle,
        other => return Err(format!("unknown category `{other}`").into()),
    };
    let tasks: u64 = args.get(1).map_or(Ok(24), |s| s.parse())?;
    let epochs: usize = args.get(2).map_or(Ok(40), |s| s.parse())?;
    let out = std::path::PathBuf::from(args.get(3).map_or("target/planner-demo", String::as_str));
    std::fs::create_dir_all(&out)?;

    let hand = Hand::open();
    let started = Instant::now();
    let mut samples = Vec::new();
    let mut validation = Vec::new();
    for v in 0..tasks {
        // Eight instances; the last one is held out.
        let instance = v % 8;
        let task = sample_task(&hand, category, instance, v);
        let Ok(demo) = demonstrate_task(&hand, &task) else {
            continue;
        };
        let plan = extract_plan(
            &hand,
            &demo.hand_params,
            &task.object,
            &task.trajectory.states,
            &task.trajectory.stage_end_frames,
            &ExtractSettings::default(),
        );
        let set = if instance == 7 { &mut validation } else { &mut samples };
        // Two draws of points and times per demonstration.
        for seed in 0..2 {
            set.push(TrainingSample::from_plan(
                &task.object,
                &task.trajectory.states[0],
                &task.initial_hand,
                &plan,
                256,
                seed,
            )?);
        }
    }
    println!(
        "{} training and {} validation samples in {:.1} s",
        samples.len(),
        validation.len(),
        started.elapsed().as_secs_f64()
    );
    let parts = samples
        .first()
        .ok_or("no demonstration succeeded")?
        .condition
        .num_parts();
    let model = PlannerConfig::new(parts, category.info().stages.len());
    let config = TrainConfig::new(model)
        .with_epochs(epochs)
        .with_learning_rate(1e-3)
        .with_checkpoint_every(epochs.max(1))
        .with_checkpoint_dir(Some(out.clone()))
        .with_loss_plot(Some(out.join("loss.png")));
    let (planner, history) = train(&config, &samples, &validation, 0, |e| {
        let v = e.validation.unwrap_or_default();
        println!(
            "epoch {:3}  train {:9.4} (flags {:.3} pos {:.4} normal {:.4} tip {:.6} dir {:.4} kl {:.3})  valid {:9.4}  {:.0} ms/step",
            e.epoch,
            e.train.total,
            e.train.flags,
            e.train.position,
            e.train.normal,
            e.train.tip,
            e.train.directions,
            e.train.kl,
            v.total,
            1000.0 * e.train_secs / e.steps.max(1) as f64
        );
    })?;
    println!(
        "{} parameters; {} epochs; weights and loss.png in {}",
        planner.num_params(),
        history.epochs.len(),
        out.display()
    );
    Ok(())
}
