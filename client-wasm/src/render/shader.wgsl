// The character and the floor. Two frames are blended on the GPU: two position/normal streams
// and a weight in the vertex shader, two textures and the same weight in the fragment shader.
// A virtual light casts a shadow from a depth map, softened by 3x3 percentage-closer filtering.

struct Globals {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    // xyz: direction towards the light; w: shadow map texel size.
    light_dir: vec4<f32>,
    // x: weight of frame b; y: floor size; zw: unused.
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> g: Globals;
@group(0) @binding(1) var shadow_map: texture_depth_2d;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;
@group(1) @binding(0) var tex_a: texture_2d<f32>;
@group(1) @binding(1) var tex_b: texture_2d<f32>;
@group(1) @binding(2) var tex_sampler: sampler;

struct CharacterIn {
    @location(0) uv: vec2<f32>,
    @location(1) pos_a: vec3<f32>,
    @location(2) nrm_a: vec3<f32>,
    @location(3) pos_b: vec3<f32>,
    @location(4) nrm_b: vec3<f32>,
};

struct Varyings {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) world: vec3<f32>,
};

fn blended(v: CharacterIn) -> vec3<f32> {
    return mix(v.pos_a, v.pos_b, g.params.x);
}

@vertex
fn vs_character(v: CharacterIn) -> Varyings {
    var out: Varyings;
    let p = blended(v);
    out.clip = g.view_proj * vec4<f32>(p, 1.0);
    out.uv = v.uv;
    out.normal = mix(v.nrm_a, v.nrm_b, g.params.x);
    out.world = p;
    return out;
}

@vertex
fn vs_shadow(v: CharacterIn) -> @builtin(position) vec4<f32> {
    return g.light_view_proj * vec4<f32>(blended(v), 1.0);
}

// The fraction of light reaching `world`: 3x3 comparisons around its place in the shadow map.
fn lit(world: vec3<f32>, bias: f32) -> f32 {
    let lp = g.light_view_proj * vec4<f32>(world, 1.0);
    let ndc = lp.xyz / lp.w;
    let uv = ndc.xy * vec2<f32>(0.5, -0.5) + vec2<f32>(0.5, 0.5);
    let texel = g.light_dir.w;
    var sum = 0.0;
    for (var y = -1; y <= 1; y++) {
        for (var x = -1; x <= 1; x++) {
            sum += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + vec2<f32>(f32(x), f32(y)) * texel, ndc.z - bias);
        }
    }
    let inside = all(uv >= vec2<f32>(0.0)) && all(uv <= vec2<f32>(1.0)) && ndc.z <= 1.0;
    return select(1.0, sum / 9.0, inside);
}

@fragment
fn fs_character(v: Varyings) -> @location(0) vec4<f32> {
    let colour = mix(textureSample(tex_a, tex_sampler, v.uv), textureSample(tex_b, tex_sampler, v.uv), g.params.x);
    let n = normalize(v.normal);
    let diffuse = max(dot(n, g.light_dir.xyz), 0.0);
    let light = 0.45 + 0.75 * diffuse * lit(v.world, 0.004);
    return vec4<f32>(colour.rgb * light, 1.0);
}

struct FloorIn {
    @location(0) pos: vec3<f32>,
};

@vertex
fn vs_floor(v: FloorIn) -> Varyings {
    var out: Varyings;
    out.clip = g.view_proj * vec4<f32>(v.pos, 1.0);
    out.uv = v.pos.xz;
    out.normal = vec3<f32>(0.0, 1.0, 0.0);
    out.world = v.pos;
    return out;
}

@fragment
fn fs_floor(v: Varyings) -> @location(0) vec4<f32> {
    // A quiet checkerboard of half-metre tiles that fades towards the floor's edge.
    let tile = (i32(floor(v.uv.x * 2.0)) + i32(floor(v.uv.y * 2.0))) & 1;
    let base = select(vec3<f32>(0.62, 0.64, 0.67), vec3<f32>(0.56, 0.58, 0.61), tile == 1);
    let fade = clamp(length(v.uv) / g.params.y, 0.0, 1.0);
    let diffuse = max(g.light_dir.y, 0.0);
    let light = 0.5 + 0.6 * diffuse * lit(v.world, 0.002);
    let sky = vec3<f32>(0.52, 0.58, 0.68); // SKY in mod.rs
    return vec4<f32>(mix(base * light, sky, fade * fade), 1.0);
}
