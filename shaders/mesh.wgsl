// Offscreen airway renderer: a shaded mesh (cut away where seen from outside) and unlit ring bands.
// Scene coordinates are the bronchoscope camera frame: x right, y down, z forward; camera at origin.

struct Uniforms {
    view_proj: mat4x4<f32>,
    // xyz: viewpoint of the rendered image, w unused.
    eye: vec4<f32>,
    // x, y: nearest and farthest distance of the scene from the eye (depth cueing).
    distance_range: vec4<f32>,
};

@group(0) @binding(0) var<uniform> u: Uniforms;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) color: vec4<f32>,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) color: vec3<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = u.view_proj * vec4<f32>(v.position, 1.0);
    out.world = v.position;
    out.color = v.color.rgb;
    return out;
}

@fragment
fn fs_mesh(in: VertexOut) -> @location(0) vec4<f32> {
    // Face normal from screen-space derivatives (flat shading, no per-vertex normals needed).
    let raw = cross(dpdx(in.world), dpdy(in.world));
    let len = length(raw);
    var n = vec3<f32>(0.0, 0.0, -1.0);
    if (len > 1e-12) {
        n = raw / len;
    }
    // The inner side of the wall is the side the bronchoscope (at the origin) saw.
    if (dot(n, -in.world) < 0.0) {
        n = -n;
    }
    let to_eye = normalize(u.eye.xyz - in.world);
    let facing = dot(n, to_eye);
    // Seen from outside: cut the wall away so the lumen behind it shows.
    if (facing < 0.0) {
        discard;
    }
    // Headlight: light comes from the viewpoint; farther wall is dimmer (depth cue).
    let span = max(u.distance_range.y - u.distance_range.x, 1e-6);
    let t = clamp((length(u.eye.xyz - in.world) - u.distance_range.x) / span, 0.0, 1.0);
    let shade = (0.15 + 0.85 * pow(facing, 1.5)) * mix(1.0, 0.5, t);
    return vec4<f32>(in.color * shade, 1.0);
}

@fragment
fn fs_ring(in: VertexOut) -> @location(0) vec4<f32> {
    return vec4<f32>(in.color, 1.0);
}

@fragment
fn fs_plane(in: VertexOut) -> @location(0) vec4<f32> {
    // Translucent: blended over the mesh, depth-tested but not written.
    return vec4<f32>(in.color, 0.35);
}
