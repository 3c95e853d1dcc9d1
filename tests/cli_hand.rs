//! End to end: `cams hand` writes a valid, posed, deterministic glTF hand; bad input
//! fails with exit code 2, one line naming the file and place, and leaves outputs alone.

mod support;

use support::{cams, ok, python_check, validate_gltf};

fn positions(glb: &[u8]) -> Vec<[f32; 3]> {
    let gltf = gltf::Gltf::from_slice(glb).unwrap();
    let blob = gltf.blob.as_deref().unwrap();
    let mesh = gltf.meshes().next().unwrap();
    let prim = mesh.primitives().next().unwrap();
    let reader = prim.reader(|_| Some(blob));
    reader.read_positions().unwrap().collect()
}

#[test]
fn writes_a_valid_hand_mesh() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = ok(&cams(dir.path(), &["hand", "-o", "hand.glb"]));
    assert!(stdout.contains("hand.glb") && stdout.contains("vertices"), "{stdout}");
    let bytes = std::fs::read(dir.path().join("hand.glb")).unwrap();
    let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
    assert_eq!(gltf.nodes().next().unwrap().name(), Some("hand"));
    let n = positions(&bytes).len();
    assert!((1000..=3000).contains(&n), "{n} vertices");
    if let Some(reports) = validate_gltf(&[&dir.path().join("hand.glb")]) {
        assert_eq!(reports[0]["errors"], 0, "{}", reports[0]);
        assert_eq!(reports[0]["warnings"], 0, "{}", reports[0]);
    }
}

#[test]
fn presets_pose_the_hand_and_output_is_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    ok(&cams(dir.path(), &["hand", "-q", "-o", "flat.glb"]));
    ok(&cams(dir.path(), &["hand", "-q", "--preset", "fist", "-o", "fist.glb"]));
    ok(&cams(
        dir.path(),
        &["hand", "-q", "--preset", "fist", "-o", "fist2.glb"],
    ));
    let read = |name: &str| std::fs::read(dir.path().join(name)).unwrap();
    assert_eq!(read("fist.glb"), read("fist2.glb"), "same input, same bytes");
    let (flat, fist) = (positions(&read("flat.glb")), positions(&read("fist.glb")));
    let extent = |p: &[[f32; 3]]| {
        let xs: Vec<f32> = p.iter().map(|v| v[0]).collect();
        xs.iter().cloned().fold(f32::MIN, f32::max) - xs.iter().cloned().fold(f32::MAX, f32::min)
    };
    // A fist is much shorter along the hand's length than the flat hand (~18 cm).
    assert!(
        extent(&flat) > 0.16 && extent(&fist) < 0.7 * extent(&flat),
        "{} {}",
        extent(&flat),
        extent(&fist)
    );
}

#[test]
fn json_output_reports_keypoints() {
    let dir = tempfile::tempdir().unwrap();
    let stdout = ok(&cams(dir.path(), &["hand", "--json", "-o", "hand.glb"]));
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(v["keypoints"].as_array().unwrap().len(), 21);
    assert_eq!(v["model"], "open");
    // The flat hand's wrist is at the origin (MANO's `trans` is the wrist position).
    assert_eq!(v["keypoints"][0], serde_json::json!([0.0, 0.0, 0.0]));
}

#[test]
fn a_bad_pose_file_fails_cleanly_and_keeps_the_old_output() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("hand.glb"), b"precious").unwrap();
    std::fs::write(
        dir.path().join("pose.json"),
        "{\n  \"pose\": [0.1, 0.2],\n  \"wrist\": [0, 0, 0]\n}\n",
    )
    .unwrap();
    let out = cams(dir.path(), &["hand", "--pose", "pose.json", "-o", "hand.glb"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("pose.json: line 2") && err.contains("48"), "{err}");
    assert_eq!(std::fs::read(dir.path().join("hand.glb")).unwrap(), b"precious");
    let out = cams(dir.path(), &["hand", "--pose", "missing.json", "-o", "hand.glb"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing.json"));
}

#[test]
fn a_bad_mano_file_fails_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("MANO_RIGHT.npz"), b"PK\x03\x04 truncated").unwrap();
    let out = cams(dir.path(), &["hand", "--mano", "MANO_RIGHT.npz", "-o", "hand.glb"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(err.contains("MANO_RIGHT.npz") && err.lines().count() == 1, "{err}");
    assert!(!dir.path().join("hand.glb").exists());
}

#[test]
fn a_mano_npz_poses_like_the_open_hand_and_numpy_agrees() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // The open hand exported in MANO's layout is the fixture for the MANO loader.
    ok(&cams(d, &["hand", "-q", "-o", "open.glb", "--save-npz", "open.npz"]));
    let pose: Vec<f64> = (0..48).map(|i| ((i * 7919) % 100) as f64 / 100.0 - 0.5).collect();
    let pose_json = serde_json::json!({"pose": pose, "wrist": [0.1, -0.2, 0.3]});
    std::fs::write(d.join("pose.json"), pose_json.to_string()).unwrap();
    ok(&cams(d, &["hand", "-q", "--pose", "pose.json", "-o", "open-posed.glb"]));
    ok(&cams(
        d,
        &[
            "hand",
            "-q",
            "--mano",
            "open.npz",
            "--pose",
            "pose.json",
            "-o",
            "mano-posed.glb",
        ],
    ));
    let a = positions(&std::fs::read(d.join("open-posed.glb")).unwrap());
    let b = positions(&std::fs::read(d.join("mano-posed.glb")).unwrap());
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(&b) {
        for k in 0..3 {
            assert!((x[k] - y[k]).abs() < 1e-6, "{x:?} vs {y:?}");
        }
    }
    // An independent numpy implementation of MANO's forward pass gives the same vertices.
    if let Some(out) = python_check(
        "check_mano_npz.py",
        &[&d.join("open.npz"), &d.join("pose.json"), &d.join("mano-posed.glb")],
    ) {
        assert!(
            out.status.success(),
            "{}{}",
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    // The exported layout has MANO's 10 shape coefficients; an eleventh is bad input.
    ok(&cams(
        d,
        &["hand", "-q", "--betas", "0.5,-1", "--mano", "open.npz", "-o", "x.glb"],
    ));
    let eleven = ["0.1"; 11].join(",");
    let out = cams(d, &["hand", "--betas", &eleven, "--mano", "open.npz", "-o", "x.glb"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
    assert!(String::from_utf8_lossy(&out.stderr).contains("11 shape coefficients"));
}
