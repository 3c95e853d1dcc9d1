//! End to end: `cams dataset` writes the same demonstrations whatever `--jobs` and
//! `--shard`, resumes without rewriting, keeps train and eval instances apart, refuses bad
//! arguments with exit 2; `cams dataset import` turns a recorded demonstration back into
//! the same training data; numpy reads the layout (tools/check_dataset.py).

mod support;

use std::collections::BTreeMap;
use std::path::Path;

use cams_core::hand::Hand;
use cams_io::dataset::read_demo;
use support::{cams, ok, python_check, small_laptop_dataset};

/// Every .npz in a folder, by name.
fn demos(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "npz"))
        .map(|p| {
            (
                p.file_name().unwrap().to_string_lossy().into_owned(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect()
}

fn manifest(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn generate(dir: &Path, out: &str, extra: &[&str]) -> String {
    small_laptop_dataset(dir, out, 5, extra)
}

#[test]
fn datasets_are_the_same_bytes_whatever_the_jobs_and_shards_and_resume() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    generate(d, "one", &["--jobs", "1"]);
    generate(d, "two", &["--jobs", "2"]);
    let one = demos(&d.join("one"));
    assert_eq!(one.len(), 3, "{:?}", one.keys());
    assert_eq!(one, demos(&d.join("two")), "--jobs changes nothing");
    let m = manifest(&d.join("one/manifest.json"));
    assert_eq!(m["counts"]["accepted"], 3, "{m}");
    assert_eq!(m["split"], "train");
    let listed: Vec<&str> = m["demos"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["file"].as_str().unwrap())
        .collect();
    assert_eq!(listed, one.keys().map(String::as_str).collect::<Vec<_>>());

    // Two shards into one folder: disjoint, and together the unsharded set.
    generate(d, "sharded", &["--shard", "1/2"]);
    let first = demos(&d.join("sharded"));
    generate(d, "sharded", &["--shard", "2/2"]);
    let all = demos(&d.join("sharded"));
    assert_eq!(first.keys().collect::<Vec<_>>(), ["demo_000000.npz", "demo_000002.npz"]);
    assert_eq!(all, one);
    let s2 = manifest(&d.join("sharded/manifest-shard-2-of-2.json"));
    assert_eq!(s2["shard"], serde_json::json!([2, 2]));
    assert_eq!(s2["counts"]["accepted"], 1, "{s2}");

    // A re-run reuses every valid file and rewrites none.
    let path = d.join("one/demo_000001.npz");
    let before = std::fs::metadata(&path).unwrap().modified().unwrap();
    generate(d, "one", &[]);
    assert_eq!(std::fs::metadata(&path).unwrap().modified().unwrap(), before);
    let m = manifest(&d.join("one/manifest.json"));
    assert_eq!(
        (m["counts"]["reused"].as_u64(), m["counts"]["attempted"].as_u64()),
        (Some(3), Some(0)),
        "{m}"
    );
    assert_eq!(demos(&d.join("one")), one);

    // A smaller --count over a larger run's folder: its extra demonstrations would be
    // trained on beside the manifest's, so they are refused, and removed with --force.
    let smaller = [
        "dataset",
        "--category",
        "laptop",
        "--count",
        "2",
        "--seed",
        "5",
        "--out",
        "one",
        "-q",
    ];
    let out = cams(d, &smaller);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("demo_000002.npz") && err.contains("beyond --count 2"),
        "{err}"
    );
    ok(&cams(d, &[&smaller[..], &["--force"]].concat()));
    assert_eq!(demos(&d.join("one")).len(), 2);
    generate(d, "one", &[]);
    assert_eq!(demos(&d.join("one")), one);

    // What a demonstration holds: the manifest's seeds and scores, a plan whose contacts
    // lie on the lid, 1024 points per part inside the NPCS box.
    let record = read_demo(&path).unwrap();
    let entry = &m["demos"][1];
    assert_eq!(record.meta.instance_seed, entry["instance_seed"].as_u64());
    assert_eq!(
        record.meta.contact_movement,
        entry["contact_movement"].as_f64().unwrap()
    );
    assert!(record.meta.penetration_percent <= 0.5 && record.meta.articulation >= 0.95);
    assert!(
        record.plan.contacts[0][1].iter().any(Option::is_some),
        "fingers on the lid at the grasp"
    );
    for points in &record.part_points {
        assert_eq!(points.len(), 1024);
        assert!(
            points
                .iter()
                .all(|p| p[..3].iter().all(|x| (-1e-9..=1.0 + 1e-9).contains(x)))
        );
    }
    let hand = Hand::open();
    assert_eq!(record.keypoints[7], hand.pose(&record.hand_params[7]).keypoints());
    // numpy reads the documented layout on its own.
    if let Some(out) = python_check("check_dataset.py", &[&path]) {
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stdout));
    }
}

#[test]
fn train_and_eval_never_share_an_instance_and_glb_carries_the_plan() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = |split: &'static str, out: &'static str| {
        vec![
            "dataset",
            // The laptop's styles pass on these seeds, so both demonstrations exist.
            "--category",
            "laptop",
            "--count",
            "2",
            "--out",
            out,
            "--split",
            split,
            "--json",
        ]
    };
    let train: serde_json::Value = serde_json::from_str(&ok(&cams(d, &args("train", "train")))).unwrap();
    assert_eq!(train["split"], "train");
    let mut eval_args = args("eval", "eval");
    eval_args.push("--glb");
    ok(&cams(d, &eval_args));
    let seeds = |dir: &str| -> Vec<u64> {
        manifest(&d.join(dir).join("manifest.json"))["demos"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["instance_seed"].as_u64().unwrap())
            .collect()
    };
    let (t, e) = (seeds("train"), seeds("eval"));
    assert_eq!((t.len(), e.len()), (2, 2));
    assert!(
        t.iter().all(|s| s % 2 == 0) && e.iter().all(|s| s % 2 == 1),
        "{t:?} {e:?}"
    );
    assert!(t.iter().all(|s| !e.contains(s)));
    // The eval folder holds another dataset: generating train into it is refused.
    let out = cams(d, &args("train", "eval"));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("another dataset"));
    let record = read_demo(&d.join("eval/demo_000000.npz")).unwrap();
    let seq = cams_io::read_sequence_glb(&d.join("eval/demo_000000.glb")).unwrap();
    assert_eq!(seq.plan.as_ref(), Some(&record.plan));
    assert_eq!(seq.hand_params, record.hand_params);
}

#[test]
fn bad_arguments_exit_2_naming_the_argument() {
    let dir = tempfile::tempdir().unwrap();
    let base = ["dataset", "--category", "laptop", "--out", "x"];
    for (extra, needle) in [
        (&["--count", "0"][..], "--count"),
        (&["--count", "2", "--shard", "3/2"][..], "--shard"),
        (&["--count", "2", "--shard", "two"][..], "--shard"),
        (&["--count", "2", "--jobs", "0"][..], "--jobs"),
        (&["--count", "2", "--seed", "2147483648"][..], "--seed"),
        (&["--count", "2", "--split", "test"][..], "--split"),
        (&["--count", "-3"][..], "--count"),
    ] {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let out = cams(dir.path(), &args);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {err}");
        assert!(err.contains(needle), "{extra:?}: {err}");
    }
    let out = cams(dir.path(), &["dataset", "--category", "laptop", "--out", "x"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--count"));
    assert!(!dir.path().join("x/manifest.json").exists());
}

#[test]
fn an_imported_recording_of_a_generated_demonstration_gives_the_same_training_data() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&cams(
        d,
        &[
            "dataset",
            "--category",
            "scissors",
            "--count",
            "1",
            "--seed",
            "3",
            "--out",
            "gen",
            "-q",
        ],
    ));
    let generated = read_demo(&d.join("gen/demo_000000.npz")).unwrap();
    // Record it in the neutral layout: params.npz, one OBJ per part, meta.toml.
    let rec = d.join("recording");
    std::fs::create_dir(&rec).unwrap();
    let hand = Hand::open();
    let stages = ["approach", "open"]
        .iter()
        .map(|s| s.to_string())
        .zip(generated.trajectory.stage_end_frames.clone())
        .collect();
    let seq = cams_core::sequence::ManipulationSequence::new(
        generated.trajectory.fps,
        Some(generated.meta.category),
        &hand,
        Vec::new(),
        generated.hand_params.clone(),
        generated.object.clone(),
        generated.trajectory.states.clone(),
        stages,
    )
    .unwrap();
    cams_io::write_params(&rec.join("params.npz"), &seq).unwrap();
    for part in &generated.object.parts {
        cams_io::write_obj(&rec.join(format!("{}.obj", part.name)), &part.mesh, "recorded").unwrap();
    }
    std::fs::write(
        rec.join("meta.toml"),
        format!(
            "category = \"scissors\"\nstage_end_frames = {:?}\n",
            generated.trajectory.stage_end_frames
        ),
    )
    .unwrap();
    let stdout = ok(&cams(
        d,
        &["--json", "dataset", "import", "recording", "--out", "imported"],
    ));
    let report: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(report["accepted"], true, "{report}");
    let imported = read_demo(&d.join("imported/recording.npz")).unwrap();
    assert_eq!(imported.hand_params, generated.hand_params);
    assert_eq!(imported.meta.style, "recorded");
    assert_eq!(imported.meta.instance_seed, None);
    // The fitted joint and the recorded poses give the same object motion (to the
    // rotation-vector round trip; quaternion angles resolve to ~1e-8 rad) and so the
    // same scores and contacts.
    for (a, b) in imported
        .part_poses()
        .iter()
        .flatten()
        .zip(generated.part_poses().iter().flatten())
    {
        let (angle, dist) = a.distance(b);
        assert!(angle < 1e-6 && dist < 1e-9, "{angle} {dist}");
    }
    assert!((imported.meta.contact_movement - generated.meta.contact_movement).abs() < 1e-9);
    assert!((imported.meta.penetration_percent - generated.meta.penetration_percent).abs() < 1e-6);
    for (a, b) in imported
        .plan
        .contacts
        .iter()
        .flatten()
        .flatten()
        .zip(generated.plan.contacts.iter().flatten().flatten())
    {
        assert_eq!(a.is_some(), b.is_some());
        if let (Some(a), Some(b)) = (a, b) {
            assert!((a.npcs - b.npcs).length() < 1e-6);
        }
    }
    // --name takes a file name with its extension in any case.
    let import_as = |name: &str| {
        cams(
            d,
            &["dataset", "import", "recording", "--out", "imported", "--name", name],
        )
    };
    ok(&import_as("Take-1.NPZ"));
    assert!(d.join("imported/Take-1.npz").is_file());
    // A second import does not overwrite without --force; --reject refuses a bad one.
    let again = cams(d, &["dataset", "import", "recording", "--out", "imported"]);
    assert_eq!(again.status.code(), Some(2));
    // Not even --force lets the import replace the recording it reads.
    let recorded = std::fs::read(rec.join("params.npz")).unwrap();
    let over = [
        "dataset",
        "import",
        "recording",
        "--out",
        "recording",
        "--name",
        "params.npz",
        "--force",
    ];
    let out = cams(d, &over);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("would replace the recording's parameters"), "{err}");
    assert_eq!(std::fs::read(rec.join("params.npz")).unwrap(), recorded);
    std::fs::write(
        rec.join("meta.toml"),
        "category = \"scissors\"\nstage_end_frames = [3, 2]\n",
    )
    .unwrap();
    let bad = cams(d, &["dataset", "import", "recording", "--out", "imported", "--force"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("stage_end_frames"));
    // meta.toml mistakes name the key and the line; limits in degrees are caught; the
    // stages must end at the recording's last frame (frames after would be in none).
    let ends = &generated.trajectory.stage_end_frames;
    let last = ends[ends.len() - 1];
    for (meta, needle) in [
        (
            format!("stage_end_frames = {ends:?}\n"),
            "line 1 column 1: missing field `category`".to_string(),
        ),
        (
            format!("category = \"scissors\"\nstage_end_frames = {ends:?}\nfps = 30\n"),
            "line 3 column 1: unknown field `fps`".to_string(),
        ),
        (
            format!(
                "category = \"scissors\"\nstage_end_frames = {ends:?}\n[[joint]]\nname = \"pivot\"\nparent = \"lower\"\n\
                 child = \"upper\"\nkind = \"revolute\"\nlimits = [0, 135]\n"
            ),
            "line 3 column 1 (joint): joint `pivot`: revolute limits".to_string(),
        ),
        (
            format!(
                "category = \"scissors\"\nstage_end_frames = {ends:?}\n[[joint]]\nname = \"pivot\"\nparent = \"lower\"\n\
                 child = \"upper\"\nkind = \"revolute\"\nlimits = [0, 2]\n"
            ),
            "line 3 column 1 (joint): joint `pivot`: the axis [0.0, 0.0, 0.0] is not a direction".to_string(),
        ),
        (
            format!(
                "category = \"scissors\"\nstage_end_frames = [{}, {}]\n",
                ends[0],
                last - 3
            ),
            format!("line 2 column 20 (stage_end_frames): [{}, {}]", ends[0], last - 3),
        ),
    ] {
        std::fs::write(rec.join("meta.toml"), meta).unwrap();
        let out = cams(d, &["dataset", "import", "recording", "--out", "imported", "--force"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{err}");
        assert!(
            err.contains("meta.toml") && err.contains(needle.as_str()),
            "`{needle}` not in {err}"
        );
    }
    // The output stays in --out; a file where the folder belongs is the user's mistake.
    let out = import_as("../escaped");
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--name"));
    assert!(!d.join("escaped.npz").exists());
    let out = cams(d, &["dataset", "import", "recording/params.npz", "--out", "imported"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

#[cfg(unix)]
#[test]
fn a_folder_name_that_is_not_utf8_is_written_to_and_recorded() {
    use std::os::unix::ffi::OsStrExt;
    let dir = tempfile::tempdir().unwrap();
    let out = std::ffi::OsStr::from_bytes(b"set-\xff");
    let run = std::process::Command::new(env!("CARGO_BIN_EXE_cams"))
        .args(["dataset", "--category", "laptop", "--count", "1", "-q", "--out"])
        .arg(out)
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let manifest: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join(out).join("manifest.json")).unwrap()).unwrap();
    assert!(manifest.to_string().contains("set-\u{fffd}"), "{manifest}");
}
