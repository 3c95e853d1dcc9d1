//! Shared harness for the end-to-end tests: run the `cams` binary in a temporary
//! directory, and find the independent cross-check tools (Node's glTF-Validator, numpy).

#![allow(dead_code)] // Each test binary uses its own subset.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The workspace root.
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

/// Runs `cams` with `args` in `dir`.
pub fn cams(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_cams"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("cams runs")
}

/// Makes a three-demonstration laptop dataset of `seed` in `dir/out` (quietly, plus
/// `extra` arguments) and returns stdout.
pub fn small_laptop_dataset(dir: &Path, out: &str, seed: u64, extra: &[&str]) -> String {
    let seed = seed.to_string();
    let mut args = vec![
        "dataset",
        "--category",
        "laptop",
        "--count",
        "3",
        "--seed",
        &seed,
        "--out",
        out,
        "-q",
    ];
    args.extend_from_slice(extra);
    ok(&cams(dir, &args))
}

/// Asserts success and returns stdout.
pub fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "cams failed ({:?}):\n{}",
        out.status.code(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

/// Whether a cross-check tool is present. Without it the check is skipped with a note,
/// except when `CAMS_REQUIRE_CROSSCHECKS=1` (set by `.ci/run`), where it must exist.
pub fn have(tool: &str, probe: &mut Command) -> bool {
    present_or_skip(tool, probe.output().is_ok_and(|o| o.status.success()))
}

/// [`have`] for a tool whose presence was found out otherwise: notes the skip, or fails
/// under `CAMS_REQUIRE_CROSSCHECKS=1`.
pub fn present_or_skip(tool: &str, present: bool) -> bool {
    if !present {
        assert!(
            std::env::var("CAMS_REQUIRE_CROSSCHECKS").as_deref() != Ok("1"),
            "{tool} is required (CAMS_REQUIRE_CROSSCHECKS=1); .ci/run installs it"
        );
        eprintln!("note: {tool} not installed; skipping its cross-check (.ci/run installs it)");
    }
    present
}

/// Validates glTF files with the Khronos glTF-Validator; returns its JSON report lines.
pub fn validate_gltf(files: &[&Path]) -> Option<Vec<serde_json::Value>> {
    let script = root().join("tools/validate_gltf.mjs");
    let module = root().join("tools/node_modules/gltf-validator");
    let mut probe = Command::new("node");
    probe
        .arg("-e")
        .arg(format!("require({:?})", module.display().to_string()));
    if !have("gltf-validator (npm ci --prefix tools)", &mut probe) {
        return None;
    }
    let out = Command::new("node").arg(script).args(files).output().unwrap();
    let reports = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    Some(reports)
}

/// Runs a Python cross-check script from tools/ if numpy is available.
pub fn python_check(script: &str, args: &[&Path]) -> Option<Output> {
    python_check_with(script, args, &["numpy"])
}

/// Runs a Python cross-check script from tools/ if the given modules import.
pub fn python_check_with(script: &str, args: &[&Path], modules: &[&str]) -> Option<Output> {
    let mut probe = Command::new("python3");
    probe.args(["-c", &format!("import {}", modules.join(", "))]);
    if !have(&format!("python3 with {}", modules.join(", ")), &mut probe) {
        return None;
    }
    Some(
        Command::new("python3")
            .arg(root().join("tools").join(script))
            .args(args)
            .output()
            .unwrap(),
    )
}
