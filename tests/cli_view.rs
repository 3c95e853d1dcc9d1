//! End to end: `cams view --screenshot` renders PNGs headlessly (the hand and the object
//! visible, frames differ, penetration shows red), refuses bad input with exit code 2,
//! and the window opens under Xvfb, plays and closes cleanly.
//!
//! Rendering needs a graphics adapter (on a machine without a GPU, Mesa's lavapipe:
//! `apt-get install mesa-vulkan-drivers`), the window also Xvfb; without them these
//! tests are skipped with a note, except under `CAMS_REQUIRE_CROSSCHECKS=1`.

mod support;

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use support::{cams, ok, present_or_skip, root};

/// The background colour of a screenshot (the renderer's clear colour, sRGB).
fn is_background(p: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = p.0;
    r.abs_diff(229) <= 2 && g.abs_diff(231) <= 2 && b.abs_diff(236) <= 2
}

/// Pixels that are clearly red (penetrating hand vertices), not skin or object.
fn is_red(p: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = p.0;
    r > 150 && (g as u32) < r as u32 * 6 / 10 && (b as u32) < r as u32 * 6 / 10
}

/// Skin: red above green above blue, warm.
fn is_skin(p: &image::Rgba<u8>) -> bool {
    let [r, g, b, _] = p.0;
    r > 150 && r > g && g > b && r - b > 40 && !is_red(p)
}

/// The object's blue-greys.
fn is_object(p: &image::Rgba<u8>) -> bool {
    let [r, _, b, _] = p.0;
    b > r + 12 && b > 90 && !is_background(p)
}

fn count(img: &image::RgbaImage, f: impl Fn(&image::Rgba<u8>) -> bool) -> usize {
    img.pixels().filter(|p| f(p)).count()
}

/// Runs a screenshot; `None` (after a note) when there is no graphics adapter.
fn screenshot(dir: &Path, args: &[&str]) -> Option<image::RgbaImage> {
    let out = cams(dir, &[&["view", "-q"], args].concat());
    let stderr = String::from_utf8_lossy(&out.stderr);
    if !present_or_skip(
        "a graphics adapter (apt-get install mesa-vulkan-drivers)",
        !stderr.contains("no graphics adapter"),
    ) {
        return None;
    }
    ok(&out);
    let i = args.iter().position(|a| *a == "--screenshot").unwrap();
    Some(image::open(dir.join(args[i + 1])).unwrap().to_rgba8())
}

fn replay_laptop(dir: &Path) {
    let goals = root().join("assets/examples/laptop.toml");
    ok(&cams(
        dir,
        &["replay", goals.to_str().unwrap(), "-q", "-o", "laptop.glb"],
    ));
}

#[test]
fn screenshots_show_the_hand_and_the_object_and_frames_differ() {
    let dir = tempfile::tempdir().unwrap();
    replay_laptop(dir.path());
    let args = ["laptop.glb", "--size", "480x270", "--overlays", "none"];
    let Some(first) = screenshot(dir.path(), &[&args[..], &["--screenshot", "f0.png"]].concat()) else {
        return;
    };
    let last = screenshot(
        dir.path(),
        &[&args[..], &["--screenshot", "f75.png", "--frame", "75"]].concat(),
    )
    .unwrap();
    assert_eq!(first.dimensions(), (480, 270));
    let total = (480 * 270) as f64;
    for img in [&first, &last] {
        // The laptop and the hand fill a good part of the frame but not all of it.
        let covered = (total as usize - count(img, is_background)) as f64 / total;
        assert!((0.05..0.6).contains(&covered), "coverage {covered}");
        let skin = count(img, is_skin) as f64 / total;
        let object = count(img, is_object) as f64 / total;
        assert!((0.005..0.3).contains(&skin), "hand pixels {skin}");
        assert!((0.03..0.5).contains(&object), "object pixels {object}");
        assert_eq!(count(img, is_red), 0, "no overlays, no red");
    }
    // The lid opens and the hand rides with it.
    let changed = first.pixels().zip(last.pixels()).filter(|(a, b)| a != b).count() as f64 / total;
    assert!(changed > 0.03, "{changed} of the pixels changed");
    // The same frame renders the same picture.
    let again = screenshot(dir.path(), &[&args[..], &["--screenshot", "again.png"]].concat()).unwrap();
    assert_eq!(again, first);
}

#[test]
fn penetration_highlighting_turns_a_sinking_hand_red() {
    let dir = tempfile::tempdir().unwrap();
    replay_laptop(dir.path());
    // Move the hand (which hovers in front of the laptop) down and back into it.
    let mut seq = cams_io::read_sequence_glb(&dir.path().join("laptop.glb")).unwrap();
    for params in &mut seq.hand_params {
        params.wrist += glam::DVec3::new(0.0, -0.09, -0.1);
    }
    let hand = cams_core::hand::Hand::open();
    cams_io::write_sequence_glb(&dir.path().join("sunk.glb"), &seq, &hand).unwrap();
    let args = ["sunk.glb", "--size", "640x360"];
    let Some(plain) = screenshot(
        dir.path(),
        &[&args[..], &["--screenshot", "a.png", "--overlays", "grid"]].concat(),
    ) else {
        return;
    };
    let shown = screenshot(
        dir.path(),
        &[&args[..], &["--screenshot", "b.png", "--overlays", "grid,contacts"]].concat(),
    )
    .unwrap();
    let (before, after) = (count(&plain, is_red), count(&shown, is_red));
    assert_eq!(before, 0);
    // The fingertips inside the laptop: a few hundred pixels at this size.
    assert!(after > 100, "{after} red pixels");
    // The hand that only rides with the lid does not penetrate: no red there.
    let clean = screenshot(
        dir.path(),
        &["laptop.glb", "--size", "480x270", "--screenshot", "c.png"],
    )
    .unwrap();
    assert!(
        count(&clean, is_red) < after / 10,
        "{} red pixels",
        count(&clean, is_red)
    );
}

#[test]
fn bad_input_is_refused_with_exit_code_2() {
    let dir = tempfile::tempdir().unwrap();
    replay_laptop(dir.path());
    std::fs::write(dir.path().join("junk.glb"), b"glTF junk").unwrap();
    let original = std::fs::read(dir.path().join("laptop.glb")).unwrap();
    for (args, needle) in [
        (&["junk.glb", "--screenshot", "x.png"][..], "junk.glb"),
        (
            &["laptop.glb", "--screenshot", "x.png", "--frame", "76"][..],
            "--frame 76: the sequence has frames 0 to 75",
        ),
        (
            &["laptop.glb", "laptop.glb", "--screenshot", "x.png", "--frame", "76"][..],
            "the longest of the 2 sequences has frames 0 to 75",
        ),
        (&["laptop.glb", "--screenshot", "laptop.glb"][..], "would replace"),
        (
            &["laptop.glb", "--screenshot", "x.png", "--size", "12"][..],
            "WIDTHxHEIGHT",
        ),
        (
            &["laptop.glb", "--screenshot", "x.png", "--overlays", "bones"][..],
            "bones",
        ),
    ] {
        let out = cams(dir.path(), &[&["view"], args].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
    }
    assert_eq!(std::fs::read(dir.path().join("laptop.glb")).unwrap(), original);
    assert!(!dir.path().join("x.png").exists());
}

/// An X server on a free display, stopped when dropped.
struct Xvfb(Child, String);

impl Xvfb {
    fn start() -> Option<Xvfb> {
        let mut probe = Command::new("sh");
        probe.args(["-c", "command -v Xvfb"]);
        if !support::have("Xvfb (apt-get install xvfb)", &mut probe) {
            return None;
        }
        // -displayfd picks a free display and writes its number to stdout when ready.
        let mut child = Command::new("Xvfb")
            .args(["-displayfd", "1", "-screen", "0", "1280x1024x24", "-nolisten", "tcp"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        Some(Xvfb(child, format!(":{}", line.trim())))
    }
}

impl Drop for Xvfb {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn the_window_opens_plays_and_closes_under_xvfb() {
    let dir = tempfile::tempdir().unwrap();
    replay_laptop(dir.path());
    std::fs::write(dir.path().join("junk.glb"), b"glTF junk").unwrap();
    let Some(x) = Xvfb::start() else {
        return;
    };
    let runtime = dir.path().join("xdg");
    std::fs::create_dir(&runtime).unwrap();
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&runtime, std::fs::Permissions::from_mode(0o700)).unwrap();
    }
    let mut child = Command::new(env!("CARGO_BIN_EXE_cams"))
        .args(["view", "--json", "laptop.glb", "junk.glb", "--quit-after-frames", "60"])
        .current_dir(dir.path())
        .env("DISPLAY", &x.1)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env_remove("WAYLAND_DISPLAY")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(120) {
            let _ = child.kill();
            panic!("the window did not close within 120 s");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let out = child.wait_with_output().unwrap();
    let stdout = ok(&out);
    let report: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap();
    // The close takes effect after the frame that asks for it.
    assert!(report["frames_drawn"].as_u64().unwrap() >= 60, "{report}");
    assert_eq!(report["files_open"], 1, "{report}");
    assert!(report["played_secs"].as_f64().unwrap() > 0.0, "{report}");
    assert!(report["last_frame"].as_u64().unwrap() > 0, "playback moved: {report}");
    // The broken file is a message in the window, not a crash.
    let messages = report["messages"].as_array().unwrap();
    assert!(
        messages.len() == 1 && messages[0].as_str().unwrap().contains("junk.glb"),
        "{report}"
    );
    // With nothing that opens, the window has shown nothing asked for: exit 2.
    let out = Command::new(env!("CARGO_BIN_EXE_cams"))
        .args(["view", "junk.glb", "--quit-after-frames", "2"])
        .current_dir(dir.path())
        .env("DISPLAY", &x.1)
        .env("XDG_RUNTIME_DIR", &runtime)
        .env_remove("WAYLAND_DISPLAY")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("warning:") && err.contains("no file opened: ") && err.contains("junk.glb"),
        "{err}"
    );
}
