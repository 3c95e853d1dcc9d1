//! End to end: `cams synth` on the shipped laptop example with the shipped planner writes
//! valid, scored, byte-deterministic sequences; several samples are numbered and differ;
//! `cams eval` agrees with the scores it prints; bad models and arguments exit 2 with a
//! one-line error that says how to train; `cams train` and `cams heldout` run the loop from
//! a small dataset to weights that `cams synth --model` loads; the shipped examples' wrists
//! move without one-frame jumps and do not back off before they head in, and their
//! fingers set off without twitches.

mod support;

use std::path::Path;

use support::{cams, ok, root, small_laptop_dataset, validate_gltf};

fn laptop() -> String {
    root()
        .join("assets/examples/laptop.toml")
        .to_string_lossy()
        .into_owned()
}

fn json(out: &str) -> serde_json::Value {
    serde_json::from_str(out.trim()).unwrap_or_else(|e| panic!("{e}: {out}"))
}

/// A `.glb` file's JSON chunk.
fn glb_json(path: &Path) -> serde_json::Value {
    let bytes = std::fs::read(path).unwrap();
    let len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    assert_eq!(&bytes[16..20], b"JSON");
    serde_json::from_slice(&bytes[20..20 + len]).unwrap()
}

fn fails_with_input_error(out: &std::process::Output) -> String {
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(!err.contains("panicked"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "one line: {err}");
    err
}

#[test]
fn synth_writes_scored_deterministic_samples_that_eval_agrees_with() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let first = json(&ok(&cams(
        d,
        &[
            "synth",
            &laptop(),
            "-o",
            "a.glb",
            "--samples",
            "2",
            "--seed",
            "4",
            "--json",
            "--params",
            "a.npz",
        ],
    )));
    let samples = first["samples"].as_array().unwrap();
    assert_eq!(samples.len(), 2);
    for (k, s) in samples.iter().enumerate() {
        assert_eq!(s["output"], format!("a-{k}.glb"));
        assert!(d.join(format!("a-{k}.glb")).exists() && d.join(format!("a-{k}.npz")).exists());
        assert!(!s["grasp"].as_array().unwrap().is_empty(), "{s}");
        // The file's own score is the printed one.
        let eval = json(&ok(&cams(d, &["eval", &format!("a-{k}.glb"), "--json"])));
        for key in ["penetration_percent", "contact_movement", "articulation"] {
            assert_eq!(eval[key], s[key], "{key}");
        }
        // And the file carries it, for viewers and other tools.
        let stored = &glb_json(&d.join(format!("a-{k}.glb")))["scenes"][0]["extras"]["cams"];
        for key in [
            "penetration_percent",
            "max_penetration_m",
            "contact_movement",
            "articulation",
        ] {
            assert_eq!(stored["summary_metrics"][key], eval[key], "{key}");
        }
        assert_eq!(
            stored["frame_metrics"]["penetration_percent"],
            eval["penetration_percent_per_frame"]
        );
    }
    assert_ne!(samples[0]["latent_seed"], samples[1]["latent_seed"]);
    assert_ne!(
        std::fs::read(d.join("a-0.glb")).unwrap(),
        std::fs::read(d.join("a-1.glb")).unwrap(),
        "two latent codes, two motions"
    );
    assert!(first["plan_sampling_seconds"].as_f64().unwrap() > 0.0);

    // The same inputs and seed give the same bytes, whatever the thread count; one sample
    // is written under the name given.
    ok(&cams(
        d,
        &[
            "synth",
            &laptop(),
            "-o",
            "b.glb",
            "--samples",
            "2",
            "--seed",
            "4",
            "--jobs",
            "1",
            "-q",
        ],
    ));
    for k in 0..2 {
        assert_eq!(
            std::fs::read(d.join(format!("a-{k}.glb"))).unwrap(),
            std::fs::read(d.join(format!("b-{k}.glb"))).unwrap()
        );
    }
    let text = ok(&cams(d, &["synth", &laptop(), "-o", "one.glb", "--seed", "4"]));
    assert!(text.contains("one.glb: Pen"), "{text}");
    assert_eq!(
        std::fs::read(d.join("one.glb")).unwrap(),
        std::fs::read(d.join("a-0.glb")).unwrap(),
        "sample 0 does not depend on how many are drawn"
    );
    if let Some(reports) = validate_gltf(&[&d.join("one.glb")]) {
        assert_eq!(reports[0]["errors"], 0, "{}", reports[0]);
        assert_eq!(reports[0]["warnings"], 0, "{}", reports[0]);
    }

    // Without the contact stage: the plan's fit only, a different motion, and no stage-2
    // time (null, not 0).
    let fit = json(&ok(&cams(
        d,
        &[
            "synth",
            &laptop(),
            "-o",
            "fit.glb",
            "--seed",
            "4",
            "--no-contact-opt",
            "--json",
        ],
    )));
    assert!(fit["samples"][0]["stage2_seconds"].is_null(), "{fit}");
    assert!(first["samples"][0]["stage2_seconds"].as_f64().unwrap() > 0.0);
    assert_ne!(
        std::fs::read(d.join("fit.glb")).unwrap(),
        std::fs::read(d.join("one.glb")).unwrap()
    );
}

#[test]
fn synth_refuses_models_that_do_not_fit_and_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The kettle's weights (one part) for the laptop (two).
    let kettle = root().join("assets/models/kettle.bpk");
    let err = fails_with_input_error(&cams(
        d,
        &["synth", &laptop(), "-o", "x.glb", "--model", kettle.to_str().unwrap()],
    ));
    assert!(
        err.contains("objects of 1 part and 3 stages, but this task has 2 parts and 2 stages")
            && err.contains("cams train --category laptop"),
        "{err}"
    );
    let err = fails_with_input_error(&cams(d, &["synth", &laptop(), "-o", "x.glb", "--model", "nowhere.bpk"]));
    assert!(err.contains("nowhere.json"), "{err}");
    // A configuration beside the weights that is not one: its key, line and column, in
    // cams' words (not the model library's).
    let weights = std::fs::read(root().join("assets/models/laptop.bpk")).unwrap();
    std::fs::write(d.join("mine.bpk"), &weights).unwrap();
    let config = std::fs::read_to_string(root().join("assets/models/laptop.json")).unwrap();
    std::fs::write(
        d.join("mine.json"),
        config.replacen("\"num_parts\": 2", "\"num_parts\": \"two\"", 1),
    )
    .unwrap();
    let err = fails_with_input_error(&cams(d, &["synth", &laptop(), "-o", "x.glb", "--model", "mine.bpk"]));
    assert!(
        err.contains("mine.json: line 2 column 20, num_parts: invalid type: string \"two\", expected usize")
            && err.contains("not a model configuration cams can read")
            && !err.contains("Config error"),
        "{err}"
    );
    for (flag, value) in [
        ("--samples", "0"),
        ("--samples", "1001"),
        ("--samples", "18446744073709551615"),
        ("--jobs", "5000"),
    ] {
        let err = fails_with_input_error(&cams(d, &["synth", &laptop(), "-o", "x.glb", flag, value]));
        assert!(err.contains(flag), "{err}");
    }
    assert!(!d.join("x.glb").exists(), "nothing written on refusal");
    // clap's own refusals are one line too, with its tip and where to read more.
    let err = fails_with_input_error(&cams(d, &["--quiet", "synth", &laptop(), "-o", "x.glb", "--sed", "3"]));
    assert!(
        err.contains("'--sed'") && err.contains("'--seed'") && err.contains("cams synth --help"),
        "{err}"
    );
    let err = fails_with_input_error(&cams(d, &["synth", &laptop()]));
    assert!(err.contains("--output"), "{err}");
    // Same parts and stages, another category: refused by the weights' training record.
    let bucket = root().join("assets/models/bucket.bpk");
    let err = fails_with_input_error(&cams(
        d,
        &["synth", &laptop(), "-o", "x.glb", "--model", bucket.to_str().unwrap()],
    ));
    assert!(err.contains("trained on the bucket category"), "{err}");
    // Outputs carry their format's extension, so that no flag can land on a mesh or a
    // goals file.
    let err = fails_with_input_error(&cams(d, &["synth", &laptop(), "-o", "x.json"]));
    assert!(err.contains("-o x.json: the file name must end in .glb"), "{err}");
    let err = fails_with_input_error(&cams(d, &["synth", &laptop(), "-o", "x.glb", "--params", "x.glb"]));
    assert!(
        err.contains("--params x.glb: the file name must end in .npz or .json"),
        "{err}"
    );
    assert!(
        !d.join("x.glb").exists() && !d.join("x.json").exists(),
        "nothing written on refusal"
    );
    // Never over the goals file.
    std::fs::copy(laptop(), d.join("goals.toml")).unwrap();
    let before = std::fs::read(d.join("goals.toml")).unwrap();
    let err = fails_with_input_error(&cams(d, &["synth", "goals.toml", "-o", "goals.toml"]));
    assert!(err.contains("goals file"), "{err}");
    assert_eq!(std::fs::read(d.join("goals.toml")).unwrap(), before);
}

fn write_dataset(d: &Path, out: &str, split: &str) {
    small_laptop_dataset(d, out, 2, &["--split", split]);
}

#[test]
fn train_heldout_and_synth_close_the_loop_on_a_small_dataset() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    write_dataset(d, "train", "train");
    write_dataset(d, "eval", "eval");
    let train = |out: &str| {
        cams(
            d,
            &[
                "train",
                "--category",
                "laptop",
                "--data",
                "train",
                "--validation",
                "eval",
                "--out",
                out,
                "--epochs",
                "3",
                "--json",
            ],
        )
    };
    let report = json(&ok(&train("models/laptop")));
    assert_eq!(report["epochs"], 3);
    assert_eq!(report["validation_samples"], 3);
    for name in ["laptop.bpk", "laptop.json", "laptop.train.json", "laptop.loss.png"] {
        assert!(d.join("models").join(name).exists(), "{name}");
    }
    let record: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("models/laptop.train.json")).unwrap()).unwrap();
    assert_eq!(record["data"][0]["dataset_seed"], 2);
    assert_eq!(record["history"].as_array().unwrap().len(), 3);
    assert!(record["final"]["validation"]["total"].as_f64().unwrap().is_finite());

    // Training is deterministic; existing files are kept unless --force.
    let weights = std::fs::read(d.join("models/laptop.bpk")).unwrap();
    let err = fails_with_input_error(&train("models/laptop"));
    assert!(err.contains("--force"), "{err}");
    ok(&train("models/again"));
    assert_eq!(std::fs::read(d.join("models/again.bpk")).unwrap(), weights);
    // A dataset of another category is refused, naming the file.
    let err = fails_with_input_error(&cams(
        d,
        &[
            "train",
            "--category",
            "kettle",
            "--data",
            "train",
            "--out",
            "models/kettle",
        ],
    ));
    assert!(err.contains("demo_000000.npz") && err.contains("laptop"), "{err}");
    // Validation on the training data, and a loss that leaves the numbers, are refused;
    // no weights are written.
    let head = ["train", "--category", "laptop", "--data", "train"];
    let base = [&head[..], &["--epochs", "2", "--out"]].concat();
    let err = fails_with_input_error(&cams(
        d,
        &[&base[..], &["models/same", "--validation", "./train"]].concat(),
    ));
    assert!(err.contains("--validation ./train is the --data folder"), "{err}");
    // Weights beside the demonstrations are fine, but not over the dataset's manifest.
    let manifest = std::fs::read(d.join("train/manifest.json")).unwrap();
    let err = fails_with_input_error(&cams(d, &[&base[..], &["train/manifest", "--force"]].concat()));
    assert!(err.contains("would replace the dataset manifest"), "{err}");
    assert_eq!(std::fs::read(d.join("train/manifest.json")).unwrap(), manifest);
    let err = fails_with_input_error(&cams(
        d,
        &[&base[..], &["models/nan", "--learning-rate", "1e30", "-q"]].concat(),
    ));
    assert!(err.contains("training diverged"), "{err}");
    assert!(!d.join("models/nan.bpk").exists() && !d.join("models/same.bpk").exists());
    // In one epoch the loss, taken before the last update, stays finite: the weights'
    // plans show the divergence.
    let one_epoch = [
        &head[..],
        &["--epochs", "1", "--out", "models/nan1", "--learning-rate", "1e30", "-q"],
    ]
    .concat();
    let err = fails_with_input_error(&cams(d, &one_epoch));
    assert!(err.contains("training diverged"), "{err}");
    assert!(!d.join("models/nan1.bpk").exists());
    // A configuration edited by hand to sample no shape points (or a hundred million) is
    // refused, naming the file and the key.
    std::fs::copy(d.join("models/laptop.bpk"), d.join("models/edited.bpk")).unwrap();
    let mut config: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("models/laptop.json")).unwrap()).unwrap();
    for points in [0, 100_000_000] {
        config["points_per_part"] = points.into();
        std::fs::write(d.join("models/edited.json"), config.to_string()).unwrap();
        let err = fails_with_input_error(&cams(
            d,
            &[
                "synth",
                &laptop(),
                "-o",
                "edited.glb",
                "--model",
                "models/edited.bpk",
                "-q",
            ],
        ));
        assert!(
            err.contains("edited.json: `points_per_part` is") && err.contains("expected 1 to 16384"),
            "{err}"
        );
    }
    // A checkpoint loads as a model (its folder shares one configuration); a re-run keeps
    // a run's checkpoints unless --force, which starts them afresh.
    let checkpointed = [&base[..], &["models/ck", "--checkpoint-every", "1"]].concat();
    let run = cams(d, &checkpointed);
    ok(&run);
    // Three demonstrations and no --validation: none is held out, and it says so.
    let note = String::from_utf8_lossy(&run.stderr);
    assert!(note.contains("none is held out"), "{note}");
    ok(&cams(
        d,
        &[
            "synth",
            &laptop(),
            "-o",
            "ck.glb",
            "--model",
            "models/ck.checkpoints/epoch-0001.bpk",
            "-q",
        ],
    ));
    for name in ["ck.bpk", "ck.json", "ck.train.json", "ck.loss.png"] {
        std::fs::remove_file(d.join("models").join(name)).unwrap();
    }
    std::fs::write(d.join("models/ck.checkpoints/epoch-0009.bpk"), "an older run's").unwrap();
    let err = fails_with_input_error(&cams(d, &checkpointed));
    assert!(err.contains("ck.checkpoints exists"), "{err}");
    ok(&cams(d, &[&checkpointed[..], &["--force"]].concat()));
    let mut kept: Vec<String> = std::fs::read_dir(d.join("models/ck.checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    kept.sort();
    assert_eq!(kept, ["epoch-0001.bpk", "epoch-0002.bpk", "planner.json"]);

    // The trained weights drive synthesis and the held-out comparison.
    let out = json(&ok(&cams(
        d,
        &[
            "synth",
            &laptop(),
            "-o",
            "l.glb",
            "--model",
            "models/laptop.bpk",
            "--json",
        ],
    )));
    assert_eq!(out["planner"], "models/laptop.bpk");
    assert!(d.join("l.glb").exists());
    let table = json(&ok(&cams(
        d,
        &[
            "heldout",
            "--data",
            "eval",
            "--model",
            "models/laptop.bpk",
            "--save",
            "seen",
            "--json",
        ],
    )));
    assert_eq!(table["demonstrations"], 3);
    assert_eq!(table["split"], "eval");
    assert_eq!(table["rows"].as_array().unwrap().len(), 3);
    assert!(d.join("seen/demo_000000.glb").exists() && d.join("seen/demo_000000-stage1.glb").exists());
    // The demonstrations passed acceptance when they were made; scored again they still do.
    let demo = &table["mean"]["demonstration"];
    assert!(demo["penetration_percent"].as_f64().unwrap() <= 0.5, "{demo}");
    assert!(demo["contact_movement"].as_f64().unwrap() >= 0.95, "{demo}");

    // A train split is scored, but not called held out.
    let on_train = cams(
        d,
        &[
            "heldout",
            "--data",
            "train",
            "--model",
            "models/laptop.bpk",
            "--limit",
            "1",
        ],
    );
    let text = ok(&on_train);
    assert!(text.contains("train-split (not held-out)"), "{text}");
    let err = String::from_utf8_lossy(&on_train.stderr);
    assert!(err.contains("is a train split"), "{err}");
    // Two demonstrations that would be saved as one file are refused before any work.
    std::fs::create_dir(d.join("clash")).unwrap();
    for name in ["x.npz", "x-stage1.npz"] {
        std::fs::copy(d.join("eval/demo_000000.npz"), d.join("clash").join(name)).unwrap();
    }
    let save = [
        "heldout",
        "--data",
        "clash",
        "--model",
        "models/laptop.bpk",
        "--save",
        "clashed",
    ];
    let err = fails_with_input_error(&cams(d, &save));
    assert!(err.contains("would both be saved as"), "{err}");
    assert!(!d.join("clashed").exists());
    // --limit reads only its first files (a broken one after them is never opened); a
    // manifest that is there but not JSON is an error, not ignored.
    std::fs::write(d.join("clash/y.npz"), b"not a demonstration").unwrap();
    let limited = [
        "heldout",
        "--data",
        "clash",
        "--model",
        "models/laptop.bpk",
        "--limit",
        "1",
        "--json",
    ];
    assert_eq!(json(&ok(&cams(d, &limited)))["demonstrations"], 1);
    std::fs::write(d.join("clash/manifest.json"), b"{\"split\": ").unwrap();
    let err = fails_with_input_error(&cams(d, &limited));
    assert!(
        err.contains("manifest.json: line 1 column 10: EOF") && err.contains("not a manifest cams can read"),
        "{err}"
    );
    // One that cannot be read at all (here a folder) is no more absent than a broken one.
    std::fs::remove_file(d.join("clash/manifest.json")).unwrap();
    std::fs::create_dir(d.join("clash/manifest.json")).unwrap();
    let err = fails_with_input_error(&cams(d, &limited));
    assert!(err.contains("not a manifest cams can read"), "{err}");
}

/// The wrist per frame (MANO's translation moves with it), metres.
fn hand_trans(params: &serde_json::Value) -> Vec<glam::DVec3> {
    params["hand_trans"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| glam::DVec3::from_array(std::array::from_fn(|k| t[k].as_f64().unwrap())))
        .collect()
}

/// Per finger joint (MANO's joints 1 to 15), how far it turns from each frame to the
/// next, radians.
fn finger_joint_turns(params: &serde_json::Value) -> Vec<Vec<f64>> {
    let frames: Vec<Vec<f64>> = params["hand_pose"]
        .as_array()
        .unwrap()
        .iter()
        .map(|p| p.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect())
        .collect();
    (1..16)
        .map(|joint| {
            let rotation =
                |pose: &[f64]| glam::DQuat::from_scaled_axis(glam::DVec3::from_slice(&pose[3 * joint..3 * joint + 3]));
            frames
                .windows(2)
                .map(|w| rotation(&w[0]).angle_between(rotation(&w[1])))
                .collect()
        })
        .collect()
}

/// Per frame step of the wrist, metres.
fn wrist_steps(params: &serde_json::Value) -> Vec<f64> {
    hand_trans(params).windows(2).map(|w| w[0].distance(w[1])).collect()
}

#[test]
fn the_shipped_examples_move_without_jumps_or_backing_off() {
    // A plan's start is seldom where the initial hand is, and its stages do not quite
    // meet: followed as they were, the wrist jumped at frame 1 (17-49 mm) and where the
    // object starts to move (up to 12 times the neighbouring steps; 6 to 7 times where a
    // finger is near a part only from the next stage on, two of the scissors' four).
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for category in ["laptop", "bucket", "scissors", "pliers", "kettle"] {
        let goals = root().join(format!("assets/examples/{category}.toml"));
        let params = format!("{category}.json");
        ok(&cams(
            d,
            &[
                "synth",
                &goals.to_string_lossy(),
                "-o",
                "x.glb",
                "--samples",
                "4",
                "--params",
                &params,
                "-q",
            ],
        ));
        for sample in 0..4 {
            let text = std::fs::read_to_string(d.join(format!("{category}-{sample}.json"))).unwrap();
            let params = json(&text);
            let name = format!("{category} sample {sample}");
            // Nor does it back off before it heads in (a sampled plan's first frames may
            // wander back: the wrist followed by up to 26 mm on these).
            let trans = hand_trans(&params);
            let way = (trans[15] - trans[0]).normalize();
            for (f, t) in trans.iter().enumerate().take(11) {
                let along = (*t - trans[0]).dot(way);
                assert!(
                    along > -0.001,
                    "{name}: the wrist is {:.1} mm back along its way in on frame {f}",
                    -along * 1e3
                );
            }
            let median = |s: &[f64]| {
                let mut v = s.to_vec();
                v.sort_by(f64::total_cmp);
                v[v.len() / 2]
            };
            // Nor does a finger twitch as it sets off (a held target that let go again
            // once jerked single joints by 5-9 degrees in a frame, 18 times their
            // neighbouring steps): over the first ten steps, no finger joint turns more
            // than 6 times the median of up to three steps on either side (and 0.5
            // degrees).
            for (joint, turns) in finger_joint_turns(&params).iter().enumerate() {
                for (i, turn) in turns.iter().enumerate().take(10) {
                    let around: Vec<f64> = turns[i.saturating_sub(3)..i]
                        .iter()
                        .chain(turns.iter().skip(i + 1).take(3))
                        .copied()
                        .collect();
                    let usual = median(&around).max(0.5f64.to_radians());
                    assert!(
                        *turn <= 6.0 * usual,
                        "{name}: joint {} turns {:.1} degrees from frame {i} to {}, against {:.1} around",
                        joint + 1,
                        turn.to_degrees(),
                        i + 1,
                        usual.to_degrees()
                    );
                }
            }
            let steps = wrist_steps(&params);
            for (i, step) in steps.iter().enumerate() {
                // Against the median of up to three steps on either side (and 1 mm, below
                // which nothing is a jump).
                let around: Vec<f64> = steps[i.saturating_sub(3)..i]
                    .iter()
                    .chain(steps.iter().skip(i + 1).take(3))
                    .copied()
                    .collect();
                let usual = median(&around).max(0.001);
                assert!(
                    *step <= 2.5 * usual,
                    "{name}: the wrist moves {:.1} mm from frame {i} to {}, against {:.1} mm around",
                    step * 1e3,
                    i + 1,
                    usual * 1e3
                );
            }
        }
    }
}

#[cfg(unix)]
#[test]
fn a_word_that_is_not_utf8_is_a_usage_error_not_a_panic() {
    use std::os::unix::ffi::OsStrExt;
    let word = std::ffi::OsStr::from_bytes(b"\xff");
    for args in [vec![word], vec![std::ffi::OsStr::new("-q"), word]] {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_cams"))
            .args(args)
            .output()
            .unwrap();
        let err = fails_with_input_error(&out);
        assert!(err.contains("unrecognized subcommand"), "{err}");
    }
}
