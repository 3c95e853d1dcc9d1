// The viewer's one shader: lit triangle meshes with per-vertex colours, and flat lines.

struct View {
    view_projection: mat4x4<f32>,
    eye: vec4<f32>,
    // x = 1: the target is not sRGB (the window's surface may not be), so colours are
    // encoded here.
    output: vec4<f32>,
    background: vec4<f32>,
};

@group(0) @binding(0) var<uniform> view: View;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec4<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = view.view_projection * vec4<f32>(v.position, 1.0);
    out.world = v.position;
    out.normal = v.normal;
    out.color = v.color;
    return out;
}

/// Linear to sRGB when the target does not do it.
fn encode(linear: vec3<f32>) -> vec3<f32> {
    let c = clamp(linear, vec3<f32>(0.0), vec3<f32>(1.0));
    let srgb = select(1.055 * pow(c, vec3<f32>(1.0 / 2.4)) - 0.055, 12.92 * c, c <= vec3<f32>(0.0031308));
    return select(linear, srgb, view.output.x > 0.5);
}

// The background: one triangle over the viewport, at the far plane.
@vertex
fn vs_background(@builtin(vertex_index) i: u32) -> @builtin(position) vec4<f32> {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    return vec4<f32>(uv * 2.0 - 1.0, 1.0, 1.0);
}

@fragment
fn fs_background() -> @location(0) vec4<f32> {
    return vec4<f32>(encode(view.background.rgb), 1.0);
}

@fragment
fn fs_mesh(in: VertexOut) -> @location(0) vec4<f32> {
    // A zero normal asks for flat shading; derivatives must be taken in uniform control
    // flow, so the face normal is always computed and then selected.
    let face = cross(dpdx(in.world), dpdy(in.world));
    let smooth_normal = dot(in.normal, in.normal) > 1e-12;
    var n = normalize(select(face, in.normal, smooth_normal));
    let to_eye = normalize(view.eye.xyz - in.world);
    // Two-sided: open meshes and the inside of a lid are lit like their outside.
    if dot(n, to_eye) < 0.0 {
        n = -n;
    }
    let key = normalize(vec3<f32>(0.35, 0.9, 0.45));
    let fill = normalize(vec3<f32>(-0.6, 0.25, -0.5));
    // Sky above, ground below, a key and a fill light fixed in the world, and a weak
    // headlight so that no face toward the camera goes black.
    let ambient = mix(0.22, 0.42, 0.5 + 0.5 * n.y);
    let diffuse = 0.55 * max(dot(n, key), 0.0) + 0.2 * max(dot(n, fill), 0.0) + 0.15 * max(dot(n, to_eye), 0.0);
    let half_vector = normalize(key + to_eye);
    let specular = 0.12 * pow(max(dot(n, half_vector), 0.0), 32.0);
    return vec4<f32>(encode(in.color.rgb * (ambient + diffuse) + vec3<f32>(specular)), in.color.a);
}

@fragment
fn fs_line(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(encode(in.color.rgb), in.color.a);
}
