//! Triangle meshes from OBJ (tobj) and glTF / GLB (gltf) files, and OBJ output.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use cams_core::mesh::{MAX_COORDINATE_M, TriMesh, face_key, has_no_area, within_reach};
use glam::{DMat4, DVec3};

use crate::{Error, write_atomic};

/// Largest mesh file read, bytes (a part of a hand-held object needs far less).
const MAX_MESH_BYTES: u64 = 512 << 20;

/// Reads a triangle mesh from `.obj`, `.gltf` or `.glb`. Every object or primitive in
/// the file is merged (glTF node transforms applied). Polygons that are not triangles,
/// empty files and degenerate triangles are errors naming the face.
pub fn read_mesh(path: &Path) -> Result<TriMesh, Error> {
    let meta = std::fs::metadata(path).map_err(|e| Error::io(path, e))?;
    if meta.len() > MAX_MESH_BYTES {
        return Err(Error::invalid(
            path,
            "file",
            format!("is {} bytes, larger than a mesh cams reads", meta.len()),
        ));
    }
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase)
        .unwrap_or_default();
    let mesh = match ext.as_str() {
        "obj" => read_obj(path)?,
        "gltf" | "glb" => read_gltf(path)?,
        other => {
            return Err(Error::invalid(
                path,
                "file name",
                format!("unknown mesh format `.{other}` (expected .obj, .gltf or .glb)"),
            ));
        }
    };
    if let Some(defect) = mesh.defect() {
        return Err(Error::invalid(path, "mesh", defect.to_string()));
    }
    Ok(mesh)
}

/// The files [`read_mesh`] reads for `path`: the file itself and, for a `.gltf`, the
/// buffer files its URIs name (so that a command can check that no output replaces any).
pub fn mesh_files(path: &Path) -> Vec<PathBuf> {
    let mut files = vec![path.to_path_buf()];
    let is_gltf = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("gltf"));
    if is_gltf
        && let Ok(bytes) = std::fs::read(path)
        && let Ok(gltf) = gltf::Gltf::from_slice(&bytes)
    {
        let dir = path.parent().unwrap_or(Path::new("."));
        files.extend(gltf.buffers().filter_map(|buffer| match buffer.source() {
            gltf::buffer::Source::Uri(uri) if !uri.starts_with("data:") => Some(dir.join(uri)),
            _ => None,
        }));
    }
    files
}

fn read_obj(path: &Path) -> Result<TriMesh, Error> {
    let bytes = Error::read_capped(path, MAX_MESH_BYTES, "mesh")?;
    // tobj drops faces of fewer than three vertices, names no face for an index out of
    // range, and renumbers vertices: these are found here first, at their line. (Binary
    // files are left to tobj.)
    if let Ok(text) = std::str::from_utf8(&bytes) {
        check_obj_lines(path, text)?;
    }
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: false,
        ignore_points: true,
        ignore_lines: true,
    };
    let (models, _materials) = tobj::load_obj_buf(&mut bytes.as_slice(), &options, |_| {
        Err(tobj::LoadError::OpenFileFailed)
    })
    .map_err(|e| Error::invalid(path, "OBJ", format!("cannot be read: {e}")))?;
    let mut mesh = TriMesh::default();
    let mut face_base = 0usize;
    for model in &models {
        let m = &model.mesh;
        if let Some((i, n)) = m.face_arities.iter().enumerate().find(|(_, n)| **n != 3) {
            return Err(Error::invalid(
                path,
                format!("face {}", face_base + i),
                format!("has {n} vertices; cams needs triangles (triangulate the mesh on export)"),
            ));
        }
        let base = mesh.vertices.len() as u32;
        mesh.vertices
            .extend(m.positions.chunks_exact(3).map(|p| DVec3::new(p[0], p[1], p[2])));
        mesh.triangles.extend(
            m.indices
                .chunks_exact(3)
                .map(|t| [t[0] + base, t[1] + base, t[2] + base]),
        );
        face_base += m.indices.len() / 3;
    }
    Ok(mesh)
}

/// The OBJ's lines, each error at its line: every vertex has three finite numbers within
/// [`MAX_COORDINATE_M`]; every face is a triangle, each vertex index (1-based, or
/// negative: back from the latest vertex) an integer that names a vertex of the file, and
/// has area. Vertices are numbered as the file's faces name them (from 1), faces from 0,
/// as elsewhere in errors.
fn check_obj_lines(path: &Path, text: &str) -> Result<(), Error> {
    // A tag alone on its line (`f`) is that element, empty: an error at its line too.
    let is = |line: &str, tag: &str| {
        line.strip_prefix(tag)
            .is_some_and(|r| r.trim().is_empty() || r.starts_with([' ', '\t']))
    };
    let total = text.lines().filter(|l| is(l.trim_start(), "v")).count() as i64;
    // The vertices so far.
    let mut positions: Vec<DVec3> = Vec::new();
    let mut face = 0usize;
    // Each face's vertices as `face_key` writes them, with the face.
    let mut faces: std::collections::HashMap<[u32; 3], usize> = std::collections::HashMap::new();
    for (number, line) in text.lines().enumerate() {
        let line = line.trim_start();
        let fields = || line[1..].split('#').next().unwrap_or("").split_whitespace();
        if is(line, "v") {
            let xyz: Vec<f64> = fields().take(3).map_while(|t| t.parse().ok()).collect();
            let place = || format!("line {} (vertex {})", number + 1, positions.len() + 1);
            // (Numbers after the third, a weight or a colour, are not positions.)
            let [x, y, z] = xyz[..] else {
                return Err(Error::invalid(
                    path,
                    place(),
                    format!("`{}`: a vertex needs three numbers x y z", line.trim_end()),
                ));
            };
            let p = DVec3::new(x, y, z);
            if !p.is_finite() {
                return Err(Error::invalid(path, place(), "is not finite"));
            }
            if !within_reach(p) {
                return Err(Error::invalid(
                    path,
                    place(),
                    format!(
                        "{:?} lies more than {MAX_COORDINATE_M} m from the origin (coordinates are metres)",
                        p.to_array()
                    ),
                ));
            }
            positions.push(p);
            continue;
        }
        if !is(line, "f") {
            continue;
        }
        let place = || format!("line {} (face {face})", number + 1);
        let corners: Vec<&str> = fields().collect();
        if corners.len() != 3 {
            let why = if corners.len() < 3 {
                "a face needs at least 3"
            } else {
                "cams needs triangles (triangulate the mesh on export)"
            };
            return Err(Error::invalid(
                path,
                place(),
                format!("has {} vertices; {why}", corners.len()),
            ));
        }
        let mut resolved = Vec::with_capacity(corners.len());
        for corner in &corners {
            let Ok(index) = corner.split('/').next().unwrap_or("").parse::<i64>() else {
                return Err(Error::invalid(
                    path,
                    place(),
                    format!("`{corner}` is not a vertex index (an integer, optionally with /texture/normal)"),
                ));
            };
            let seen = positions.len() as i64;
            let valid = if index > 0 {
                index <= total
            } else {
                index < 0 && -index <= seen
            };
            if !valid {
                return Err(Error::invalid(
                    path,
                    place(),
                    format!("vertex index {index} names no vertex (the file has {total})"),
                ));
            }
            resolved.push(if index > 0 { index - 1 } else { seen + index } as usize);
        }
        if let [i, j, k] = resolved[..] {
            let repeated = i == j || j == k || i == k;
            // A vertex declared after the face is left to the mesh's own check.
            let at = |i: usize| positions.get(i).copied();
            let no_area = matches!((at(i), at(j), at(k)), (Some(a), Some(b), Some(c)) if has_no_area([a, b, c]));
            if repeated || no_area {
                return Err(Error::invalid(
                    path,
                    place(),
                    "is degenerate (a vertex repeated, or zero area)",
                ));
            }
            let key = face_key([i, j, k].map(|v| v as u32));
            if let Some(first) = faces.insert(key, face) {
                return Err(Error::invalid(path, place(), format!("repeats face {first}")));
            }
        }
        face += 1;
    }
    Ok(())
}

fn read_gltf(path: &Path) -> Result<TriMesh, Error> {
    let bytes = Error::read_capped(path, MAX_MESH_BYTES, "mesh")?;
    let gltf = gltf::Gltf::from_slice(&bytes).map_err(|e| Error::invalid(path, "glTF", e.to_string()))?;
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut buffers: Vec<Vec<u8>> = Vec::new();
    for buffer in gltf.buffers() {
        let data = match buffer.source() {
            gltf::buffer::Source::Bin => gltf
                .blob
                .clone()
                .ok_or_else(|| Error::invalid(path, "buffer 0", "the GLB has no binary chunk"))?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                return Err(Error::invalid(
                    path,
                    format!("buffer {}", buffer.index()),
                    "embedded data: URIs are not supported; export as .glb or with a separate .bin",
                ));
            }
            gltf::buffer::Source::Uri(uri) => {
                // Named from the .gltf that refers to it: the buffer file alone says not why.
                let file = dir.join(uri);
                std::fs::read(&file).map_err(|e| {
                    Error::invalid(
                        path,
                        format!("buffer {}", buffer.index()),
                        format!("{}: {e}", file.display()),
                    )
                })?
            }
        };
        if data.len() < buffer.length() {
            return Err(Error::invalid(
                path,
                format!("buffer {}", buffer.index()),
                format!("declares {} bytes but has {}", buffer.length(), data.len()),
            ));
        }
        buffers.push(data);
    }
    let scene = gltf
        .default_scene()
        .or_else(|| gltf.scenes().next())
        .ok_or_else(|| Error::invalid(path, "scenes", "the file has no scene"))?;
    let mut mesh = TriMesh::default();
    let mut stack: Vec<(gltf::Node, DMat4)> = scene.nodes().map(|n| (n, DMat4::IDENTITY)).collect();
    let mut visited = 0usize;
    while let Some((node, parent)) = stack.pop() {
        visited += 1;
        if visited > gltf.nodes().len() {
            return Err(Error::invalid(path, "nodes", "the node hierarchy has a cycle"));
        }
        let local = DMat4::from_cols_array_2d(&node.transform().matrix().map(|c| c.map(f64::from)));
        let world = parent * local;
        if let Some(m) = node.mesh() {
            for prim in m.primitives() {
                let place = format!("mesh {} primitive {}", m.index(), prim.index());
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    return Err(Error::invalid(
                        path,
                        place,
                        format!("is {:?}, not triangles", prim.mode()),
                    ));
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| d.as_slice()));
                let positions: Vec<DVec3> = reader
                    .read_positions()
                    .ok_or_else(|| Error::invalid(path, &place, "has no POSITION"))?
                    .map(|p| world.transform_point3(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
                    .collect();
                let indices: Vec<u32> = match reader.read_indices() {
                    Some(ix) => ix.into_u32().collect(),
                    None => (0..positions.len() as u32).collect(),
                };
                if !indices.len().is_multiple_of(3) {
                    return Err(Error::invalid(path, place, "index count is not a multiple of 3"));
                }
                let base = mesh.vertices.len() as u32;
                if let Some(bad) = indices.iter().find(|i| **i as usize >= positions.len()) {
                    return Err(Error::invalid(
                        path,
                        place,
                        format!("index {bad} is past the {} vertices", positions.len()),
                    ));
                }
                // A mirroring transform flips the winding; keep triangles outward.
                let flip = world.determinant() < 0.0;
                mesh.vertices.extend(positions);
                mesh.triangles.extend(indices.chunks_exact(3).map(|t| {
                    if flip {
                        [t[0] + base, t[2] + base, t[1] + base]
                    } else {
                        [t[0] + base, t[1] + base, t[2] + base]
                    }
                }));
            }
        }
        stack.extend(node.children().map(|c| (c, world)));
    }
    Ok(mesh)
}

/// Writes a mesh as Wavefront OBJ (vertices and triangles, full precision), atomically.
pub fn write_obj(path: &Path, mesh: &TriMesh, comment: &str) -> Result<(), Error> {
    let mut text = String::with_capacity(mesh.vertices.len() * 40 + mesh.triangles.len() * 24);
    for line in comment.lines() {
        let _ = writeln!(text, "# {line}");
    }
    for v in &mesh.vertices {
        let _ = writeln!(text, "v {} {} {}", v.x, v.y, v.z);
    }
    for t in &mesh.triangles {
        let _ = writeln!(text, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
    }
    write_atomic(path, text.as_bytes())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tetra() -> TriMesh {
        TriMesh::new(
            vec![DVec3::ZERO, DVec3::X, DVec3::Y, DVec3::Z],
            vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
        )
    }

    #[test]
    fn obj_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.obj");
        write_obj(&path, &tetra(), "a tetrahedron").unwrap();
        // tobj renumbers vertices in order of use; the triangles' corners are the same.
        let corners = |m: &TriMesh| -> Vec<[DVec3; 3]> {
            m.triangles.iter().map(|t| t.map(|i| m.vertices[i as usize])).collect()
        };
        assert_eq!(corners(&read_mesh(&path).unwrap()), corners(&tetra()));
    }

    #[test]
    fn bad_meshes_name_the_file_and_face() {
        let dir = tempfile::tempdir().unwrap();
        let quad = dir.path().join("quad.obj");
        std::fs::write(&quad, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 2 3 4\n").unwrap();
        let e = read_mesh(&quad).unwrap_err().to_string();
        assert!(
            e.contains("quad.obj: line 6 (face 1): has 4 vertices; cams needs triangles"),
            "{e}"
        );
        // Numbers that are not numbers are found at their line too.
        for (text, needle) in [
            (
                "v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n",
                "line 2 (vertex 2): `v 1 0`: a vertex needs three numbers",
            ),
            ("v 0 0 0\nv 1 0 x\nv 0 1 0\nf 1 2 3\n", "line 2 (vertex 2): `v 1 0 x`"),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2.5 3\n",
                "line 4 (face 0): `2.5` is not a vertex index",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 1e23\n",
                "line 4 (face 0): `1e23` is not a vertex index",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 2 3 1\n",
                "line 5 (face 1): repeats face 0",
            ),
            (
                "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf\r\n",
                "line 5 (face 1): has 0 vertices",
            ),
        ] {
            let bad = dir.path().join("bad.obj");
            std::fs::write(&bad, text).unwrap();
            let e = read_mesh(&bad).unwrap_err().to_string();
            assert!(e.contains(needle), "`{needle}` not in {e}");
        }
        let degenerate = dir.path().join("flat.obj");
        std::fs::write(&degenerate, "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").unwrap();
        let e = read_mesh(&degenerate).unwrap_err().to_string();
        assert!(e.contains("flat.obj: line 4 (face 0): is degenerate"), "{e}");
        let empty = dir.path().join("empty.obj");
        std::fs::write(&empty, "# nothing\n").unwrap();
        assert!(read_mesh(&empty).unwrap_err().to_string().contains("no triangles"));
        let e = read_mesh(&dir.path().join("missing.obj")).unwrap_err();
        assert!(e.is_input_error() && e.to_string().contains("missing.obj"));
        let garbage = dir.path().join("junk.glb");
        std::fs::write(&garbage, b"glTF\x02\x00\x00\x00junk").unwrap();
        assert!(read_mesh(&garbage).unwrap_err().to_string().contains("junk.glb"));
    }

    #[test]
    fn obj_faces_are_checked_at_their_line() {
        let dir = tempfile::tempdir().unwrap();
        let write = |name: &str, text: &str| {
            let path = dir.path().join(name);
            std::fs::write(&path, text).unwrap();
            read_mesh(&path)
        };
        let v = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n";
        let e = write("index.obj", &format!("{v}f 1 3 2\nf 1 2 9\n")).unwrap_err();
        assert!(e.is_input_error(), "{e}");
        let e = e.to_string();
        assert!(
            e.contains("index.obj: line 6 (face 1): vertex index 9 names no vertex (the file has 4)"),
            "{e}"
        );
        // tobj would drop a face of two vertices without a word.
        let e = write("short.obj", &format!("{v}f 1 3 2\n# a comment\nf 1 2 # 3\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 7 (face 1): has 2 vertices"), "{e}");
        let e = write("zero.obj", &format!("{v}f 0 1 2\n")).unwrap_err().to_string();
        assert!(e.contains("vertex index 0 names no vertex"), "{e}");
        // Negative indices count back from the latest vertex, only over vertices seen.
        let e = write("back.obj", &format!("v 0 0 0\nf -1 -2 -3\n{v}"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2 (face 0): vertex index -2"), "{e}");
        // Vertices are named as the faces name them (tobj renumbers them in order of use).
        let e = write("nan.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 nan\nf 4 2 3\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("nan.obj: line 4 (vertex 4): is not finite"), "{e}");
        // Finite as f64, but no object's: the f32 of glTF output would make it infinite.
        let e = write("far.obj", "v 0 0 0\nv 1e300 0 0\nv 0 1 0\nf 1 2 3\n")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("far.obj: line 2 (vertex 2): [1e300, 0.0, 0.0] lies more than 1000 m from the origin"),
            "{e}"
        );
        let e = write("repeat.obj", &format!("{v}f 1 3 2\nf 2 2 4\n"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 6 (face 1): is degenerate"), "{e}");
        let tetra = "f -4 -2 -3\nf -4 -3 -1\nf -4 -1 -2\nf 2/1 3/2 4/3\n";
        let mesh = write("relative.obj", &format!("{v}vt 0 0\nvt 1 0\nvt 0 1\n{tetra}")).unwrap();
        assert_eq!(mesh.triangles.len(), 4);
    }

    #[test]
    fn a_missing_buffer_is_named_from_its_gltf() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.gltf");
        let text = r#"{"asset":{"version":"2.0"},"buffers":[{"uri":"missing.bin","byteLength":36}]}"#;
        std::fs::write(&path, text).unwrap();
        let e = read_mesh(&path).unwrap_err();
        assert!(e.is_input_error());
        let e = e.to_string();
        assert!(e.contains("t.gltf: buffer 0: ") && e.contains("missing.bin"), "{e}");
    }

    #[test]
    fn glb_meshes_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.glb");
        let t = tetra();
        let pos: Vec<[f32; 3]> = t.vertices.iter().map(|v| v.as_vec3().to_array()).collect();
        let mut w = crate::GlbWriter::new();
        w.add_mesh(&crate::MeshData {
            name: "t",
            positions: &pos,
            normals: &[[0.0, 0.0, 1.0]; 4],
            triangles: &t.triangles,
            color: [1.0; 4],
        });
        std::fs::write(&path, w.finish().unwrap()).unwrap();
        let back = read_mesh(&path).unwrap();
        assert_eq!(back.triangles, t.triangles);
        assert_eq!(back.vertices, t.vertices);
    }
}
