//! Binary glTF 2.0 output: a small builder over gltf-json (buffers, accessors, meshes,
//! materials, nodes) that the plain-mesh writer and the animated sequence writer share.

use std::borrow::Cow;
use std::collections::BTreeMap;

use gltf_json as json;
use json::validation::Checked::Valid;
use json::validation::USize64;

/// An sRGB base colour with alpha, each in [0, 1].
pub type Rgba = [f32; 4];

/// One mesh to write: positions in metres, per-vertex normals, triangles.
#[derive(Clone, Debug)]
pub struct MeshData<'a> {
    /// Node and mesh name, e.g. `hand`.
    pub name: &'a str,
    /// Vertex positions.
    pub positions: &'a [[f32; 3]],
    /// Unit vertex normals, one per position.
    pub normals: &'a [[f32; 3]],
    /// Triangles, counter-clockwise seen from outside.
    pub triangles: &'a [[u32; 3]],
    /// The material's base colour.
    pub color: Rgba,
}

/// Skinning attributes for a mesh: up to four (joint, weight) pairs per vertex.
#[derive(Clone, Debug)]
pub(crate) struct SkinAttributes<'a> {
    /// Joint indices into the skin's joint list.
    pub joints: &'a [[u8; 4]],
    /// Weights summing to one.
    pub weights: &'a [[f32; 4]],
}

/// glTF requires buffer views to start on 4-byte boundaries.
fn pad_to_4(bin: &mut Vec<u8>) {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
}

fn le_bytes<T: Copy, const N: usize>(values: &[T], to: impl Fn(T) -> [u8; N]) -> Vec<u8> {
    values.iter().flat_map(|v| to(*v)).collect()
}

/// Collects meshes into one binary glTF file (one buffer, one scene, a node per mesh).
///
/// ```
/// use cams_io::{GlbWriter, MeshData};
///
/// let mut glb = GlbWriter::new();
/// glb.add_mesh(&MeshData {
///     name: "triangle",
///     positions: &[[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.0, 0.1, 0.0]],
///     normals: &[[0.0, 0.0, 1.0]; 3],
///     triangles: &[[0, 1, 2]],
///     color: [0.8, 0.8, 0.8, 1.0],
/// });
/// let bytes = glb.finish().unwrap();
/// assert_eq!(&bytes[..4], b"glTF");
/// ```
#[derive(Default)]
pub struct GlbWriter {
    pub(crate) root: json::Root,
    bin: Vec<u8>,
    /// The scene's root nodes.
    pub(crate) scene_nodes: Vec<json::Index<json::Node>>,
    /// Raw JSON for the scene's `extras`.
    pub(crate) scene_extras: Option<String>,
}

impl GlbWriter {
    /// An empty file whose `asset.generator` names cams.
    pub fn new() -> Self {
        let mut root = json::Root::default();
        root.asset.generator = Some(format!("cams {}", env!("CARGO_PKG_VERSION")));
        Self {
            root,
            ..Default::default()
        }
    }

    pub(crate) fn view(
        &mut self,
        bytes: &[u8],
        target: Option<json::buffer::Target>,
    ) -> json::Index<json::buffer::View> {
        pad_to_4(&mut self.bin);
        let offset = self.bin.len();
        self.bin.extend_from_slice(bytes);
        self.root.push(json::buffer::View {
            buffer: json::Index::new(0),
            byte_length: USize64::from(bytes.len()),
            byte_offset: Some(USize64::from(offset)),
            byte_stride: None,
            extensions: None,
            extras: Default::default(),
            name: None,
            target: target.map(Valid),
        })
    }

    fn accessor(
        &mut self,
        view: json::Index<json::buffer::View>,
        count: usize,
        component: json::accessor::ComponentType,
        type_: json::accessor::Type,
        bounds: Option<(Vec<f32>, Vec<f32>)>,
    ) -> json::Index<json::Accessor> {
        let (min, max) = match bounds {
            Some((lo, hi)) => (Some(json::Value::from(lo)), Some(json::Value::from(hi))),
            None => (None, None),
        };
        self.root.push(json::Accessor {
            buffer_view: Some(view),
            byte_offset: Some(USize64(0)),
            count: USize64::from(count),
            component_type: Valid(json::accessor::GenericComponentType(component)),
            extensions: None,
            extras: Default::default(),
            type_: Valid(type_),
            min,
            max,
            name: None,
            normalized: false,
            sparse: None,
        })
    }

    /// A float accessor of `components`-wide elements (`type_` must match), with
    /// per-component bounds when `bounds` (positions and animation inputs need them).
    pub(crate) fn float_accessor(
        &mut self,
        values: &[f32],
        type_: json::accessor::Type,
        components: usize,
        target: Option<json::buffer::Target>,
        bounds: bool,
    ) -> json::Index<json::Accessor> {
        let count = values.len() / components;
        let minmax = bounds.then(|| {
            let mut lo = vec![f32::INFINITY; components];
            let mut hi = vec![f32::NEG_INFINITY; components];
            for chunk in values.chunks_exact(components) {
                for (c, v) in chunk.iter().enumerate() {
                    lo[c] = lo[c].min(*v);
                    hi[c] = hi[c].max(*v);
                }
            }
            (lo, hi)
        });
        let view = self.view(&le_bytes(values, f32::to_le_bytes), target);
        self.accessor(view, count, json::accessor::ComponentType::F32, type_, minmax)
    }

    /// A material with a base colour.
    pub(crate) fn material(&mut self, name: &str, color: Rgba) -> json::Index<json::Material> {
        self.root.push(json::Material {
            name: Some(name.to_string()),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor(color),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.7),
                ..Default::default()
            },
            ..Default::default()
        })
    }

    /// A triangle mesh (with skinning attributes when given).
    pub(crate) fn mesh(&mut self, mesh: &MeshData<'_>, skin: Option<&SkinAttributes<'_>>) -> json::Index<json::Mesh> {
        use json::accessor::{ComponentType, Type};
        let target = Some(json::buffer::Target::ArrayBuffer);
        let positions = self.float_accessor(mesh.positions.as_flattened(), Type::Vec3, 3, target, true);
        let normals = self.float_accessor(mesh.normals.as_flattened(), Type::Vec3, 3, target, false);
        let idx_view = self.view(
            &le_bytes(mesh.triangles.as_flattened(), u32::to_le_bytes),
            Some(json::buffer::Target::ElementArrayBuffer),
        );
        let indices = self.accessor(
            idx_view,
            mesh.triangles.len() * 3,
            ComponentType::U32,
            Type::Scalar,
            None,
        );
        let material = self.material(&format!("{}-material", mesh.name), mesh.color);
        let mut attributes = BTreeMap::new();
        attributes.insert(Valid(json::mesh::Semantic::Positions), positions);
        attributes.insert(Valid(json::mesh::Semantic::Normals), normals);
        if let Some(skin) = skin {
            let joints_view = self.view(skin.joints.as_flattened(), target);
            let joints = self.accessor(joints_view, skin.joints.len(), ComponentType::U8, Type::Vec4, None);
            let weights = self.float_accessor(skin.weights.as_flattened(), Type::Vec4, 4, target, false);
            attributes.insert(Valid(json::mesh::Semantic::Joints(0)), joints);
            attributes.insert(Valid(json::mesh::Semantic::Weights(0)), weights);
        }
        self.root.push(json::Mesh {
            extensions: None,
            extras: Default::default(),
            name: Some(mesh.name.to_string()),
            primitives: vec![json::mesh::Primitive {
                attributes,
                extensions: None,
                extras: Default::default(),
                indices: Some(indices),
                material: Some(material),
                mode: Valid(json::mesh::Mode::Triangles),
                targets: None,
            }],
            weights: None,
        })
    }

    /// Adds a mesh as its own root node.
    pub fn add_mesh(&mut self, mesh: &MeshData<'_>) {
        let mesh_index = self.mesh(mesh, None);
        let node = self.root.push(json::Node {
            mesh: Some(mesh_index),
            name: Some(mesh.name.to_string()),
            ..Default::default()
        });
        self.scene_nodes.push(node);
    }

    /// The finished `.glb` bytes.
    pub fn finish(mut self) -> Result<Vec<u8>, String> {
        pad_to_4(&mut self.bin);
        self.root.push(json::Buffer {
            byte_length: USize64::from(self.bin.len()),
            extensions: None,
            extras: Default::default(),
            name: None,
            uri: None,
        });
        let extras = match self.scene_extras.take() {
            Some(text) => Some(json::extras::RawValue::from_string(text).map_err(|e| e.to_string())?),
            None => None,
        };
        let scene = self.root.push(json::Scene {
            extensions: None,
            extras,
            name: Some("cams".into()),
            nodes: self.scene_nodes.clone(),
        });
        self.root.scene = Some(scene);
        let json = json::serialize::to_vec(&self.root).map_err(|e| e.to_string())?;
        let glb = gltf::binary::Glb {
            header: gltf::binary::Header {
                magic: *b"glTF",
                version: 2,
                // Computed by the writer.
                length: 0,
            },
            json: Cow::Owned(json),
            bin: Some(Cow::Owned(self.bin)),
        };
        glb.to_vec().map_err(|e| e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_written_triangle_reads_back() {
        let mut w = GlbWriter::new();
        w.add_mesh(&MeshData {
            name: "tri",
            positions: &[[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            normals: &[[0.0, 0.0, 1.0]; 3],
            triangles: &[[0, 1, 2]],
            color: [1.0, 0.0, 0.0, 1.0],
        });
        let bytes = w.finish().unwrap();
        assert_eq!(bytes.len() % 4, 0);
        let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
        let mesh = gltf.meshes().next().unwrap();
        assert_eq!(mesh.name(), Some("tri"));
        let prim = mesh.primitives().next().unwrap();
        assert_eq!(prim.indices().unwrap().count(), 3);
        assert_eq!(gltf.nodes().next().unwrap().name(), Some("tri"));
    }
}
