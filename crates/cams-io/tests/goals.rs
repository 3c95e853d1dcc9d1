//! goals.toml: valid files become requests; every kind of mistake gives its error kind,
//! the right line and a message naming the file.

use std::path::Path;

use cams_core::hand::Hand;
use cams_core::mesh::TriMesh;
use cams_core::object::{ArticulatedObject, Category, Joint, JointKind, Part, Rigid};
use cams_io::{ExampleGoals, GoalsContext, GoalsErrorKind, example_goals_toml, parse_goals, write_obj};
use glam::DVec3;

/// A closed box mesh.
fn cuboid(lo: DVec3, hi: DVec3) -> TriMesh {
    let v: Vec<DVec3> = (0..8)
        .map(|i| {
            DVec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    let quads = [
        [0, 2, 3, 1],
        [4, 5, 7, 6],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 4, 6, 2],
        [1, 3, 7, 5],
    ];
    let triangles = quads
        .iter()
        .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
        .collect();
    TriMesh::new(v, triangles)
}

/// Stand-in for cams-shapes: a base and a lid on a hinge at the back top edge (or one
/// box for a rigid category).
fn generator(category: Category, _seed: u64, size: Option<f64>) -> Result<ArticulatedObject, String> {
    let w = size.unwrap_or(0.3);
    if !(0.05..=1.0).contains(&w) {
        return Err(format!("size {w} m is outside 0.05..1 m"));
    }
    let info = category.info();
    let base = cuboid(DVec3::new(-w / 2.0, 0.0, -0.1), DVec3::new(w / 2.0, 0.02, 0.1));
    let mut parts = vec![Part {
        name: info.parts[0].into(),
        mesh: base,
    }];
    let mut joints = Vec::new();
    if let Some(limits) = info.joint_limits {
        parts.push(Part {
            name: info.parts[1].into(),
            mesh: cuboid(DVec3::new(-w / 2.0, 0.0205, -0.1), DVec3::new(w / 2.0, 0.026, 0.1)),
        });
        joints.push(Joint {
            name: "hinge".into(),
            parent: 0,
            child: 1,
            kind: JointKind::Revolute {
                axis: DVec3::NEG_X,
                pivot: DVec3::new(0.0, 0.02, -0.1),
                limits,
            },
            parent_from_child_rest: Rigid::IDENTITY,
        });
    }
    Ok(ArticulatedObject {
        category: Some(category),
        parts,
        joints,
    })
}

fn parse(text: &str, path: &Path) -> Result<cams_core::request::SynthRequest, cams_io::Error> {
    let hand = Hand::open();
    let ctx = GoalsContext {
        generator: &generator,
        frames: hand.anatomical_frames(),
    };
    parse_goals(text, path, &ctx)
}

const LAPTOP: &str = r#"category = "laptop"
fps = 30

[object]
generate = { seed = 7 }

[hand]
preset = "relaxed"
wrist = [0.0, 0.1, 0.3]

[[stage]]
name = "approach"
duration_secs = 1.0

[[stage]]
name = "open"
duration_secs = 1.5
[stage.goal.lid]
angle_deg = 100
"#;

#[test]
fn a_laptop_file_becomes_a_request() {
    let r = parse(LAPTOP, Path::new("goals.toml")).unwrap();
    assert_eq!(r.category, Category::Laptop);
    assert_eq!(r.trajectory.num_frames(), 76);
    assert_eq!(r.trajectory.stage_end_frames, vec![30, 75]);
    assert!((r.goals.stages[1].end.joint_values[0] - 100f64.to_radians()).abs() < 1e-12);
    assert_eq!(r.initial_hand.wrist, DVec3::new(0.0, 0.1, 0.3));
}

/// Replaces the first occurrence of `from` in the laptop file.
fn laptop_with(from: &str, to: &str) -> String {
    assert!(LAPTOP.contains(from), "{from}");
    LAPTOP.replacen(from, to, 1)
}

#[test]
fn every_kind_of_mistake_is_reported_at_its_line() {
    let cases: Vec<(&str, String, GoalsErrorKind, usize, &str)> = vec![
        (
            "syntax",
            laptop_with("fps = 30", "fps = = 30"),
            GoalsErrorKind::Syntax,
            2,
            "",
        ),
        (
            "duplicate key",
            laptop_with("fps = 30", "fps = 30\nfps = 25"),
            GoalsErrorKind::Syntax,
            3,
            "duplicate key `fps`",
        ),
        (
            "unknown key",
            laptop_with("fps = 30", "fpz = 30"),
            GoalsErrorKind::UnknownKey,
            2,
            "did you mean `fps`",
        ),
        (
            "unknown nested key",
            laptop_with("duration_secs = 1.5", "duraton_secs = 1.5"),
            GoalsErrorKind::UnknownKey,
            17,
            "did you mean `duration_secs`",
        ),
        (
            "missing field",
            laptop_with("duration_secs = 1.0", "# no duration"),
            GoalsErrorKind::MissingField,
            0,
            "duration_secs",
        ),
        (
            "wrong type",
            laptop_with("fps = 30", "fps = \"fast\""),
            GoalsErrorKind::WrongType,
            2,
            "fps",
        ),
        (
            "nan",
            laptop_with("angle_deg = 100", "angle_deg = nan"),
            GoalsErrorKind::NotFinite,
            19,
            "finite",
        ),
        (
            "inf",
            laptop_with("fps = 30", "fps = inf"),
            GoalsErrorKind::NotFinite,
            2,
            "finite",
        ),
        (
            "zero duration",
            laptop_with("duration_secs = 1.0", "duration_secs = 0"),
            GoalsErrorKind::BadDuration,
            13,
            "positive",
        ),
        (
            "negative duration",
            laptop_with("duration_secs = 1.5", "duration_secs = -2"),
            GoalsErrorKind::BadDuration,
            17,
            "positive",
        ),
        (
            "shorter than a frame",
            laptop_with("duration_secs = 1.5", "duration_secs = 0.001"),
            GoalsErrorKind::BadDuration,
            17,
            "one frame",
        ),
        (
            "zero fps",
            laptop_with("fps = 30", "fps = 0"),
            GoalsErrorKind::BadDuration,
            2,
            "fps",
        ),
        (
            "angle beyond limit",
            laptop_with("angle_deg = 100", "angle_deg = 170"),
            GoalsErrorKind::JointLimit,
            19,
            "limits",
        ),
        (
            "off the hinge",
            laptop_with("angle_deg = 100", "position = [0.0, 0.3, 0.0]"),
            GoalsErrorKind::OffJoint,
            18,
            "away from any pose",
        ),
        (
            "unknown part",
            laptop_with("[stage.goal.lid]", "[stage.goal.lidd]"),
            GoalsErrorKind::UnknownPart,
            18,
            "did you mean `lid`",
        ),
        (
            "root has no joint",
            laptop_with("[stage.goal.lid]", "[stage.goal.base]"),
            GoalsErrorKind::WrongType,
            18,
            "root part",
        ),
        (
            "unknown category",
            laptop_with("\"laptop\"", "\"laptpo\""),
            GoalsErrorKind::UnknownCategory,
            1,
            "did you mean `laptop`",
        ),
        (
            "stage count",
            laptop_with("[[stage]]\nname = \"approach\"\nduration_secs = 1.0\n\n", ""),
            GoalsErrorKind::StageCount,
            0,
            "2 stages",
        ),
        (
            "pose too short",
            laptop_with("preset = \"relaxed\"", "pose = [0.0, 1.0]"),
            GoalsErrorKind::WrongType,
            8,
            "48",
        ),
        (
            "unknown preset",
            laptop_with("\"relaxed\"", "\"relaxd\""),
            GoalsErrorKind::WrongType,
            8,
            "did you mean `relaxed`",
        ),
        (
            "two rotation forms",
            laptop_with(
                "wrist = [0.0, 0.1, 0.3]",
                "rotation = { euler_deg = [0, 0, 0], quat_xyzw = [0, 0, 0, 1] }",
            ),
            GoalsErrorKind::WrongType,
            9,
            "exactly one",
        ),
        (
            "size refused",
            laptop_with("{ seed = 7 }", "{ seed = 7, size = 40.0 }"),
            GoalsErrorKind::Generate,
            5,
            "outside",
        ),
        (
            "a rotation of many turns",
            laptop_with(
                "wrist = [0.0, 0.1, 0.3]",
                "wrist = [0.0, 0.1, 0.3]\nrotation = { axis = [0, 1, 0], angle_deg = 1e300 }",
            ),
            GoalsErrorKind::OutOfRange,
            10,
            "more than two turns",
        ),
        (
            "a part kilometres away",
            laptop_with("angle_deg = 100", "position = [1e30, 0.0, 0.0]"),
            GoalsErrorKind::OutOfRange,
            19,
            "more than 1000 m from the origin",
        ),
        (
            "wrong array length",
            laptop_with("[0.0, 0.1, 0.3]", "[0.0, 0.1]"),
            GoalsErrorKind::WrongType,
            9,
            "wrist",
        ),
    ];
    for (name, text, kind, line, needle) in cases {
        let err = parse(&text, Path::new("dir/goals.toml")).expect_err(name);
        let cams_io::Error::Goals {
            kind: got,
            line: got_line,
            ..
        } = &err
        else {
            panic!("{name}: not a goals error: {err}");
        };
        let message = err.to_string();
        assert_eq!(*got, kind, "{name}: {message}");
        if line > 0 {
            assert_eq!(*got_line, line, "{name}: {message}");
        }
        assert!(message.starts_with("dir/goals.toml: line "), "{name}: {message}");
        assert!(message.contains(needle), "{name}: `{needle}` not in: {message}");
        assert!(!message.contains('\n'), "{name}: one line: {message}");
        assert!(err.is_input_error());
    }
}

#[test]
fn examples_of_every_category_parse_back() {
    let hand = Hand::open();
    for category in Category::ALL {
        let object = generator(category, 3, None).unwrap();
        let text = example_goals_toml(&ExampleGoals {
            category,
            seed: 3,
            object: &object,
            mesh_files: None,
            wrist: DVec3::new(0.0, 0.1, 0.3),
        });
        let r = parse(&text, Path::new("goals.toml")).unwrap_or_else(|e| panic!("{}: {e}\n{text}", category.name()));
        assert_eq!(r.goals.stages.len(), category.info().stages.len());
        assert!(r.initial_hand.is_finite());
        let _ = &hand;
    }
}

#[test]
fn mesh_parts_load_and_bad_meshes_are_reported() {
    let dir = tempfile::tempdir().unwrap();
    let object = generator(Category::Laptop, 0, None).unwrap();
    let files = vec!["base.obj".to_string(), "lid.obj".to_string()];
    for (part, file) in object.parts.iter().zip(&files) {
        write_obj(&dir.path().join(file), &part.mesh, &part.name).unwrap();
    }
    let text = example_goals_toml(&ExampleGoals {
        category: Category::Laptop,
        seed: 0,
        object: &object,
        mesh_files: Some(&files),
        wrist: DVec3::new(0.0, 0.1, 0.3),
    });
    let goals = dir.path().join("goals.toml");
    let r = parse(&text, &goals).unwrap();
    assert_eq!(r.object.parts[1].mesh.triangles.len(), 12);
    assert_eq!(r.object.joints[0].kind, object.joints[0].kind);

    let check = |text: &str, kind: GoalsErrorKind, needle: &str| {
        let err = parse(text, &goals).expect_err(needle);
        let message = err.to_string();
        assert!(
            matches!(&err, cams_io::Error::Goals { kind: k, .. } if *k == kind),
            "{message}"
        );
        assert!(message.contains(needle), "`{needle}` not in {message}");
    };
    check(
        &text.replace("lid.obj", "nothere.obj"),
        GoalsErrorKind::Mesh,
        "nothere.obj",
    );
    std::fs::write(
        dir.path().join("quad.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n",
    )
    .unwrap();
    check(
        &text.replace("lid.obj", "quad.obj"),
        GoalsErrorKind::Mesh,
        "quad.obj: line 5 (face 0): has 4 vertices",
    );
    std::fs::write(dir.path().join("flat.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").unwrap();
    check(&text.replace("lid.obj", "flat.obj"), GoalsErrorKind::Mesh, "degenerate");
    std::fs::write(dir.path().join("empty.obj"), "").unwrap();
    check(
        &text.replace("lid.obj", "empty.obj"),
        GoalsErrorKind::Mesh,
        "no triangles",
    );
    std::fs::write(dir.path().join("binary.obj"), [0xffu8, 0xfe, 0x00, 0x01]).unwrap();
    check(
        &text.replace("lid.obj", "binary.obj"),
        GoalsErrorKind::Mesh,
        "binary.obj",
    );
    check(
        &text.replace("name = \"lid\"", "name = \"screen\""),
        GoalsErrorKind::UnknownPart,
        "no part `screen`",
    );
    let one_part = text.replacen("[[object.part]]\nname = \"lid\"\nmesh = \"lid.obj\"\n", "", 1);
    check(&one_part, GoalsErrorKind::PartCount, "2 part(s)");
    check(
        &text.replace("kind = \"revolute\"", "kind = \"hinged\""),
        GoalsErrorKind::BadJoint,
        "unknown joint kind",
    );
    // A key of another kind of joint is not ignored.
    check(
        &text.replace("limits_deg = [", "limits_m = [0.0, 0.1]\nlimits_deg = ["),
        GoalsErrorKind::BadJoint,
        "a revolute joint has no `limits_m` (it takes `axis`, `pivot`, `limits_deg`)",
    );
    check(
        &text.replace("kind = \"revolute\"", "kind = \"prismatic\""),
        GoalsErrorKind::BadJoint,
        "a prismatic joint has no `pivot`",
    );
    // Meshes kilometres out are refused at their line.
    std::fs::write(dir.path().join("far.obj"), "v 0 0 0\nv 5e3 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    check(
        &text.replace("lid.obj", "far.obj"),
        GoalsErrorKind::Mesh,
        "far.obj: line 2 (vertex 2): [5000.0, 0.0, 0.0] lies more than 1000 m from the origin",
    );
}
