//! MANO `.npz` files: the open hand round-trips; broken and hostile files give errors
//! that name the file and the array, never a panic.

use std::io::Write;
use std::path::{Path, PathBuf};

use cams_core::hand::{HandModel, HandParams};
use cams_io::{read_mano_npz, write_mano_npz};
use npyz::WriterBuilder;

fn fixture(dir: &Path) -> PathBuf {
    let path = dir.join("open.npz");
    write_mano_npz(&path, &HandModel::open().to_mano()).unwrap();
    path
}

/// Rewrites an archive with some entries replaced (`Some(bytes)`) or removed (`None`).
fn rewrite(src: &Path, dst: &Path, changes: &[(&str, Option<Vec<u8>>)]) {
    let mut archive = zip::ZipArchive::new(std::fs::File::open(src).unwrap()).unwrap();
    let mut out = zip::ZipWriter::new(std::fs::File::create(dst).unwrap());
    let opts = zip::write::SimpleFileOptions::default().compression_method(zip::CompressionMethod::Stored);
    let mut names: Vec<String> = archive.file_names().map(|n| n.unwrap().into_owned()).collect();
    names.sort();
    for name in names {
        let key = name.trim_end_matches(".npy");
        if changes.iter().any(|(k, _)| *k == key) {
            continue;
        }
        let mut bytes = Vec::new();
        std::io::copy(&mut archive.by_name(&name).unwrap(), &mut bytes).unwrap();
        out.start_file(name, opts).unwrap();
        out.write_all(&bytes).unwrap();
    }
    for (key, bytes) in changes {
        if let Some(bytes) = bytes {
            out.start_file(format!("{key}.npy"), opts).unwrap();
            out.write_all(bytes).unwrap();
        }
    }
    out.finish().unwrap();
}

fn npy_f64(shape: &[u64], data: &[f64]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut w = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut out)
        .begin_nd()
        .unwrap();
    w.extend(data.iter().copied()).unwrap();
    w.finish().unwrap();
    out
}

fn error_of(path: &Path) -> String {
    let err = read_mano_npz(path).expect_err("should be refused");
    assert!(err.is_input_error(), "{err}");
    let text = err.to_string();
    assert!(
        text.contains(&path.display().to_string()),
        "error names the file: {text}"
    );
    assert!(!text.contains('\n'), "one line: {text}");
    text
}

#[test]
fn the_open_hand_round_trips_through_npz() {
    let dir = tempfile::tempdir().unwrap();
    let path = fixture(dir.path());
    let arrays = read_mano_npz(&path).unwrap();
    assert_eq!(arrays, HandModel::open().to_mano());
    let model = HandModel::from_mano(arrays).unwrap();
    let (a, b) = (HandModel::open().shaped(&[]).unwrap(), model.shaped(&[]).unwrap());
    for (x, y) in a.rest_joints().iter().zip(b.rest_joints()) {
        assert!(x.distance(*y) < 1e-12);
    }
    let p = HandParams::default();
    assert_eq!(a.pose(&p).vertices().len(), b.pose(&p).vertices().len());
    // Writing is deterministic.
    let again = dir.path().join("again.npz");
    write_mano_npz(&again, &model.to_mano()).unwrap();
    assert_eq!(std::fs::read(&path).unwrap(), std::fs::read(&again).unwrap());
}

#[test]
fn a_missing_key_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let src = fixture(dir.path());
    let bad = dir.path().join("no-weights.npz");
    rewrite(&src, &bad, &[("weights", None)]);
    let e = error_of(&bad);
    assert!(e.contains("`weights`") && e.contains("missing"), "{e}");
}

#[test]
fn an_unknown_key_is_named_but_mano_extras_are_accepted() {
    let dir = tempfile::tempdir().unwrap();
    let src = fixture(dir.path());
    let bad = dir.path().join("extra.npz");
    rewrite(&src, &bad, &[("colour", Some(npy_f64(&[1], &[0.0])))]);
    let e = error_of(&bad);
    assert!(e.contains("`colour`") && e.contains("not a MANO key"), "{e}");
    let ok = dir.path().join("mano-extras.npz");
    rewrite(&src, &ok, &[("bs_style", Some(npy_f64(&[1], &[0.0])))]);
    read_mano_npz(&ok).unwrap();
}

#[test]
fn a_wrong_shape_is_described() {
    let dir = tempfile::tempdir().unwrap();
    let src = fixture(dir.path());
    let bad = dir.path().join("shape.npz");
    rewrite(&src, &bad, &[("kintree_table", Some(npy_f64(&[3, 16], &[0.0; 48])))]);
    let e = error_of(&bad);
    assert!(
        e.contains("`kintree_table`") && e.contains("expected shape (2, 16), found (3, 16)"),
        "{e}"
    );
}

#[test]
fn a_header_that_lies_about_its_size_is_refused_without_allocating() {
    let dir = tempfile::tempdir().unwrap();
    let src = fixture(dir.path());
    // A valid header claiming 10^12 elements, followed by 8 bytes of data.
    let mut header = "{'descr': '<f8', 'fortran_order': False, 'shape': (1000000000000,), }".to_string();
    while !(10 + header.len() + 1).is_multiple_of(64) {
        header.push(' ');
    }
    header.push('\n');
    let mut bytes = b"\x93NUMPY\x01\x00".to_vec();
    bytes.extend((header.len() as u16).to_le_bytes());
    bytes.extend(header.as_bytes());
    bytes.extend(0.0f64.to_le_bytes());
    let bad = dir.path().join("huge.npz");
    rewrite(&src, &bad, &[("hands_mean", Some(bytes))]);
    let e = error_of(&bad);
    assert!(e.contains("`hands_mean`") && e.contains("needs"), "{e}");
}

#[test]
fn truncated_and_foreign_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let src = fixture(dir.path());
    let bytes = std::fs::read(&src).unwrap();
    let cut = dir.path().join("cut.npz");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    error_of(&cut);
    let text = dir.path().join("text.npz");
    std::fs::write(&text, "not a zip").unwrap();
    assert!(error_of(&text).contains("not an .npz"));
}

#[test]
fn bad_values_are_caught_by_the_model() {
    let mut arrays = HandModel::open().to_mano();
    arrays.faces[7] = [0, 1, 99_999];
    let e = HandModel::from_mano(arrays).unwrap_err().to_string();
    assert!(e.contains("face 7"), "{e}");
    let mut arrays = HandModel::open().to_mano();
    arrays.kintree_parents[5] = 0;
    let e = HandModel::from_mano(arrays).unwrap_err().to_string();
    assert!(e.contains("joint 5"), "{e}");
    let mut arrays = HandModel::open().to_mano();
    arrays.weights[3][0] += 0.5;
    assert!(
        HandModel::from_mano(arrays)
            .unwrap_err()
            .to_string()
            .contains("vertex 3")
    );
    let mut arrays = HandModel::open().to_mano();
    arrays.tip_vertices = None;
    assert!(
        HandModel::from_mano(arrays)
            .unwrap_err()
            .to_string()
            .contains("tip_vertices")
    );
}
