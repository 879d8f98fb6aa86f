#version 300 es
// The BTF render of `fbtf view`: the twin, in GLSL ES 3.00, of fbtf-gpu's CPU reference
// (crates/fbtf-gpu/src/cpu.rs `btf_sample`, `vdim_at`, `flat_bilinear`, `factor_view`; render.rs
// `pixel`) and of fbtf::directions (`DirectionMesh::locate`, `barycentric`, `cell_of`): the same
// operations in the same order, in f32. Every function below names the one it mirrors. The
// tests compare this shader, run in a browser, with `fbtf render --cpu`. A factorized level with
// `factor_visibility` (annex FZ.1.7) multiplies each light's stored channels by its share,
// filtered with the weights of the spatial factors (FZ.2.2a, FZ.2.5); the tests compare that
// with their own CPU reference of the same operations (tests/view_browser.rs).
precision highp float;
precision highp int;
precision highp sampler2D;
precision highp sampler2DArray;
precision highp isampler2D;

// --- data (see app.js for the layouts) -----------------------------------------------------
uniform sampler2D u_lut;          // 256 x 1 R32F: fbtf::colour::srgb8_table
uniform sampler2D u_meshf;        // linear RG32F: projected points of the view then light mesh
uniform isampler2D u_meshi;       // linear R32I: triangles, cell starts, cell lists of both
uniform ivec4 u_vmesh;            // view mesh: point base, triangle base, cell-start base, list base
uniform ivec4 u_lmesh;            // light mesh, same
uniform ivec2 u_vcount;           // view mesh: triangles, points
uniform ivec2 u_lcount;           // light mesh: triangles, points
uniform sampler2D u_vref;         // RG32F [H][W]: R(i, j) (spec 9.3)
uniform sampler2DArray u_voff;    // RG32F [V][H][W]: offsets of every view
uniform sampler2DArray u_refl;    // stored reflectance: layer = view, atlas of lights
uniform sampler2D u_fang;         // linear R16F: factor_angular [C, N, V, L]
uniform sampler2DArray u_fspat;   // R16F layers c * N + k: factor_spatial [Hf][Wf]
uniform sampler2DArray u_fvis;    // R8 factor_visibility: light l in layer l / u_vis_per, rows
                                  // (l mod u_vis_per) * Hf + b, column a

uniform int u_format;             // 0: u8 sRGB codes, 1: f16 linear, 2: factors
uniform ivec2 u_ref_size;         // W, H of the loaded level
uniform ivec2 u_flat_size;        // Wf, Hf
uniform int u_lights;             // L
uniform int u_views;              // V
uniform int u_atlas_rows;         // lights per atlas column
uniform int u_channels;           // channels used (<= 3)
uniform int u_fn;                 // N (factor components axis)
uniform ivec3 u_fcomp;            // components used per channel
uniform bool u_ycocg;
uniform bool u_fsrgb;
uniform bool u_vis;               // the level has factor_visibility (annex FZ.1.7)
uniform int u_vis_per;            // lights per layer of u_fvis

// --- frame ---------------------------------------------------------------------------------
uniform vec2 u_out;               // output size in pixels
uniform int u_shape;              // 0 plane, 1 sphere
uniform float u_tiles;
uniform float u_zoom;             // sphere magnification (1 = fbtf render's framing)
uniform vec3 u_cam;
uniform vec3 u_light;
uniform vec3 u_right;
uniform vec3 u_up;
uniform bool u_probe;             // evaluate btf_sample at u_probe_p (tests), linear output
uniform vec4 u_probe_xy;          // x, y (tile units)
uniform vec3 u_probe_vd;
uniform vec3 u_probe_ld;

out vec4 o_colour;

const int GRID = 16;              // fbtf::directions::GRID
const int LIN = 4096;             // width of the linear textures

ivec2 lin(int i) { return ivec2(i % LIN, i / LIN); }
int fetch_i(int i) { return texelFetch(u_meshi, lin(i), 0).r; }
vec2 fetch_p(int i) { return texelFetch(u_meshf, lin(i), 0).rg; }

// fbtf::directions::barycentric
vec3 barycentric(vec2 a, vec2 b, vec2 c, vec2 p) {
    vec2 v0 = b - a;
    vec2 v1 = c - a;
    vec2 v2 = p - a;
    float den = v0.x * v1.y - v1.x * v0.y;
    float l1 = (v2.x * v1.y - v1.x * v2.y) / den;
    float l2 = (v0.x * v2.y - v2.x * v0.y) / den;
    return vec3(1.0 - l1 - l2, l1, l2);
}

// fbtf::directions::cell_of
int cell_of(float x) {
    float c = floor((x + 1.0) * 0.5 * float(GRID));
    return int(clamp(c, 0.0, float(GRID - 1)));
}

ivec3 triangle(ivec4 m, int t) {
    int k = m.y + 3 * t;
    return ivec3(fetch_i(k), fetch_i(k + 1), fetch_i(k + 2));
}

// fbtf::directions::DirectionMesh::locate
void locate(ivec4 m, ivec2 count, vec2 p, out ivec3 idx, out vec3 w) {
    if (count.x == 0) {
        int best = 0;
        float bd = 3.0e38;
        for (int k = 0; k < count.y; k++) {
            vec2 q = fetch_p(m.x + k);
            float d = (q.x - p.x) * (q.x - p.x) + (q.y - p.y) * (q.y - p.y);
            if (d < bd) { bd = d; best = k; }
        }
        idx = ivec3(best);
        w = vec3(1.0, 0.0, 0.0);
        return;
    }
    int cell = cell_of(p.y) * GRID + cell_of(p.x);
    int s = fetch_i(m.z + cell);
    int e = fetch_i(m.z + cell + 1);
    int best_t = fetch_i(m.w + s);
    vec3 best_b = vec3(0.0);
    float best_score = -3.4e38;
    for (int k = s; k < e; k++) {
        int t = fetch_i(m.w + k);
        ivec3 tri = triangle(m, t);
        vec3 b = barycentric(fetch_p(m.x + tri.x), fetch_p(m.x + tri.y), fetch_p(m.x + tri.z), p);
        float score = min(min(b.x, b.y), b.z);
        if (score > best_score) { best_score = score; best_t = t; best_b = b; }
    }
    vec3 c = max(best_b, vec3(0.0));
    float sum = c.x + c.y + c.z;
    idx = triangle(m, best_t);
    w = vec3(c.x / sum, c.y / sum, c.z / sum);
}

// cpu.rs wrapi, on the float cell corner: (i mod n) in [0, n)
int wrapf(float i, int n) {
    float fn_ = float(n);
    return int(i - fn_ * floor(i / fn_));
}

vec2 vref(int i, int j) { return texelFetch(u_vref, ivec2(i, j), 0).rg; }
vec2 voff(int v, int i, int j) { return texelFetch(u_voff, ivec3(i, j, v), 0).rg; }

// cpu.rs unwrap
vec2 unwrap_to(vec2 r, vec2 r0) { return r - floor(r - r0 + 0.5); }

// cpu.rs vdim_at: bilinear over the four nearest reference texels of R + Δ_v
vec2 vdim_at(int v, float x, float y) {
    float fx = x * float(u_ref_size.x) - 0.5;
    float fy = y * float(u_ref_size.y) - 0.5;
    float x0 = floor(fx);
    float y0 = floor(fy);
    int i0 = wrapf(x0, u_ref_size.x);
    int j0 = wrapf(y0, u_ref_size.y);
    int i1 = (i0 + 1) % u_ref_size.x;
    int j1 = (j0 + 1) % u_ref_size.y;
    float tx = fx - x0;
    float ty = fy - y0;
    vec2 r00 = vref(i0, j0);
    vec2 q0 = r00 + voff(v, i0, j0);
    vec2 q1 = unwrap_to(vref(i1, j0), r00) + voff(v, i1, j0);
    vec2 q2 = unwrap_to(vref(i0, j1), r00) + voff(v, i0, j1);
    vec2 q3 = unwrap_to(vref(i1, j1), r00) + voff(v, i1, j1);
    return (1.0 - ty) * ((1.0 - tx) * q0 + tx * q1) + ty * ((1.0 - tx) * q2 + tx * q3);
}

// Material::sample for stored reflectance: linear RGB of (v, l, a, b)
vec3 sample_stored(int v, int l, int a, int b) {
    int col = l / u_atlas_rows;
    int row = l - col * u_atlas_rows;
    vec3 s = texelFetch(u_refl, ivec3(col * u_flat_size.x + a, row * u_flat_size.y + b, v), 0).rgb;
    if (u_format == 0) {
        ivec3 code = ivec3(floor(s * 255.0 + 0.5));
        return vec3(texelFetch(u_lut, ivec2(code.r, 0), 0).r,
                    texelFetch(u_lut, ivec2(code.g, 0), 0).r,
                    texelFetch(u_lut, ivec2(code.b, 0), 0).r);
    }
    return s;
}

struct Cell { int a0; int a1; int b0; int b1; float tx; float ty; };

// cpu.rs flat_cell
Cell flat_cell(vec2 uv) {
    float fx = uv.x * float(u_flat_size.x) - 0.5;
    float fy = uv.y * float(u_flat_size.y) - 0.5;
    float x0 = floor(fx);
    float y0 = floor(fy);
    Cell c;
    c.a0 = wrapf(x0, u_flat_size.x);
    c.b0 = wrapf(y0, u_flat_size.y);
    c.a1 = (c.a0 + 1) % u_flat_size.x;
    c.b1 = (c.b0 + 1) % u_flat_size.y;
    c.tx = fx - x0;
    c.ty = fy - y0;
    return c;
}

// cpu.rs flat_bilinear
vec3 flat_bilinear(int v, int l, vec2 uv) {
    Cell c = flat_cell(uv);
    vec3 s00 = sample_stored(v, l, c.a0, c.b0);
    vec3 s10 = sample_stored(v, l, c.a1, c.b0);
    vec3 s01 = sample_stored(v, l, c.a0, c.b1);
    vec3 s11 = sample_stored(v, l, c.a1, c.b1);
    return (1.0 - c.ty) * ((1.0 - c.tx) * s00 + c.tx * s10) + c.ty * ((1.0 - c.tx) * s01 + c.tx * s11);
}

// fbtf::colour::srgb_to_linear
float srgb_to_linear(float s) {
    return s <= 0.04045 ? s / 12.92 : pow((s + 0.055) / 1.055, 2.4);
}

// Material::factor_decode (annex FZ.2.2-2.3), with the share `q` of the light (FZ.2.2a: the
// stored channels times q / 255, before the transfer; 1 without factor_visibility)
vec3 factor_decode(vec3 y, float q) {
    vec3 x = y;
    if (u_ycocg && u_channels == 3) {
        x = vec3(y.x + y.y - y.z, y.x + y.z, y.x - y.y - y.z);
    } else if (u_channels == 1) {
        x = vec3(y.x);
    }
    x *= q;
    if (u_fsrgb) {
        return vec3(srgb_to_linear(x.x > 0.0 ? min(x.x, 1.0) : 0.0),
                    srgb_to_linear(x.y > 0.0 ? min(x.y, 1.0) : 0.0),
                    srgb_to_linear(x.z > 0.0 ? min(x.z, 1.0) : 0.0));
    }
    return max(x, vec3(0.0));
}

float angular(int ch, int k, int v, int l) {
    int i = ((ch * u_fn + k) * u_views + v) * u_lights + l;
    return texelFetch(u_fang, lin(i), 0).r;
}

float spatial(int layer, int a, int b) { return texelFetch(u_fspat, ivec3(a, b, layer), 0).r; }

// factor_visibility [l, b, a] / 255 (annex FZ.1.7)
float vis(int l, int a, int b) {
    int layer = l / u_vis_per;
    int row = (l - layer * u_vis_per) * u_flat_size.y + b;
    return texelFetch(u_fvis, ivec3(a, row, layer), 0).r;
}

// The share of light l at the cell, bilinear with the weights of the spatial factors (FZ.2.5)
float share(int l, Cell c) {
    if (!u_vis) return 1.0;
    float q00 = vis(l, c.a0, c.b0);
    float q10 = vis(l, c.a1, c.b0);
    float q01 = vis(l, c.a0, c.b1);
    float q11 = vis(l, c.a1, c.b1);
    return (1.0 - c.ty) * ((1.0 - c.tx) * q00 + c.tx * q10) + c.ty * ((1.0 - c.tx) * q01 + c.tx * q11);
}

// cpu.rs factor_view: spatial factors filtered once, shared by the three lights; each light's
// stored channels times its filtered share (FZ.2.2a) before the transfer
vec3 factor_view(int v, ivec3 li, vec3 lw, vec2 uv) {
    Cell c = flat_cell(uv);
    vec3 y0 = vec3(0.0);
    vec3 y1 = vec3(0.0);
    vec3 y2 = vec3(0.0);
    for (int ch = 0; ch < u_channels; ch++) {
        for (int k = 0; k < u_fcomp[ch]; k++) {
            int layer = ch * u_fn + k;
            float s00 = spatial(layer, c.a0, c.b0);
            float s10 = spatial(layer, c.a1, c.b0);
            float s01 = spatial(layer, c.a0, c.b1);
            float s11 = spatial(layer, c.a1, c.b1);
            float s = (1.0 - c.ty) * ((1.0 - c.tx) * s00 + c.tx * s10) + c.ty * ((1.0 - c.tx) * s01 + c.tx * s11);
            y0[ch] += angular(ch, k, v, li.x) * s;
            y1[ch] += angular(ch, k, v, li.y) * s;
            y2[ch] += angular(ch, k, v, li.z) * s;
        }
    }
    return lw.x * factor_decode(y0, share(li.x, c)) + lw.y * factor_decode(y1, share(li.y, c))
         + lw.z * factor_decode(y2, share(li.z, c));
}

// cpu.rs btf_sample: 3 neighbour views x 3 neighbour lights, each view through its VDIM
vec3 btf_sample(float x, float y, vec3 vd, vec3 ld) {
    ivec3 vi; vec3 vw; ivec3 li; vec3 lw;
    locate(u_vmesh, u_vcount, vd.xy, vi, vw);
    locate(u_lmesh, u_lcount, ld.xy, li, lw);
    vec3 c = vec3(0.0);
    for (int k = 0; k < 3; k++) {
        if (vw[k] == 0.0) continue;
        vec2 uv = vdim_at(vi[k], x, y);
        if (u_format == 2) {
            c += vw[k] * factor_view(vi[k], li, lw, uv);
            continue;
        }
        for (int q = 0; q < 3; q++) {
            if (lw[q] == 0.0) continue;
            vec3 s = flat_bilinear(vi[k], li[q], uv);
            float w = vw[k] * lw[q];
            c += w * s;
        }
    }
    return c;
}

// fbtf::colour::linear_to_srgb8 (to the rounding of f32)
float to_srgb8(float v) {
    float s = v <= 0.0031308 ? 12.92 * v : 1.055 * pow(v, 1.0 / 2.4) - 0.055;
    return floor(clamp(s, 0.0, 1.0) * 255.0 + 0.5);
}

// render.rs pixel
void main() {
    if (u_probe) {
        o_colour = vec4(btf_sample(u_probe_xy.x, u_probe_xy.y, u_probe_vd, u_probe_ld), 1.0);
        return;
    }
    float px = gl_FragCoord.x;
    float py = u_out.y - gl_FragCoord.y;   // top row first, as render.rs
    float x; float y; vec3 vd; vec3 ld;
    if (u_shape == 0) {
        x = px / u_out.x * u_tiles;
        y = (u_out.y - py) / u_out.x * u_tiles;
        vd = u_cam;
        ld = u_light;
    } else {
        float half_ = 0.5 * min(u_out.x, u_out.y);
        float sx = (px - 0.5 * u_out.x) / half_ * 1.05 / u_zoom;
        float sy = (0.5 * u_out.y - py) / half_ * 1.05 / u_zoom;
        float r2 = sx * sx + sy * sy;
        if (r2 >= 1.0) {
            o_colour = vec4(30.0 / 255.0, 30.0 / 255.0, 30.0 / 255.0, 1.0);   // render::BACKGROUND
            return;
        }
        float z = sqrt(1.0 - r2);
        vec3 n = sx * u_right + sy * u_up + z * u_cam;
        float lam = atan(n.y, n.x);
        float vth = acos(clamp(n.z, -1.0, 1.0));
        x = lam / (2.0 * 3.14159265358979) * u_tiles;
        y = (1.0 - vth / 3.14159265358979) * u_tiles * 0.5;
        vec3 tg = vec3(-sin(lam), cos(lam), 0.0);
        vec3 bt = cross(n, tg);
        vd = vec3(dot(u_cam, tg), dot(u_cam, bt), dot(u_cam, n));
        ld = vec3(dot(u_light, tg), dot(u_light, bt), dot(u_light, n));
    }
    vec3 col = ld.z > 0.0 ? btf_sample(x, y, vd, ld) : vec3(0.0);
    o_colour = vec4(to_srgb8(col.r) / 255.0, to_srgb8(col.g) / 255.0, to_srgb8(col.b) / 255.0, 1.0);
}
