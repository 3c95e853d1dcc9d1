//! End to end: `cams eval` scores a written sequence; other files are refused with exit
//! code 2.

mod support;

use support::{cams, ok, root};

#[test]
fn eval_scores_a_replayed_sequence() {
    let dir = tempfile::tempdir().unwrap();
    let goals = root().join("assets/examples/kettle.toml");
    ok(&cams(
        dir.path(),
        &["replay", goals.to_str().unwrap(), "-q", "-o", "kettle.glb"],
    ));
    let json = ok(&cams(dir.path(), &["eval", "--json", "kettle.glb"]));
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    for key in [
        "penetration_percent",
        "max_penetration_m",
        "contact_movement",
        "articulation",
        "frames",
    ] {
        assert!(v.get(key).is_some(), "{key} in {v}");
    }
    let frames = v["frames"].as_u64().unwrap() as usize;
    assert_eq!(v["penetration_percent_per_frame"].as_array().unwrap().len(), frames);
    // A rigid object scores Art 1; the replayed hand never touches the kettle, so the
    // frames where it is lifted cannot be explained.
    assert_eq!(v["articulation"], 1.0);
    assert!(v["contact_movement"].as_f64().unwrap() < 0.9, "{v}");
    let text = ok(&cams(dir.path(), &["eval", "kettle.glb", "--frames"]));
    assert!(text.contains("Pen") && text.lines().count() > frames, "{text}");
    // With --frames, one record per frame, numbered as the table's rows.
    let json = ok(&cams(dir.path(), &["eval", "--json", "--frames", "kettle.glb"]));
    let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
    let records = v["per_frame"].as_array().unwrap();
    assert_eq!(records.len(), frames);
    for (i, r) in records.iter().enumerate() {
        assert_eq!(r["frame"], i, "{r}");
        assert!(r["max_depth_m"].is_number() && r["contacts"].is_number(), "{r}");
    }
}

#[test]
fn eval_refuses_files_that_are_not_sequences() {
    let dir = tempfile::tempdir().unwrap();
    ok(&cams(dir.path(), &["hand", "-q", "-o", "hand.glb"]));
    let out = cams(dir.path(), &["eval", "hand.glb"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("hand.glb") && err.contains("not a cams sequence"), "{err}");
    std::fs::write(dir.path().join("junk.glb"), b"glTF junk").unwrap();
    let out = cams(dir.path(), &["eval", "junk.glb"]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_missing_file_is_one_line_that_names_it_and_says_why_once() {
    let dir = tempfile::tempdir().unwrap();
    let out = cams(dir.path(), &["eval", "absent.glb"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("absent.glb"), "{err}");
    // The OS's reason, once: reporters that print an error's chain must not repeat it.
    let reason = std::fs::read(dir.path().join("absent.glb")).unwrap_err().to_string();
    assert_eq!(err.matches(reason.as_str()).count(), 1, "{err}");
}
