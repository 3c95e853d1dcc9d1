//! Sequences as .glb: every category round-trips bit for bit; other and broken files are
//! refused with an error, never a panic.

use std::path::Path;

use cams_core::hand::{Hand, Preset};
use cams_core::object::{Category, GoalSequence, ObjectTrajectory, Rigid};
use cams_core::plan::{CamsPlan, ContactTarget, FingerEmbedding, FingerState, StagePlan};
use cams_core::request::default_initial_hand;
use cams_core::sequence::{ManipulationSequence, ride_with};
use cams_io::{GlbWriter, MeshData, parse_sequence_glb, sequence_glb};
use glam::DVec3;

fn sequence(category: Category, seed: u64) -> (ManipulationSequence, Hand) {
    let hand = Hand::open();
    let object = cams_shapes::generate(category, seed, &cams_shapes::Overrides::default());
    let start = object.rest_state(Rigid::IDENTITY);
    let goals = GoalSequence::category_default(category, start.clone());
    let trajectory = ObjectTrajectory::new(&goals, 24.0).unwrap();
    let initial = default_initial_hand(&object, &start, hand.anatomical_frames(), Preset::Pinch);
    let part = category.info().moving_part.unwrap_or(0);
    let inv = object.part_poses(&start)[part].inverse();
    let params = trajectory
        .states
        .iter()
        .map(|s| ride_with(&initial, &inv, &object.part_poses(s)[part]))
        .collect();
    let stages = goals
        .stages
        .iter()
        .zip(&trajectory.stage_end_frames)
        .map(|(s, e)| (s.name.clone(), *e))
        .collect();
    let mut seq = ManipulationSequence::new(
        24.0,
        Some(category),
        &hand,
        Vec::new(),
        params,
        object,
        trajectory.states.clone(),
        stages,
    )
    .unwrap();
    // Exercise the optional data too.
    let n = seq.num_frames();
    seq.contacts[n / 2] = [true, false, true, false, false];
    seq.frame_metrics
        .insert("penetration_percent".into(), (0..n).map(|i| i as f64 / 7.0).collect());
    seq.summary_metrics.insert("contact_movement".into(), 0.1 + 0.2);
    seq.plan = Some(plan(seq.stage_end_frames.len(), seq.object.parts.len()));
    (seq, hand)
}

/// A plan with every kind of entry, and numbers that do not print short.
fn plan(stages: usize, parts: usize) -> CamsPlan {
    let v = |k: f64| DVec3::new(k / 7.0, -k / 3.0, 0.1 + k * 0.2);
    let state = |k: f64| FingerState {
        start: FingerEmbedding {
            tip_offset: v(k),
            directions: [v(1.0).normalize(), v(2.0).normalize(), v(3.0).normalize(), DVec3::X],
        },
        end: FingerEmbedding::default(),
        contact: k / 9.0,
        near: 1.0,
    };
    CamsPlan {
        num_parts: parts,
        contacts: (0..stages)
            .map(|t| {
                (0..parts)
                    .map(|p| {
                        std::array::from_fn(|f| {
                            ((f + p + t) % 2 == 0).then(|| ContactTarget {
                                npcs: v(f as f64),
                                normal_npcs: v(1.0 + t as f64).normalize(),
                            })
                        })
                    })
                    .collect()
            })
            .collect(),
        stages: (0..stages)
            .map(|s| StagePlan {
                times: vec![0.0, 1.0 / 3.0, 1.0],
                states: (0..3).map(|k| vec![[state((s + k) as f64); 5]; parts]).collect(),
            })
            .collect(),
    }
}

#[test]
fn every_category_round_trips_bit_for_bit() {
    for category in Category::ALL {
        let (seq, hand) = sequence(category, 5);
        let bytes = sequence_glb(&seq, &hand).unwrap();
        let back = parse_sequence_glb(&bytes, Path::new("seq.glb")).unwrap();
        assert!(back.plan.is_some());
        assert_eq!(back, seq, "{}", category.name());
        // Deterministic bytes.
        assert_eq!(sequence_glb(&seq, &hand).unwrap(), bytes);
    }
}

#[test]
fn the_glb_animates_named_nodes_with_one_key_per_frame() {
    let (seq, hand) = sequence(Category::Laptop, 1);
    let bytes = sequence_glb(&seq, &hand).unwrap();
    let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
    let names: Vec<&str> = gltf.nodes().filter_map(|n| n.name()).collect();
    for name in ["hand", "wrist", "index1", "thumb3", "base", "lid"] {
        assert!(names.contains(&name), "{name} in {names:?}");
    }
    // The lid hangs under the base.
    let base = gltf.nodes().find(|n| n.name() == Some("base")).unwrap();
    assert!(base.children().any(|c| c.name() == Some("lid")));
    let anim = gltf.animations().next().unwrap();
    assert_eq!(gltf.animations().count(), 1);
    for channel in anim.channels() {
        assert_eq!(channel.sampler().input().count(), seq.num_frames());
    }
    // Wrist translation + 16 rotations + 2 per part.
    assert_eq!(anim.channels().count(), 1 + 16 + 2 * 2);
    let skin = gltf.skins().next().unwrap();
    assert_eq!(skin.joints().count(), 16);
}

fn error_of(bytes: &[u8]) -> String {
    let Err(err) = parse_sequence_glb(bytes, Path::new("bad.glb")) else {
        panic!("a broken file was accepted");
    };
    assert!(err.is_input_error());
    let text = err.to_string();
    assert!(text.starts_with("bad.glb: ") && !text.contains('\n'), "{text}");
    text
}

#[test]
fn other_and_broken_files_are_refused() {
    let (seq, hand) = sequence(Category::Kettle, 2);
    let bytes = sequence_glb(&seq, &hand).unwrap();
    // Truncated anywhere.
    for cut in [0, 11, 40, bytes.len() / 3, bytes.len() - 5] {
        error_of(&bytes[..cut]);
    }
    // A glTF that is not a cams sequence.
    let mut plain = GlbWriter::new();
    plain.add_mesh(&MeshData {
        name: "tri",
        positions: &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
        normals: &[[0.0, 0.0, 1.0]; 3],
        triangles: &[[0, 1, 2]],
        color: [1.0; 4],
    });
    assert!(error_of(&plain.finish().unwrap()).contains("not a cams sequence"));
    // Tampered data inside the extras: counts that do not match, a hostile frame count,
    // indices past the end. Replacements keep the length (padded with JSON spaces), so
    // the GLB container stays valid and the cams data itself must be caught.
    let frames = format!("\"frames\":{}", seq.num_frames());
    for (from, to, needle) in [
        (frames.as_str(), "\"frames\":3", "hand_params"),
        (frames.as_str(), "\"frames\":99", "hand_params"),
        ("\"format\":\"cams-sequence\"", "\"format\":\"cams-sequenci\"", "format"),
        ("\"model\":\"open\"", "\"model\":\"opem\"", "unknown hand model"),
        ("\"fps\":24.0", "\"fps\":-1.0", "fps"),
    ] {
        let at = bytes
            .windows(from.len())
            .position(|w| w == from.as_bytes())
            .unwrap_or_else(|| panic!("{from}"));
        let mut patched = to.as_bytes().to_vec();
        patched.resize(from.len(), b' ');
        let mut tampered = bytes.clone();
        tampered[at..at + from.len()].copy_from_slice(&patched);
        let e = error_of(&tampered);
        assert!(e.contains(needle), "`{needle}` not in {e}");
    }
    error_of(b"not a glb at all");

    // Extras of the wrong shape are said in the file's terms, not the reader's types.
    let e = error_of(&with_cams_data(&bytes, |cams| *cams = "hello".into()));
    assert!(
        e.contains("expected a cams sequence") && !e.contains("SequenceJson"),
        "{e}"
    );
    // A value of the wrong type is named by its key, not by a byte offset.
    let e = error_of(&with_cams_data(&bytes, |cams| cams["fps"] = "thirty".into()));
    assert!(e.contains("bad.glb: scenes[0].extras.cams.fps: invalid type"), "{e}");
}

/// The GLB `bytes` with its cams data (the scene's extras) edited.
fn with_cams_data(bytes: &[u8], edit: impl FnOnce(&mut serde_json::Value)) -> Vec<u8> {
    let json_len = u32::from_le_bytes(bytes[12..16].try_into().unwrap()) as usize;
    let mut json: serde_json::Value = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    edit(&mut json["scenes"][0]["extras"]["cams"]);
    let mut text = serde_json::to_vec(&json).unwrap();
    text.resize(text.len().next_multiple_of(4), b' ');
    let rest = &bytes[20 + json_len..];
    let mut glb = bytes[..8].to_vec();
    glb.extend_from_slice(&((20 + text.len() + rest.len()) as u32).to_le_bytes());
    glb.extend_from_slice(&(text.len() as u32).to_le_bytes());
    glb.extend_from_slice(b"JSON");
    glb.extend_from_slice(&text);
    glb.extend_from_slice(rest);
    glb
}

#[test]
fn motions_no_goals_file_could_give_are_refused() {
    let (seq, hand) = sequence(Category::Laptop, 1);
    let bytes = sequence_glb(&seq, &hand).unwrap();
    assert!(parse_sequence_glb(&with_cams_data(&bytes, |_| {}), Path::new("ok.glb")).is_ok());
    type Edit = fn(&mut serde_json::Value);
    let cases: [(Edit, &str); 6] = [
        (
            |c| c["category"] = "kettle".into(),
            "`category` is kettle, whose parts are [\"kettle\"]",
        ),
        (|c| c["fps"] = 1e308.into(), "more than 1000"),
        (
            |c| c["hand_params"][3] = 1e308.into(),
            "frame 0: joint 1 turns 1.000e308 rad",
        ),
        // Frame 2's wrist (51 numbers a frame, the wrist last).
        (|c| c["hand_params"][2 * 51 + 48] = 1e6.into(), "frame 2: [1000000.0"),
        (
            |c| c["object_states"][4]["joints"][0] = 100.0.into(),
            "outside its limits",
        ),
        (
            |c| c["object"]["parts"][1]["vertices"][0] = 1e300.into(),
            "more than 1000 m from the origin",
        ),
    ];
    for (edit, needle) in cases {
        let e = error_of(&with_cams_data(&bytes, edit));
        assert!(e.contains(needle), "`{needle}` not in {e}");
    }
}
