//! The hand model: a skinned mesh on MANO's joint tree, the open one or a real MANO file.

use std::fmt;
use std::sync::Arc;

use glam::{DMat3, DVec3};

use super::anatomy::AnatomicalFrames;
use super::skeleton::{Finger, MANO_TIP_VERTICES, NUM_JOINTS, PARENTS};

/// Number of pose-corrective features in MANO: `(R_k - I)` for joints 1..15, 9 each.
pub const NUM_POSE_FEATURES: usize = 9 * (NUM_JOINTS - 1);

/// Which region of the hand a vertex belongs to (its most-weighted bone).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum HandPart {
    /// The palm and back of the hand (the wrist joint's bone).
    Palm,
    /// A finger segment; `segment` 0 is proximal, 2 distal (carries the tip).
    Finger {
        /// The finger.
        finger: Finger,
        /// 0 proximal, 1 middle, 2 distal.
        segment: u8,
    },
}

impl HandPart {
    /// The part of a vertex whose largest skin weight is on `joint`.
    pub fn of_joint(joint: usize) -> HandPart {
        match Finger::of_joint(joint) {
            None => HandPart::Palm,
            Some(finger) => HandPart::Finger {
                finger,
                segment: finger.joints().iter().position(|j| *j == joint).unwrap_or(0) as u8,
            },
        }
    }
}

/// Where the hand model came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum HandKind {
    /// The project's own procedurally generated hand.
    Open,
    /// A MANO model file supplied by the user.
    Mano,
}

/// Linear blend skinning weights, stored sparsely per vertex.
#[derive(Clone, Debug, PartialEq)]
pub struct SkinWeights {
    offsets: Vec<u32>,
    entries: Vec<(u8, f64)>,
}

impl SkinWeights {
    /// From one row of 16 weights per vertex; exact zeros are dropped.
    pub fn from_dense(rows: &[[f64; NUM_JOINTS]]) -> Self {
        let mut offsets = Vec::with_capacity(rows.len() + 1);
        let mut entries = Vec::new();
        offsets.push(0);
        for row in rows {
            entries.extend(
                row.iter()
                    .enumerate()
                    .filter(|(_, w)| **w != 0.0)
                    .map(|(j, w)| (j as u8, *w)),
            );
            offsets.push(entries.len() as u32);
        }
        Self { offsets, entries }
    }

    /// The (joint, weight) pairs of vertex `i`.
    pub fn vertex(&self, i: usize) -> &[(u8, f64)] {
        &self.entries[self.offsets[i] as usize..self.offsets[i + 1] as usize]
    }

    /// Number of vertices.
    pub fn len(&self) -> usize {
        self.offsets.len() - 1
    }

    /// Whether there are no vertices.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Vertex `i`'s 16 weights.
    pub fn dense_row(&self, i: usize) -> [f64; NUM_JOINTS] {
        let mut row = [0.0; NUM_JOINTS];
        for (j, w) in self.vertex(i) {
            row[*j as usize] = *w;
        }
        row
    }

    /// The joint with the largest weight on vertex `i`.
    pub fn dominant_joint(&self, i: usize) -> usize {
        self.vertex(i)
            .iter()
            .fold(
                (0usize, f64::MIN),
                |best, (j, w)| {
                    if *w > best.1 { (*j as usize, *w) } else { best }
                },
            )
            .0
    }
}

/// MANO's arrays, as a `.npz` converted from `MANO_RIGHT.pkl` holds them (row-major,
/// float64 or converted to it). `cams-io` reads and writes these; this type only checks
/// them.
#[derive(Clone, Debug, PartialEq)]
pub struct ManoArrays {
    /// `v_template`, V x 3.
    pub v_template: Vec<[f64; 3]>,
    /// `shapedirs`, V x 3 x B, flattened.
    pub shapedirs: Vec<f64>,
    /// B, the number of shape coefficients (MANO: 10).
    pub num_betas: usize,
    /// `posedirs`, V x 3 x 135, flattened.
    pub posedirs: Vec<f64>,
    /// `J_regressor`, 16 x V, dense, flattened.
    pub j_regressor: Vec<f64>,
    /// `weights`, V x 16.
    pub weights: Vec<[f64; NUM_JOINTS]>,
    /// `f`, F x 3 vertex indices.
    pub faces: Vec<[u32; 3]>,
    /// `kintree_table` row 0: each joint's parent (root: -1 or 2^32 - 1).
    pub kintree_parents: Vec<i64>,
    /// `hands_mean` (45), optional.
    pub hands_mean: Option<Vec<f64>>,
    /// `hands_components` (N x 45, flattened), optional.
    pub hands_components: Option<Vec<f64>>,
    /// Fingertip vertex ids in [`Finger`] order. Not a MANO key: when absent, MANO's ids
    /// (thumb 745, index 317, middle 444, ring 556, little 673) are used for a 778-vertex
    /// mesh.
    pub tip_vertices: Option<[u32; 5]>,
}

/// A hand model that does not satisfy the MANO layout.
#[derive(Clone, Debug, PartialEq)]
pub enum HandModelError {
    /// An array has the wrong number of elements.
    Shape {
        /// The MANO key.
        key: &'static str,
        /// What was expected, e.g. "778 x 3".
        expected: String,
        /// How many elements were found.
        found: usize,
    },
    /// An array holds a value that cannot be right.
    Value {
        /// The MANO key.
        key: &'static str,
        /// What is wrong and where.
        message: String,
    },
    /// More shape coefficients than the model has.
    TooManyBetas {
        /// Given.
        given: usize,
        /// The model's count.
        available: usize,
    },
    /// A shape coefficient that is not finite or beyond [`MAX_BETA`].
    BadBeta {
        /// Which coefficient.
        index: usize,
        /// Its value.
        value: f64,
    },
}

/// Farthest a model's template vertex may lie from the origin on an axis, metres (MANO's
/// lies within 0.2 m).
const MAX_TEMPLATE_M: f64 = 10.0;
/// Largest blend-shape offset per unit coefficient or pose feature, metres.
const MAX_BLEND_M: f64 = 10.0;

/// Largest shape coefficient a hand takes, in either sign. MANO's are in standard
/// deviations of its shape space, a few at most for real hands; far beyond, the mesh
/// leaves the numbers.
pub const MAX_BETA: f64 = 100.0;

impl fmt::Display for HandModelError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            HandModelError::Shape { key, expected, found } => {
                write!(f, "`{key}` should be {expected}, found {found} values")
            }
            HandModelError::Value { key, message } => write!(f, "`{key}`: {message}"),
            HandModelError::TooManyBetas { given, available } => {
                write!(f, "{given} shape coefficients given but the model has {available}")
            }
            HandModelError::BadBeta { index, value } => write!(
                f,
                "shape coefficient {index} is {value:e}; coefficients are finite, within +-{MAX_BETA}"
            ),
        }
    }
}

impl std::error::Error for HandModelError {}

/// Principal components of MANO's finger pose space (`hands_components`, `hands_mean`).
#[derive(Clone, Debug, PartialEq)]
pub struct PosePca {
    /// `hands_mean`, 45 values (joints 1..15).
    pub mean: Vec<f64>,
    /// `hands_components`, each row 45 values.
    pub components: Vec<[f64; 45]>,
}

/// The heavy, immutable arrays a model shares with every [`super::Hand`] made from it.
#[derive(Debug, PartialEq)]
pub(crate) struct ModelData {
    pub(crate) kind: HandKind,
    pub(crate) template: Vec<DVec3>,
    pub(crate) faces: Vec<[u32; 3]>,
    pub(crate) skin: SkinWeights,
    /// V x 3 x B.
    pub(crate) shape_dirs: Vec<f64>,
    pub(crate) num_betas: usize,
    /// V x 3 x 135, when the model has pose correctives.
    pub(crate) pose_dirs: Option<Vec<f64>>,
    /// Sparse rows (vertex, weight) per joint; `None` means the rest joints are fixed.
    pub(crate) joint_regressor: Option<Vec<Vec<(u32, f64)>>>,
    pub(crate) rest_joints: [DVec3; NUM_JOINTS],
    pub(crate) tip_vertices: [u32; 5],
    pub(crate) part_labels: Vec<HandPart>,
    pub(crate) pose_pca: Option<PosePca>,
}

/// A hand model: template mesh, skin, joint tree and optional shape and pose blend shapes.
///
/// Cheap to clone (the arrays are shared). Turn it into a posable [`super::Hand`] with
/// [`HandModel::shaped`].
#[derive(Clone, Debug, PartialEq)]
pub struct HandModel {
    pub(crate) data: Arc<ModelData>,
}

fn check_len(key: &'static str, found: usize, expected: usize, what: String) -> Result<(), HandModelError> {
    if found == expected {
        Ok(())
    } else {
        Err(HandModelError::Shape {
            key,
            expected: what,
            found,
        })
    }
}

impl HandModel {
    /// The project's open hand (see [`super::open_hand_mesh`]).
    pub fn open() -> Self {
        let mesh = super::mesh::open_hand_mesh();
        let part_labels = (0..mesh.vertices.len())
            .map(|i| HandPart::of_joint(mesh.skin.dominant_joint(i)))
            .collect();
        HandModel {
            data: Arc::new(ModelData {
                kind: HandKind::Open,
                template: mesh.vertices,
                faces: mesh.triangles,
                skin: mesh.skin,
                shape_dirs: Vec::new(),
                num_betas: 0,
                pose_dirs: None,
                joint_regressor: None,
                rest_joints: super::skeleton::mano_rest_joints(),
                tip_vertices: mesh.tip_vertices,
                part_labels,
                pose_pca: None,
            }),
        }
    }

    /// Checks MANO arrays and builds the model they describe.
    pub fn from_mano(arrays: ManoArrays) -> Result<Self, HandModelError> {
        let nv = arrays.v_template.len();
        if nv == 0 {
            return Err(HandModelError::Value {
                key: "v_template",
                message: "has no vertices".into(),
            });
        }
        let b = arrays.num_betas;
        check_len(
            "shapedirs",
            arrays.shapedirs.len(),
            nv * 3 * b,
            format!("{nv} x 3 x {b}"),
        )?;
        check_len(
            "posedirs",
            arrays.posedirs.len(),
            nv * 3 * NUM_POSE_FEATURES,
            format!("{nv} x 3 x {NUM_POSE_FEATURES}"),
        )?;
        check_len(
            "J_regressor",
            arrays.j_regressor.len(),
            NUM_JOINTS * nv,
            format!("{NUM_JOINTS} x {nv}"),
        )?;
        check_len("weights", arrays.weights.len(), nv, format!("{nv} x {NUM_JOINTS}"))?;
        check_len(
            "kintree_table",
            arrays.kintree_parents.len(),
            NUM_JOINTS,
            format!("2 x {NUM_JOINTS}"),
        )?;
        for (k, parent) in arrays.kintree_parents.iter().enumerate() {
            let ok = match PARENTS[k] {
                None => *parent == -1 || *parent == u32::MAX as i64,
                Some(p) => *parent == p as i64,
            };
            if !ok {
                return Err(HandModelError::Value {
                    key: "kintree_table",
                    message: format!(
                        "joint {k} has parent {parent}, where MANO's tree has {}",
                        PARENTS[k].map_or("none (-1): joint 0 is the root".to_string(), |p| p.to_string())
                    ),
                });
            }
        }
        let all_finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        for (key, ok) in [
            ("v_template", arrays.v_template.iter().all(|v| all_finite(v))),
            ("shapedirs", all_finite(&arrays.shapedirs)),
            ("posedirs", all_finite(&arrays.posedirs)),
            ("J_regressor", all_finite(&arrays.j_regressor)),
        ] {
            if !ok {
                return Err(HandModelError::Value {
                    key,
                    message: "holds a NaN or infinite value".into(),
                });
            }
        }
        // Finite is not enough: a template kilometres out, blend shapes that move a vertex
        // metres per unit, or a regressor whose rows do not average vertices make no hand
        // (a model in millimetres, or a corrupt file), and their sequences no reader takes.
        if let Some(i) = arrays
            .v_template
            .iter()
            .position(|v| v.iter().any(|x| x.abs() > MAX_TEMPLATE_M))
        {
            return Err(HandModelError::Value {
                key: "v_template",
                message: format!(
                    "vertex {i} {:?} is more than {MAX_TEMPLATE_M} m from the origin (a hand's template is in metres)",
                    arrays.v_template[i]
                ),
            });
        }
        for (key, values) in [("shapedirs", &arrays.shapedirs), ("posedirs", &arrays.posedirs)] {
            if let Some(x) = values.iter().find(|x| x.abs() > MAX_BLEND_M) {
                return Err(HandModelError::Value {
                    key,
                    message: format!("holds {x:e}: a blend shape moves a vertex at most {MAX_BLEND_M} m per unit"),
                });
            }
        }
        if nv > 0
            && let Some((k, sum)) = arrays
                .j_regressor
                .chunks_exact(nv)
                .map(|row| row.iter().sum::<f64>())
                .enumerate()
                .find(|(_, sum)| (sum - 1.0).abs() > 0.1)
        {
            return Err(HandModelError::Value {
                key: "J_regressor",
                message: format!("row {k} sums to {sum:e}; a joint is a weighted mean of vertices (rows sum to 1)"),
            });
        }
        for (key, values) in [
            ("hands_mean", &arrays.hands_mean),
            ("hands_components", &arrays.hands_components),
        ] {
            if values.as_ref().is_some_and(|v| !all_finite(v)) {
                return Err(HandModelError::Value {
                    key,
                    message: "holds a NaN or infinite value".into(),
                });
            }
        }
        for (i, row) in arrays.weights.iter().enumerate() {
            let sum: f64 = row.iter().sum();
            if row.iter().any(|w| !w.is_finite() || *w < 0.0) || (sum - 1.0).abs() > 1e-3 {
                return Err(HandModelError::Value {
                    key: "weights",
                    message: format!("vertex {i}: weights must be non-negative and sum to 1 (sum {sum})"),
                });
            }
        }
        if arrays.faces.is_empty() {
            return Err(HandModelError::Value {
                key: "f",
                message: "has no faces".into(),
            });
        }
        for (i, face) in arrays.faces.iter().enumerate() {
            if face.iter().any(|v| *v as usize >= nv) {
                return Err(HandModelError::Value {
                    key: "f",
                    message: format!("face {i} {face:?} refers past the {nv} vertices"),
                });
            }
        }
        let tip_vertices = match arrays.tip_vertices {
            Some(tips) => tips,
            None if nv == 778 => MANO_TIP_VERTICES,
            None => {
                return Err(HandModelError::Value {
                    key: "tip_vertices",
                    message: format!(
                        "a {nv}-vertex model needs `tip_vertices` (MANO's tip ids fit only its 778 vertices)"
                    ),
                });
            }
        };
        if let Some(bad) = tip_vertices.iter().find(|v| **v as usize >= nv) {
            return Err(HandModelError::Value {
                key: "tip_vertices",
                message: format!("vertex {bad} is past the {nv} vertices"),
            });
        }
        let pose_pca = match (arrays.hands_mean, arrays.hands_components) {
            (Some(mean), Some(components)) => {
                check_len("hands_mean", mean.len(), 45, "45".into())?;
                if components.is_empty() || components.len() % 45 != 0 {
                    return Err(HandModelError::Shape {
                        key: "hands_components",
                        expected: "N x 45".into(),
                        found: components.len(),
                    });
                }
                Some(PosePca {
                    mean,
                    components: components
                        .chunks_exact(45)
                        .map(|c| c.try_into().expect("chunks of 45"))
                        .collect(),
                })
            }
            _ => None,
        };
        let template: Vec<DVec3> = arrays.v_template.iter().map(|v| DVec3::from_array(*v)).collect();
        let joint_regressor: Vec<Vec<(u32, f64)>> = arrays
            .j_regressor
            .chunks_exact(nv)
            .map(|row| {
                row.iter()
                    .enumerate()
                    .filter(|(_, w)| **w != 0.0)
                    .map(|(i, w)| (i as u32, *w))
                    .collect()
            })
            .collect();
        let rest_joints = regress(&joint_regressor, &template);
        let skin = SkinWeights::from_dense(&arrays.weights);
        let part_labels = (0..nv).map(|i| HandPart::of_joint(skin.dominant_joint(i))).collect();
        Ok(HandModel {
            data: Arc::new(ModelData {
                kind: HandKind::Mano,
                template,
                faces: arrays.faces,
                skin,
                shape_dirs: arrays.shapedirs,
                num_betas: b,
                pose_dirs: Some(arrays.posedirs),
                joint_regressor: Some(joint_regressor),
                rest_joints,
                tip_vertices,
                part_labels,
                pose_pca,
            }),
        })
    }

    /// This model in MANO's layout. A model without a joint regressor (the open hand)
    /// gets one fitted so that it reproduces its rest joints exactly; missing blend
    /// shapes are written as zeros (10 shape coefficients).
    pub fn to_mano(&self) -> ManoArrays {
        let d = &*self.data;
        let nv = d.template.len();
        let num_betas = if d.num_betas == 0 { 10 } else { d.num_betas };
        let shapedirs = if d.num_betas == 0 {
            vec![0.0; nv * 3 * num_betas]
        } else {
            d.shape_dirs.clone()
        };
        let mut j_regressor = vec![0.0; NUM_JOINTS * nv];
        let rows = match &d.joint_regressor {
            Some(rows) => rows.clone(),
            None => fit_joint_regressor(&d.template, &d.rest_joints),
        };
        for (k, row) in rows.iter().enumerate() {
            for (i, w) in row {
                j_regressor[k * nv + *i as usize] = *w;
            }
        }
        ManoArrays {
            v_template: d.template.iter().map(|v| v.to_array()).collect(),
            shapedirs,
            num_betas,
            posedirs: d
                .pose_dirs
                .clone()
                .unwrap_or_else(|| vec![0.0; nv * 3 * NUM_POSE_FEATURES]),
            j_regressor,
            weights: (0..nv).map(|i| d.skin.dense_row(i)).collect(),
            faces: d.faces.clone(),
            kintree_parents: PARENTS
                .iter()
                .map(|p| p.map_or(u32::MAX as i64, |p| p as i64))
                .collect(),
            hands_mean: d.pose_pca.as_ref().map(|p| p.mean.clone()),
            hands_components: d
                .pose_pca
                .as_ref()
                .map(|p| p.components.iter().flatten().copied().collect()),
            tip_vertices: Some(d.tip_vertices),
        }
    }

    /// Where the model came from.
    pub fn kind(&self) -> HandKind {
        self.data.kind
    }

    /// Number of mesh vertices.
    pub fn num_vertices(&self) -> usize {
        self.data.template.len()
    }

    /// The triangles (indices into the vertices), counter-clockwise seen from outside.
    pub fn faces(&self) -> &[[u32; 3]] {
        &self.data.faces
    }

    /// The template vertices (beta = 0, flat pose), metres.
    pub fn template(&self) -> &[DVec3] {
        &self.data.template
    }

    /// The skinning weights.
    pub fn skin(&self) -> &SkinWeights {
        &self.data.skin
    }

    /// Each vertex's region of the hand.
    pub fn part_labels(&self) -> &[HandPart] {
        &self.data.part_labels
    }

    /// Fingertip vertex ids, in [`Finger`] order.
    pub fn tip_vertices(&self) -> [u32; 5] {
        self.data.tip_vertices
    }

    /// Number of shape coefficients (0 for the open hand).
    pub fn num_betas(&self) -> usize {
        self.data.num_betas
    }

    /// Whether the model has pose blend shapes.
    pub fn has_pose_correctives(&self) -> bool {
        self.data.pose_dirs.is_some()
    }

    /// MANO's PCA pose space, when the file had one.
    pub fn pose_pca(&self) -> Option<&PosePca> {
        self.data.pose_pca.as_ref()
    }

    /// The rest vertices and joints for shape coefficients `betas` (fewer than the
    /// model has are padded with zeros).
    pub(crate) fn shape(&self, betas: &[f64]) -> Result<(Vec<DVec3>, [DVec3; NUM_JOINTS]), HandModelError> {
        let d = &*self.data;
        if let Some((index, &value)) = betas
            .iter()
            .enumerate()
            .find(|(_, b)| !(b.is_finite() && b.abs() <= MAX_BETA))
        {
            return Err(HandModelError::BadBeta { index, value });
        }
        if betas.len() > d.num_betas {
            return Err(HandModelError::TooManyBetas {
                given: betas.len(),
                available: d.num_betas,
            });
        }
        let mut vertices = d.template.clone();
        if betas.iter().any(|b| *b != 0.0) {
            let nb = d.num_betas;
            for (i, v) in vertices.iter_mut().enumerate() {
                for axis in 0..3 {
                    let dirs = &d.shape_dirs[(i * 3 + axis) * nb..(i * 3 + axis + 1) * nb];
                    v[axis] += dirs.iter().zip(betas).map(|(s, b)| s * b).sum::<f64>();
                }
            }
        }
        let joints = match &d.joint_regressor {
            Some(rows) => regress(rows, &vertices),
            None => d.rest_joints,
        };
        Ok((vertices, joints))
    }

    /// MANO parameters of the fingers (joints 1..15, 45 numbers) from PCA coefficients,
    /// as MANO does it without `flat_hand_mean`: `mean + coeffs * components`.
    pub fn finger_pose_from_pca(&self, coeffs: &[f64]) -> Option<[f64; 45]> {
        let pca = self.data.pose_pca.as_ref()?;
        if coeffs.len() > pca.components.len() {
            return None;
        }
        let mut out: [f64; 45] = pca.mean.as_slice().try_into().ok()?;
        for (c, row) in coeffs.iter().zip(&pca.components) {
            for (o, r) in out.iter_mut().zip(row) {
                *o += c * r;
            }
        }
        Some(out)
    }

    /// The anatomical frames of this model at beta = 0.
    pub fn anatomical_frames(&self) -> AnatomicalFrames {
        let d = &*self.data;
        let tips = d.tip_vertices.map(|v| d.template[v as usize]);
        AnatomicalFrames::from_rest(&d.rest_joints, &tips)
    }
}

fn regress(rows: &[Vec<(u32, f64)>], vertices: &[DVec3]) -> [DVec3; NUM_JOINTS] {
    let mut joints = [DVec3::ZERO; NUM_JOINTS];
    for (j, row) in joints.iter_mut().zip(rows) {
        *j = row.iter().map(|(i, w)| vertices[*i as usize] * *w).sum();
    }
    joints
}

/// Number of nearby vertices each fitted regressor row uses.
const REGRESSOR_SUPPORT: usize = 16;

/// For each joint, the minimum-norm affine combination of its nearest vertices that
/// lands exactly on the joint: a regressor like MANO's (local, summing to one) that
/// reproduces the given rest joints and follows the mesh under shape changes.
fn fit_joint_regressor(vertices: &[DVec3], joints: &[DVec3; NUM_JOINTS]) -> Vec<Vec<(u32, f64)>> {
    joints
        .iter()
        .map(|joint| {
            let mut near: Vec<u32> = (0..vertices.len() as u32).collect();
            near.sort_by(|a, b| {
                let da = vertices[*a as usize].distance_squared(*joint);
                let db = vertices[*b as usize].distance_squared(*joint);
                da.total_cmp(&db).then(a.cmp(b))
            });
            near.truncate(REGRESSOR_SUPPORT);
            // Solve A w = [joint; 1] with A = [v_i; 1] (4 x n), w = A^T (A A^T)^-1 b,
            // in coordinates centred on the joint for conditioning.
            let rel: Vec<DVec3> = near.iter().map(|i| vertices[*i as usize] - *joint).collect();
            let mut m = [[0.0f64; 4]; 4];
            for r in &rel {
                let a = [r.x, r.y, r.z, 1.0];
                for (row, ar) in m.iter_mut().zip(a) {
                    for (cell, ac) in row.iter_mut().zip(a) {
                        *cell += ar * ac;
                    }
                }
            }
            let y = solve4(m, [0.0, 0.0, 0.0, 1.0]);
            near.iter()
                .zip(&rel)
                .map(|(i, r)| (*i, y[0] * r.x + y[1] * r.y + y[2] * r.z + y[3]))
                .collect()
        })
        .collect()
}

/// Gaussian elimination with partial pivoting on a 4 x 4 system.
fn solve4(mut m: [[f64; 4]; 4], mut b: [f64; 4]) -> [f64; 4] {
    for col in 0..4 {
        let pivot = (col..4)
            .max_by(|x, y| m[*x][col].abs().total_cmp(&m[*y][col].abs()))
            .unwrap_or(col);
        m.swap(col, pivot);
        b.swap(col, pivot);
        let pivot_row = m[col];
        for row in col + 1..4 {
            let f = m[row][col] / pivot_row[col];
            for (cell, p) in m[row][col..].iter_mut().zip(&pivot_row[col..]) {
                *cell -= f * p;
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = [0.0; 4];
    for row in (0..4).rev() {
        let s: f64 = (row + 1..4).map(|c| m[row][c] * x[c]).sum();
        x[row] = (b[row] - s) / m[row][row];
    }
    x
}

/// Rotation matrix entries used by the pose blend shapes: `(R_k - I)` for joints 1..15.
pub(crate) fn pose_features(local: &[DMat3; NUM_JOINTS]) -> [f64; NUM_POSE_FEATURES] {
    let mut out = [0.0; NUM_POSE_FEATURES];
    for k in 1..NUM_JOINTS {
        let m = local[k] - DMat3::IDENTITY;
        for r in 0..3 {
            for c in 0..3 {
                out[9 * (k - 1) + 3 * r + c] = m.col(c)[r];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solve4_solves() {
        let m = [
            [4.0, 1.0, 0.0, 2.0],
            [1.0, 3.0, 1.0, 0.0],
            [0.0, 1.0, 5.0, 1.0],
            [2.0, 0.0, 1.0, 6.0],
        ];
        let x_true = [1.0, -2.0, 0.5, 3.0];
        let b = m.map(|row| row.iter().zip(x_true).map(|(a, x)| a * x).sum());
        let x = solve4(m, b);
        for (a, b) in x.iter().zip(x_true) {
            assert!((a - b).abs() < 1e-12);
        }
    }

    #[test]
    fn models_of_no_hand_are_refused_naming_the_array() {
        let arrays = HandModel::open().to_mano();
        assert!(HandModel::from_mano(arrays.clone()).is_ok());
        type Edit = fn(&mut ManoArrays);
        let cases: [(Edit, &str); 4] = [
            (|a| a.v_template[3][1] = 5000.0, "v_template"),
            (|a| a.posedirs[7] = 1e30, "posedirs"),
            (
                |a| a.j_regressor.iter_mut().take(778).for_each(|w| *w = 0.0),
                "J_regressor",
            ),
            (
                |a| {
                    a.hands_mean = Some(vec![f64::NAN; 45]);
                    a.hands_components = Some(vec![0.0; 45]);
                },
                "hands_mean",
            ),
        ];
        for (edit, key) in cases {
            let mut a = arrays.clone();
            edit(&mut a);
            match HandModel::from_mano(a) {
                Err(HandModelError::Value { key: got, .. }) => assert_eq!(got, key),
                other => panic!("{key}: {other:?}"),
            }
        }
    }

    #[test]
    fn shape_coefficients_must_be_finite_and_in_range() {
        // The values are checked before their count (the open hand has no shape space).
        let model = HandModel::open();
        assert!(matches!(
            model.shaped(&[MAX_BETA, -MAX_BETA]),
            Err(HandModelError::TooManyBetas { given: 2, .. })
        ));
        for (betas, index) in [(vec![f64::NAN], 0), (vec![0.5, -1e3], 1), (vec![0.0, f64::INFINITY], 1)] {
            match model.shaped(&betas) {
                Err(HandModelError::BadBeta { index: at, .. }) => assert_eq!(at, index, "{betas:?}"),
                other => panic!("{betas:?}: {other:?}"),
            }
        }
    }

    #[test]
    fn fitted_regressor_reproduces_the_rest_joints() {
        let model = HandModel::open();
        let rows = fit_joint_regressor(model.template(), &model.data.rest_joints);
        let joints = regress(&rows, model.template());
        for (a, b) in joints.iter().zip(model.data.rest_joints) {
            assert!(a.distance(b) < 1e-12);
        }
        for row in &rows {
            let sum: f64 = row.iter().map(|(_, w)| w).sum();
            assert!((sum - 1.0).abs() < 1e-12);
        }
    }
}
