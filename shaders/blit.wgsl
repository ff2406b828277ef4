// Draws the airway renderer's colour target over the paint callback's viewport (egui's pass
// sets the viewport to the callback rect): one triangle that covers it, nearest sampling, as
// the target has the viewport's size in pixels.

@group(0) @binding(0) var picture: texture_2d<f32>;
@group(0) @binding(1) var picture_sampler: sampler;

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

@vertex
fn vs_blit(@builtin(vertex_index) i: u32) -> VertexOut {
    // (-1, -1), (3, -1), (-1, 3): a triangle whose inside holds the whole [-1, 1] square.
    let x = f32(i32(i & 1u) * 4 - 1);
    let y = f32(i32(i >> 1u) * 4 - 1);
    var out: VertexOut;
    out.clip = vec4<f32>(x, y, 0.0, 1.0);
    out.uv = vec2<f32>((x + 1.0) * 0.5, (1.0 - y) * 0.5);
    return out;
}

// Into a non-sRGB target (Rgba8Unorm, Bgra8Unorm): the bytes as the renderer wrote them.
@fragment
fn fs_blit(in: VertexOut) -> @location(0) vec4<f32> {
    return textureSample(picture, picture_sampler, in.uv);
}

// Into an sRGB target, which encodes what it is given: decode first so the bytes stay the same.
@fragment
fn fs_blit_srgb(in: VertexOut) -> @location(0) vec4<f32> {
    let c = textureSample(picture, picture_sampler, in.uv);
    let low = c.rgb / 12.92;
    let high = pow((c.rgb + vec3<f32>(0.055)) / 1.055, vec3<f32>(2.4));
    return vec4<f32>(select(high, low, c.rgb <= vec3<f32>(0.04045)), c.a);
}
