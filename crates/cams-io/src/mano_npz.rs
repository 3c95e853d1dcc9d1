//! MANO models as `.npz` archives (numpy's zip of `.npy` arrays).

use std::io::{Cursor, Read, Write};
use std::path::Path;

use cams_core::hand::{ManoArrays, NUM_JOINTS, NUM_POSE_FEATURES};
use npyz::WriterBuilder;

use crate::{Error, write_atomic};

/// Largest single array accepted, bytes: MANO's biggest (`posedirs`) is 2.5 MB; this
/// bounds what a hostile archive can make us allocate.
const MAX_ARRAY_BYTES: u64 = 256 << 20;

/// Keys cams reads.
const USED_KEYS: [&str; 10] = [
    "v_template",
    "shapedirs",
    "posedirs",
    "J_regressor",
    "weights",
    "f",
    "kintree_table",
    "hands_mean",
    "hands_components",
    "tip_vertices",
];

/// Keys MANO's pickle also carries, which cams does not need; converted files often
/// keep them, so they are accepted and ignored.
const IGNORED_MANO_KEYS: [&str; 6] = [
    "J",
    "J_regressor_prior",
    "weights_prior",
    "bs_style",
    "bs_type",
    "hands_coeffs",
];

/// A numeric array's values, widened.
pub(crate) enum Data {
    Float(Vec<f64>),
    Int(Vec<i64>),
}

/// A numeric array read from an archive, in C order.
pub(crate) struct Array {
    pub(crate) shape: Vec<u64>,
    pub(crate) data: Data,
}

fn shape_text(shape: &[u64]) -> String {
    let parts: Vec<String> = shape.iter().map(|s| s.to_string()).collect();
    format!("({})", parts.join(", "))
}

/// C-order copy of a Fortran-order array.
fn fortran_to_c<T: Copy>(data: &[T], shape: &[u64]) -> Vec<T> {
    let dims: Vec<usize> = shape.iter().map(|d| *d as usize).collect();
    let mut out = Vec::with_capacity(data.len());
    let mut index = vec![0usize; dims.len()];
    for _ in 0..data.len() {
        // Fortran offset: first axis fastest.
        let mut offset = 0;
        let mut stride = 1;
        for (i, d) in index.iter().zip(&dims) {
            offset += i * stride;
            stride *= d;
        }
        out.push(data[offset]);
        // Advance the C-order index: last axis fastest.
        for axis in (0..dims.len()).rev() {
            index[axis] += 1;
            if index[axis] < dims[axis] {
                break;
            }
            index[axis] = 0;
        }
    }
    out
}

/// The raw `.npy` bytes of `key`, `None` when the archive lacks it; bounded by
/// [`MAX_ARRAY_BYTES`].
fn read_entry_bytes<R: Read + std::io::Seek>(
    archive: &mut zip::ZipArchive<R>,
    path: &Path,
    key: &str,
) -> Result<Option<Vec<u8>>, Error> {
    let mut entry = match archive.by_name(&format!("{key}.npy")) {
        Ok(e) => e,
        Err(zip::result::ZipError::FileNotFound) => return Ok(None),
        Err(e) => return Err(Error::invalid(path, format!("array `{key}`"), e.to_string())),
    };
    if entry.size() > MAX_ARRAY_BYTES {
        return Err(Error::invalid(
            path,
            format!("array `{key}`"),
            format!(
                "is {} bytes, more than the {} a hand model needs",
                entry.size(),
                MAX_ARRAY_BYTES
            ),
        ));
    }
    let mut bytes = Vec::new();
    (&mut entry)
        .take(MAX_ARRAY_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(|e| Error::invalid(path, format!("array `{key}`"), format!("cannot be read: {e}")))?;
    Ok(Some(bytes))
}

/// An array's shape and its values in C order.
pub(crate) type Shaped<T> = (Vec<u64>, Vec<T>);

/// An array of exactly the element type `T` (numpy's `<U` strings for `String`, `<u8`
/// for `u64`), with its shape; `None` when the archive lacks it.
pub(crate) fn read_typed<T: npyz::Deserialize, R: Read + std::io::Seek>(
    archive: &mut zip::ZipArchive<R>,
    path: &Path,
    key: &str,
) -> Result<Option<Shaped<T>>, Error> {
    let Some(bytes) = read_entry_bytes(archive, path, key)? else {
        return Ok(None);
    };
    let bad = |message: String| Error::invalid(path, format!("array `{key}`"), message);
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| bad(format!("is not a .npy array: {e}")))?;
    let shape = npy.shape().to_vec();
    let dtype = npy.dtype().descr();
    let values = npy
        .into_vec::<T>()
        .map_err(|e| bad(format!("holds {dtype}, not the expected type: {e}")))?;
    Ok(Some((shape, values)))
}

/// A numeric array of `key` widened to f64 or i64, `None` when the archive lacks it.
pub(crate) fn read_array<R: Read + std::io::Seek>(
    archive: &mut zip::ZipArchive<R>,
    path: &Path,
    key: &str,
) -> Result<Option<Array>, Error> {
    let Some(bytes) = read_entry_bytes(archive, path, key)? else {
        return Ok(None);
    };
    let bad = |message: String| Error::invalid(path, format!("array `{key}`"), message);
    let npy = npyz::NpyFile::new(&bytes[..]).map_err(|e| bad(format!("is not a .npy array: {e}")))?;
    let shape = npy.shape().to_vec();
    let count = shape
        .iter()
        .try_fold(1u64, |a, d| a.checked_mul(*d))
        .ok_or_else(|| bad(format!("has an impossible shape {}", shape_text(&shape))))?;
    let dtype = npy.dtype().descr();
    let item_size = match &npy.dtype() {
        npyz::DType::Plain(ts) => ts.size_field(),
        _ => 0,
    };
    if npy.uses_pickled_array() || item_size == 0 {
        return Err(bad(format!(
            "holds {dtype}, not a plain numeric array (convert chumpy or sparse objects with np.asarray / .toarray())"
        )));
    }
    // The header's shape must fit the bytes present before anything is allocated by it.
    if count.saturating_mul(item_size) > bytes.len() as u64 {
        return Err(bad(format!(
            "shape {} needs {} bytes of data but the array has {}",
            shape_text(&shape),
            count.saturating_mul(item_size),
            bytes.len()
        )));
    }
    let fortran = npy.order() == npyz::Order::Fortran;
    let as_float = |v: Vec<f64>| Data::Float(if fortran { fortran_to_c(&v, &shape) } else { v });
    let as_int = |v: Vec<i64>| Data::Int(if fortran { fortran_to_c(&v, &shape) } else { v });
    let read_err = |e: std::io::Error| bad(format!("cannot be decoded: {e}"));
    let new = || npyz::NpyFile::new(&bytes[..]).map_err(|e| bad(e.to_string()));
    let data = match dtype
        .trim_matches(['\'', '"', ' '])
        .trim_start_matches(['<', '>', '|', '='])
    {
        "f8" => as_float(new()?.into_vec::<f64>().map_err(read_err)?),
        "f4" => as_float(
            new()?
                .into_vec::<f32>()
                .map_err(read_err)?
                .into_iter()
                .map(f64::from)
                .collect(),
        ),
        "i8" => as_int(new()?.into_vec::<i64>().map_err(read_err)?),
        "i4" => as_int(
            new()?
                .into_vec::<i32>()
                .map_err(read_err)?
                .into_iter()
                .map(i64::from)
                .collect(),
        ),
        "u4" => as_int(
            new()?
                .into_vec::<u32>()
                .map_err(read_err)?
                .into_iter()
                .map(i64::from)
                .collect(),
        ),
        "u8" => as_int(
            new()?
                .into_vec::<u64>()
                .map_err(read_err)?
                .into_iter()
                .map(|v| i64::try_from(v).unwrap_or(i64::MAX))
                .collect(),
        ),
        other => {
            return Err(bad(format!(
                "has dtype {other}; expected float64, float32 or an integer type"
            )));
        }
    };
    Ok(Some(Array { shape, data }))
}

/// Checks an array's shape against `expected` (`None`: any length on that axis).
pub(crate) fn expect_shape(path: &Path, key: &str, array: &Array, expected: &[Option<u64>]) -> Result<(), Error> {
    let ok =
        array.shape.len() == expected.len() && array.shape.iter().zip(expected).all(|(d, e)| e.is_none_or(|e| *d == e));
    if ok {
        return Ok(());
    }
    let want: Vec<String> = expected
        .iter()
        .enumerate()
        .map(|(i, e)| e.map_or_else(|| ["N", "M", "K"][i.min(2)].to_string(), |e| e.to_string()))
        .collect();
    Err(Error::invalid(
        path,
        format!("array `{key}`"),
        format!(
            "expected shape ({}), found {}",
            want.join(", "),
            shape_text(&array.shape)
        ),
    ))
}

/// The values as f64.
pub(crate) fn floats(array: Array) -> Vec<f64> {
    match array.data {
        Data::Float(v) => v,
        Data::Int(v) => v.into_iter().map(|x| x as f64).collect(),
    }
}

/// The values as integers (floats only when they are whole).
pub(crate) fn ints(path: &Path, key: &str, array: Array) -> Result<Vec<i64>, Error> {
    match array.data {
        Data::Int(v) => Ok(v),
        Data::Float(v) => {
            if v.iter().all(|x| x.fract() == 0.0 && x.abs() < 9e15) {
                Ok(v.into_iter().map(|x| x as i64).collect())
            } else {
                Err(Error::invalid(path, format!("array `{key}`"), "must hold integers"))
            }
        }
    }
}

/// Reads a MANO model from an `.npz` with MANO's keys. Shapes are checked here; values
/// (parents, weights, face indices) by [`cams_core::hand::HandModel::from_mano`].
pub fn read_mano_npz(path: &Path) -> Result<ManoArrays, Error> {
    let mut archive = open_npz(path)?;
    let names: Vec<String> = archive
        .file_names_raw()
        .map(|n| String::from_utf8_lossy(n).into_owned())
        .collect();
    for name in &names {
        let key = name.strip_suffix(".npy").unwrap_or(name);
        if !USED_KEYS.contains(&key) && !IGNORED_MANO_KEYS.contains(&key) {
            return Err(Error::invalid(
                path,
                format!("array `{key}`"),
                format!("is not a MANO key (expected {})", USED_KEYS.join(", ")),
            ));
        }
    }
    let mut take = |key: &'static str| read_array(&mut archive, path, key);
    let mut required = |key: &'static str| -> Result<Array, Error> {
        take(key)?.ok_or_else(|| Error::invalid(path, format!("array `{key}`"), "is missing"))
    };
    let v_template = required("v_template")?;
    expect_shape(path, "v_template", &v_template, &[None, Some(3)])?;
    let nv = v_template.shape[0];
    let shapedirs = required("shapedirs")?;
    expect_shape(path, "shapedirs", &shapedirs, &[Some(nv), Some(3), None])?;
    let num_betas = shapedirs.shape[2] as usize;
    let posedirs = required("posedirs")?;
    expect_shape(
        path,
        "posedirs",
        &posedirs,
        &[Some(nv), Some(3), Some(NUM_POSE_FEATURES as u64)],
    )?;
    let j_regressor = required("J_regressor")?;
    expect_shape(path, "J_regressor", &j_regressor, &[Some(NUM_JOINTS as u64), Some(nv)])?;
    let weights = required("weights")?;
    expect_shape(path, "weights", &weights, &[Some(nv), Some(NUM_JOINTS as u64)])?;
    let faces = required("f")?;
    expect_shape(path, "f", &faces, &[None, Some(3)])?;
    let kintree = required("kintree_table")?;
    expect_shape(path, "kintree_table", &kintree, &[Some(2), Some(NUM_JOINTS as u64)])?;
    let hands_mean = take("hands_mean")?;
    let hands_components = take("hands_components")?;
    let tip_vertices = take("tip_vertices")?;

    let v_template: Vec<[f64; 3]> = floats(v_template).chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
    let weights: Vec<[f64; NUM_JOINTS]> = floats(weights)
        .chunks_exact(NUM_JOINTS)
        .map(|c| c.try_into().expect("chunks of 16"))
        .collect();
    let faces: Vec<[u32; 3]> = ints(path, "f", faces)?
        .chunks_exact(3)
        .enumerate()
        .map(|(i, c)| {
            let mut out = [0u32; 3];
            for (o, v) in out.iter_mut().zip(c) {
                *o = u32::try_from(*v).map_err(|_| {
                    Error::invalid(
                        path,
                        format!("array `f`, face {i}"),
                        format!("vertex index {v} is negative or too large"),
                    )
                })?;
            }
            Ok(out)
        })
        .collect::<Result<_, Error>>()?;
    let kintree_parents = ints(path, "kintree_table", kintree)?[..NUM_JOINTS].to_vec();
    let hands_mean = match hands_mean {
        Some(a) => {
            expect_shape(path, "hands_mean", &a, &[Some(45)])?;
            Some(floats(a))
        }
        None => None,
    };
    let hands_components = match hands_components {
        Some(a) => {
            expect_shape(path, "hands_components", &a, &[None, Some(45)])?;
            Some(floats(a))
        }
        None => None,
    };
    let tip_vertices = match tip_vertices {
        Some(a) => {
            expect_shape(path, "tip_vertices", &a, &[Some(5)])?;
            let v = ints(path, "tip_vertices", a)?;
            let mut tips = [0u32; 5];
            for (t, v) in tips.iter_mut().zip(&v) {
                *t = u32::try_from(*v)
                    .map_err(|_| Error::invalid(path, "array `tip_vertices`", format!("{v} is not a vertex index")))?;
            }
            Some(tips)
        }
        None => None,
    };
    Ok(ManoArrays {
        v_template,
        shapedirs: floats(shapedirs),
        num_betas,
        posedirs: floats(posedirs),
        j_regressor: floats(j_regressor),
        weights,
        faces,
        kintree_parents,
        hands_mean,
        hands_components,
        tip_vertices,
    })
}

/// One array as `.npy` bytes in numpy's default dtype for `T`.
pub(crate) fn npy_bytes<T: npyz::Serialize + npyz::AutoSerialize + Copy>(
    shape: &[u64],
    data: &[T],
) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    let mut writer = npyz::WriteOptions::new()
        .default_dtype()
        .shape(shape)
        .writer(&mut out)
        .begin_nd()?;
    writer.extend(data.iter().copied())?;
    writer.finish()?;
    Ok(out)
}

/// Strings as a numpy unicode (`<U`) array of `shape` (`[]` for one string).
pub(crate) fn npy_strings(shape: &[u64], names: &[String]) -> std::io::Result<Vec<u8>> {
    let width = names.iter().map(|n| n.chars().count()).max().unwrap_or(1).max(1);
    let dtype = npyz::DType::Plain(
        format!("<U{width}")
            .parse::<npyz::TypeStr>()
            .map_err(|e| std::io::Error::other(e.to_string()))?,
    );
    let mut out = Vec::new();
    let mut writer = npyz::WriteOptions::<String>::new()
        .dtype(dtype)
        .shape(shape)
        .writer(&mut out)
        .begin_nd()?;
    writer.extend(names.iter().cloned())?;
    writer.finish()?;
    Ok(out)
}

/// Opens an `.npz` for reading.
pub(crate) fn open_npz(path: &Path) -> Result<zip::ZipArchive<std::io::BufReader<std::fs::File>>, Error> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    zip::ZipArchive::new(std::io::BufReader::new(file))
        .map_err(|e| Error::invalid(path, "archive", format!("is not an .npz (zip) file: {e}")))
}

/// Writes MANO arrays as an `.npz` numpy reads with `np.load` (float64 arrays, `f` as
/// uint32, `kintree_table` as int64; stored uncompressed like `np.savez`), atomically.
pub fn write_mano_npz(path: &Path, arrays: &ManoArrays) -> Result<(), Error> {
    let nv = arrays.v_template.len() as u64;
    let enc = |e: std::io::Error| Error::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut entries: Vec<(&str, Vec<u8>)> = vec![
        (
            "v_template",
            npy_bytes(&[nv, 3], arrays.v_template.as_flattened()).map_err(enc)?,
        ),
        (
            "shapedirs",
            npy_bytes(&[nv, 3, arrays.num_betas as u64], &arrays.shapedirs).map_err(enc)?,
        ),
        (
            "posedirs",
            npy_bytes(&[nv, 3, NUM_POSE_FEATURES as u64], &arrays.posedirs).map_err(enc)?,
        ),
        (
            "J_regressor",
            npy_bytes(&[NUM_JOINTS as u64, nv], &arrays.j_regressor).map_err(enc)?,
        ),
        (
            "weights",
            npy_bytes(&[nv, NUM_JOINTS as u64], arrays.weights.as_flattened()).map_err(enc)?,
        ),
        (
            "f",
            npy_bytes(&[arrays.faces.len() as u64, 3], arrays.faces.as_flattened()).map_err(enc)?,
        ),
    ];
    let mut kintree: Vec<i64> = arrays.kintree_parents.clone();
    kintree.extend(0..NUM_JOINTS as i64);
    entries.push((
        "kintree_table",
        npy_bytes(&[2, NUM_JOINTS as u64], &kintree).map_err(enc)?,
    ));
    if let Some(mean) = &arrays.hands_mean {
        entries.push(("hands_mean", npy_bytes(&[45], mean).map_err(enc)?));
    }
    if let Some(c) = &arrays.hands_components {
        entries.push((
            "hands_components",
            npy_bytes(&[(c.len() / 45) as u64, 45], c).map_err(enc)?,
        ));
    }
    if let Some(tips) = &arrays.tip_vertices {
        entries.push(("tip_vertices", npy_bytes(&[5], tips).map_err(enc)?));
    }
    write_npz(path, entries)
}

/// Writes named `.npy` payloads as an `.npz` (stored, fixed timestamps so the bytes are
/// the same every run), atomically.
pub(crate) fn write_npz<K: AsRef<str>>(path: &Path, entries: Vec<(K, Vec<u8>)>) -> Result<(), Error> {
    let enc = |e: std::io::Error| Error::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let options = zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Stored)
        .last_modified_time(zip::DateTime::default())
        .large_file(false);
    let zip_err = |e: zip::result::ZipError| Error::Encode {
        path: path.to_path_buf(),
        message: e.to_string(),
    };
    for (key, bytes) in entries {
        zip.start_file(format!("{}.npy", key.as_ref()), options)
            .map_err(zip_err)?;
        zip.write_all(&bytes).map_err(enc)?;
    }
    let bytes = zip.finish().map_err(zip_err)?.into_inner();
    write_atomic(path, &bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fortran_order_is_transposed() {
        // 2 x 3 array [[0, 1, 2], [3, 4, 5]] stored column-major.
        let f = [0, 3, 1, 4, 2, 5];
        assert_eq!(fortran_to_c(&f, &[2, 3]), vec![0, 1, 2, 3, 4, 5]);
    }
}
