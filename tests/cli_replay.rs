//! End to end: `cams replay` turns every shipped example into an animated .glb that the
//! Khronos validator accepts, that independent readers (numpy, pygltflib, trimesh) agree
//! with, and that is the same bytes every run.

mod support;

use support::{cams, ok, python_check_with, root, validate_gltf};

#[test]
fn every_shipped_example_replays_to_a_valid_animated_glb() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for category in ["laptop", "bucket", "scissors", "pliers", "kettle"] {
        let goals = root().join("assets/examples").join(format!("{category}.toml"));
        let goals = goals.to_str().unwrap();
        let glb = format!("{category}.glb");
        let stdout = ok(&cams(
            d,
            &["replay", goals, "-o", &glb, "--params", &format!("{category}.npz")],
        ));
        assert!(stdout.contains("frames"), "{stdout}");
        ok(&cams(
            d,
            &[
                "replay",
                goals,
                "-q",
                "-o",
                &format!("{category}-2.glb"),
                "--params",
                &format!("{category}.json"),
            ],
        ));
        let a = std::fs::read(d.join(&glb)).unwrap();
        assert_eq!(
            a,
            std::fs::read(d.join(format!("{category}-2.glb"))).unwrap(),
            "deterministic"
        );
        if let Some(reports) = validate_gltf(&[&d.join(&glb)]) {
            assert_eq!(reports[0]["errors"], 0, "{}", reports[0]);
            assert_eq!(reports[0]["warnings"], 0, "{}", reports[0]);
        }
        let resaved = format!("{category}-resaved.glb");
        let args = [
            d.join(&glb),
            d.join(format!("{category}.npz")),
            d.join(format!("{category}.json")),
            d.join(&resaved),
        ];
        let refs: Vec<&std::path::Path> = args.iter().map(|p| p.as_path()).collect();
        if let Some(out) = python_check_with("check_sequence.py", &refs, &["numpy", "pygltflib", "trimesh"]) {
            assert!(
                out.status.success(),
                "{category}: {}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            // Saved again by another tool, which leaves out empty lists, it still reads
            // as the same sequence.
            let scores = |file: &str| ok(&cams(d, &["eval", "--json", file]));
            assert_eq!(scores(&resaved), scores(&glb), "{category}");
        }
    }
}

#[test]
fn replay_refuses_a_part_the_object_lacks() {
    let dir = tempfile::tempdir().unwrap();
    let goals = root().join("assets/examples/laptop.toml");
    let out = cams(
        dir.path(),
        &["replay", goals.to_str().unwrap(), "--attach", "screen", "-o", "x.glb"],
    );
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("no part `screen`") && err.contains("base, lid"), "{err}");
    assert!(!dir.path().join("x.glb").exists());
}

#[test]
fn replay_never_writes_over_its_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&cams(d, &["example", "laptop", "--meshes", "--out", "my", "-q"]));
    let mesh = std::fs::read(d.join("my/lid.obj")).unwrap();
    for (output, needle) in [
        ("my/lid.obj", "would replace the mesh"),
        ("my/goals.toml", "would replace the goals file"),
        ("my/lid.glb.txt", "must end in .glb"),
    ] {
        let out = cams(d, &["replay", "my/goals.toml", "-o", output]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{output}: {err}");
        assert!(err.contains(needle), "{output}: `{needle}` not in {err}");
    }
    assert_eq!(std::fs::read(d.join("my/lid.obj")).unwrap(), mesh);
    assert!(!d.join("my/lid.glb.txt").exists());
}
