//! Binary glTF 2.0 output of plain (unanimated) meshes.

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

/// glTF requires buffer views to start on 4-byte boundaries.
fn pad_to_4(bin: &mut Vec<u8>) {
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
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
    root: json::Root,
    bin: Vec<u8>,
    nodes: Vec<json::Index<json::Node>>,
}

impl GlbWriter {
    /// An empty file whose `asset.generator` names cams.
    pub fn new() -> Self {
        let mut root = json::Root::default();
        root.asset.generator = Some(format!("cams {}", env!("CARGO_PKG_VERSION")));
        Self {
            root,
            bin: Vec::new(),
            nodes: Vec::new(),
        }
    }

    fn view(&mut self, bytes: &[u8], target: json::buffer::Target) -> json::Index<json::buffer::View> {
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
            target: Some(Valid(target)),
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

    /// Adds a mesh as its own node.
    pub fn add_mesh(&mut self, mesh: &MeshData<'_>) {
        use json::accessor::{ComponentType, Type};
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for p in mesh.positions {
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        let pos_bytes: Vec<u8> = mesh.positions.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let nrm_bytes: Vec<u8> = mesh.normals.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let idx_bytes: Vec<u8> = mesh.triangles.iter().flatten().flat_map(|v| v.to_le_bytes()).collect();
        let target = json::buffer::Target::ArrayBuffer;
        let pos_view = self.view(&pos_bytes, target);
        let positions = self.accessor(
            pos_view,
            mesh.positions.len(),
            ComponentType::F32,
            Type::Vec3,
            Some((lo.to_vec(), hi.to_vec())),
        );
        let nrm_view = self.view(&nrm_bytes, target);
        let normals = self.accessor(nrm_view, mesh.normals.len(), ComponentType::F32, Type::Vec3, None);
        let idx_view = self.view(&idx_bytes, json::buffer::Target::ElementArrayBuffer);
        let indices = self.accessor(
            idx_view,
            mesh.triangles.len() * 3,
            ComponentType::U32,
            Type::Scalar,
            None,
        );

        let material = self.root.push(json::Material {
            name: Some(format!("{}-material", mesh.name)),
            pbr_metallic_roughness: json::material::PbrMetallicRoughness {
                base_color_factor: json::material::PbrBaseColorFactor(mesh.color),
                metallic_factor: json::material::StrengthFactor(0.0),
                roughness_factor: json::material::StrengthFactor(0.7),
                ..Default::default()
            },
            ..Default::default()
        });
        let mut attributes = BTreeMap::new();
        attributes.insert(Valid(json::mesh::Semantic::Positions), positions);
        attributes.insert(Valid(json::mesh::Semantic::Normals), normals);
        let mesh_index = self.root.push(json::Mesh {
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
        });
        let node = self.root.push(json::Node {
            mesh: Some(mesh_index),
            name: Some(mesh.name.to_string()),
            ..Default::default()
        });
        self.nodes.push(node);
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
        let scene = self.root.push(json::Scene {
            extensions: None,
            extras: Default::default(),
            name: Some("cams".into()),
            nodes: self.nodes.clone(),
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
