//! End to end: `cams example` writes goals that `cams check` accepts; the shipped
//! examples are current; bad goals exit with code 2 and a one-line message; tasks that
//! look like mistakes (mesh units, up axis, goals through the table, an initial hand in
//! the object) are warned about.

mod support;

use std::path::Path;

use support::{cams, ok, root};

const CATEGORIES: [&str; 5] = ["laptop", "bucket", "scissors", "pliers", "kettle"];

#[test]
fn example_then_check_for_every_category() {
    let dir = tempfile::tempdir().unwrap();
    for category in CATEGORIES {
        let out = format!("{category}-example");
        ok(&cams(dir.path(), &["example", category, "--seed", "3", "--out", &out]));
        let goals = format!("{out}/goals.toml");
        let summary = ok(&cams(dir.path(), &["check", &goals]));
        assert!(
            summary.contains(category) && summary.trim_end().ends_with("ok"),
            "{summary}"
        );
        let json = ok(&cams(dir.path(), &["check", "--json", &goals]));
        let v: serde_json::Value = serde_json::from_str(json.trim()).unwrap();
        assert_eq!(v["category"], category);
        assert!(v["frames"].as_u64().unwrap() > 30);
        assert_eq!(v["warnings"], serde_json::json!([]), "a sound task has none");
    }
}

#[test]
fn meshes_in_millimetres_or_z_up_goals_through_the_table_and_a_hand_inside_are_warned_about() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&cams(d, &["example", "laptop", "--meshes", "--out", "m"]));
    let out = cams(d, &["check", "m/goals.toml"]);
    assert!(out.stderr.is_empty(), "{}", String::from_utf8_lossy(&out.stderr));
    // The same meshes scaled to millimetres, and turned z-up.
    let remap = |name: &str, f: fn([f64; 3]) -> [f64; 3]| {
        std::fs::create_dir_all(d.join(name)).unwrap();
        for file in ["base.obj", "lid.obj", "goals.toml"] {
            let text = std::fs::read_to_string(d.join("m").join(file)).unwrap();
            let mapped: Vec<String> = text
                .lines()
                .map(|line| match line.strip_prefix("v ") {
                    Some(rest) if file.ends_with(".obj") => {
                        let v: Vec<f64> = rest.split_whitespace().map(|x| x.parse().unwrap()).collect();
                        let [x, y, z] = f([v[0], v[1], v[2]]);
                        format!("v {x} {y} {z}")
                    }
                    _ => line.to_string(),
                })
                .collect();
            std::fs::write(d.join(name).join(file), mapped.join("\n")).unwrap();
        }
    };
    remap("mm", |[x, y, z]| [x * 1000.0, y * 1000.0, z * 1000.0]);
    remap("zup", |[x, y, z]| [x, -z, y]);
    let json = |goals: &str| -> serde_json::Value {
        let out = cams(d, &["check", "--json", goals]);
        assert!(!out.stderr.is_empty(), "a warning on stderr too");
        serde_json::from_str(ok(&out).trim()).unwrap()
    };
    let mm = json("mm/goals.toml");
    assert!(
        mm["warnings"][0].as_str().unwrap().contains("are they in metres?"),
        "{mm}"
    );
    let zup = json("zup/goals.toml");
    assert!(zup["warnings"][0].as_str().unwrap().contains("a z-up mesh?"), "{zup}");
    // --quiet silences them.
    assert!(cams(d, &["check", "-q", "zup/goals.toml"]).stderr.is_empty());

    // A kettle put down 15 cm under where it was picked up.
    let kettle = std::fs::read_to_string(root().join("assets/examples/kettle.toml")).unwrap();
    let under = kettle.replacen("position = [0.0, 0.15, 0.0]", "position = [0.0, -0.15, 0.0]", 1);
    assert_ne!(under, kettle);
    write(d, "under.toml", &under);
    let v = json("under.toml");
    assert!(v["warnings"][0].as_str().unwrap().contains("below the table"), "{v}");

    // A hand that starts in the laptop's base, reaching through the table: frame 0 keeps
    // it there, so both are said.
    let laptop = std::fs::read_to_string(root().join("assets/examples/laptop.toml")).unwrap();
    let wrist = laptop.find("\nwrist = [").unwrap() + 1;
    let end = wrist + laptop[wrist..].find('\n').unwrap();
    write(
        d,
        "inside.toml",
        &format!("{}wrist = [0.0, 0.02, 0.05]{}", &laptop[..wrist], &laptop[end..]),
    );
    let v = json("inside.toml");
    let warnings: Vec<&str> = v["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w.as_str().unwrap())
        .collect();
    assert!(
        warnings.len() == 2 && warnings[0].contains("inside part `base`") && warnings[1].contains("below the table"),
        "{v}"
    );

    // Sound tasks a first version warned about: a kettle that starts raised and is put
    // down on the table, a laptop that starts open.
    let quiet = |name: &str, text: String| {
        write(d, name, &text);
        let out = cams(d, &["check", name]);
        assert!(
            out.stderr.is_empty(),
            "{name}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
    };
    quiet(
        "raised.toml",
        format!("{kettle}\n[object.start.kettle]\nposition = [0.0, 0.15, 0.0]\n"),
    );
    let meshes = std::fs::read_to_string(d.join("m/goals.toml")).unwrap();
    quiet(
        "m/open.toml",
        format!("{meshes}\n[object.start.lid]\nangle_deg = 90.0\n"),
    );
}

#[test]
fn an_example_with_meshes_checks_and_nothing_is_overwritten() {
    let dir = tempfile::tempdir().unwrap();
    ok(&cams(dir.path(), &["example", "laptop", "--meshes", "--out", "tmp"]));
    assert!(dir.path().join("tmp/lid.obj").exists());
    let summary = ok(&cams(dir.path(), &["check", "tmp/goals.toml"]));
    assert!(summary.contains("meshes base.obj, lid.obj"), "{summary}");
    // Joint limits past a full turn would make sequences no reader takes back.
    let goals = std::fs::read_to_string(dir.path().join("tmp/goals.toml")).unwrap();
    let start = goals.find("limits_deg = [").unwrap();
    let end = start + goals[start..].find(']').unwrap() + 1;
    let turned = format!("{}limits_deg = [0.0, 720.0]{}", &goals[..start], &goals[end..]);
    std::fs::write(dir.path().join("tmp/turned.toml"), turned).unwrap();
    let out = cams(dir.path(), &["check", "tmp/turned.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("limits_deg") && err.contains("passes a full turn"),
        "{err}"
    );
    // A second run refuses to replace the user's files.
    std::fs::write(dir.path().join("tmp/goals.toml"), "# mine").unwrap();
    let out = cams(dir.path(), &["example", "laptop", "--out", "tmp"]);
    assert_eq!(out.status.code(), Some(2));
    assert_eq!(
        std::fs::read_to_string(dir.path().join("tmp/goals.toml")).unwrap(),
        "# mine"
    );
    ok(&cams(
        dir.path(),
        &["example", "laptop", "--out", "tmp", "--force", "-q"],
    ));
    // An --out that is a file, and a seed TOML's signed integers cannot hold, are said so.
    std::fs::write(dir.path().join("afile"), "x").unwrap();
    let out = cams(dir.path(), &["example", "laptop", "--out", "afile"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--out afile: is a file, not a folder"), "{err}");
    let big = ["example", "laptop", "--out", "big", "--seed", "18446744073709551615"];
    assert_eq!(cams(dir.path(), &big).status.code(), Some(2));
    assert!(!dir.path().join("big").exists());
}

#[test]
fn the_shipped_examples_are_what_cams_example_writes() {
    let dir = tempfile::tempdir().unwrap();
    for category in CATEGORIES {
        let shipped = root().join("assets/examples").join(format!("{category}.toml"));
        let text = std::fs::read_to_string(&shipped).unwrap_or_else(|e| panic!("{}: {e}", shipped.display()));
        let seed = text
            .lines()
            .find_map(|l| l.strip_prefix("generate = { seed = "))
            .and_then(|r| r.trim_end_matches(" }").parse::<u64>().ok())
            .expect("a generated instance");
        ok(&cams(
            dir.path(),
            &["example", category, "--seed", &seed.to_string(), "--out", category],
        ));
        let fresh = std::fs::read_to_string(dir.path().join(category).join("goals.toml")).unwrap();
        assert_eq!(
            text, fresh,
            "assets/examples/{category}.toml is stale: rerun `cams example`"
        );
        ok(&cams(dir.path(), &["check", "-q", shipped.to_str().unwrap()]));
    }
}

fn write(dir: &Path, name: &str, text: &str) {
    std::fs::write(dir.join(name), text).unwrap();
}

#[test]
fn bad_goals_exit_2_with_the_file_line_and_key() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    ok(&cams(d, &["example", "laptop", "--out", "."]));
    let good = std::fs::read_to_string(d.join("goals.toml")).unwrap();
    let cases = [
        ("syntax.toml", good.replace("fps = 30", "fps = = 30"), "line 5"),
        ("typo.toml", good.replace("duration_secs = 1.5", "duraton_secs = 1.5"), "did you mean `duration_secs`"),
        ("nan.toml", good.replace("fps = 30", "fps = nan"), "`fps`: must be a finite number"),
        ("limit.toml", good.replace("angle_deg = 108.0", "angle_deg = 200"), "beyond joint `hinge`'s limits"),
        ("negative.toml", good.replace("duration_secs = 1.0", "duration_secs = -1.0"), "must be positive"),
        ("mesh.toml", good.replace("generate = { seed = 0 }", "[[object.part]]\nname = \"base\"\nmesh = \"missing.obj\"\n[[object.part]]\nname = \"lid\"\nmesh = \"missing.obj\""), "missing.obj"),
        ("category.toml", good.replace("category = \"laptop\"", "category = \"bucket\""), "has no part `lid`"),
        // A typo in a duration is an error, not hours of synthesis or an exhausted memory.
        ("long.toml", good.replace("duration_secs = 1.5", "duration_secs = 1e9"), "`stage[1].duration_secs`: the task would run past"),
        ("longer.toml", good.replace("duration_secs = 1.5", "duration_secs = 1e300"), "`stage[1].duration_secs`: the task would run past"),
        ("wrist4.toml", good.replace("wrist = [0.0, 0.1104, 0.3094]", "wrist = [0.0, 0.1104, 0.3094, 4]"), "expected 3 numbers"),
        ("far.toml", good.replace("wrist = [0.0, 0.1104, 0.3094]", "wrist = [0.0, 0.1104, 3e5]"), "`hand.wrist`: [0.0, 0.1104, 300000.0] is more than 100 m"),
    ];
    for (name, text, needle) in cases {
        assert_ne!(text, good, "{name}: the replacement must apply");
        write(d, name, &text);
        let out = cams(d, &["check", name]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{name}: {err}");
        assert_eq!(err.lines().count(), 1, "{name}: {err}");
        assert!(err.contains(name) && err.contains("line "), "{name}: {err}");
        assert!(err.contains(needle), "{name}: `{needle}` not in {err}");
        assert!(!err.contains("panicked"), "{name}: {err}");
    }
    let out = cams(d, &["check", "nothere.toml"]);
    assert_eq!(out.status.code(), Some(2));
    // Exactly the cap: 20 minutes at 30 fps, last frame 36,000.
    let twenty = good
        .replace("duration_secs = 1.0", "duration_secs = 600.0")
        .replace("duration_secs = 1.5", "duration_secs = 600.0");
    write(d, "twenty.toml", &twenty);
    ok(&cams(d, &["check", "twenty.toml", "-q"]));
    // The wrist is measured from the object, wherever the object starts.
    let away = good
        .replace(
            "generate = { seed = 0 }",
            "generate = { seed = 0 }\n[object.start.base]\nposition = [150.0, 0.0, 0.0]",
        )
        .replace("wrist = [0.0, 0.1104, 0.3094]", "wrist = [150.0, 0.1104, 0.3094]");
    write(d, "away.toml", &away);
    ok(&cams(d, &["check", "away.toml", "-q"]));
    // Not text, or not a file: still the user's input, at its place.
    std::fs::write(d.join("latin1.toml"), b"# caf\xe9\ncategory = \"laptop\"\n").unwrap();
    let out = cams(d, &["check", "latin1.toml"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("latin1.toml: line 1 column 6: is not UTF-8"), "{err}");
    let out = cams(d, &["check", "."]);
    assert_eq!(out.status.code(), Some(2), "{}", String::from_utf8_lossy(&out.stderr));
}

#[test]
fn the_readme_shows_the_shipped_laptop_goals() {
    let readme = std::fs::read_to_string(root().join("README.md")).unwrap();
    let laptop = std::fs::read_to_string(root().join("assets/examples/laptop.toml")).unwrap();
    assert!(
        readme.contains(laptop.trim_end()),
        "README.md's laptop goals.toml is stale"
    );
}
