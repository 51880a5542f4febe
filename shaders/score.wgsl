// score.wgsl - the paper's eq.(2) for many candidate templates in one dispatch.
//
//   eval = sum (p - m)^2 / sum (p^2 + m^2) = 1 - 2 sum(p m) / (sum p^2 + sum m^2)
//
// p is an arm's graded input image, m a graded template; both are 0 outside
// their bounding boxes, so sum(p m) only runs over the intersection of the two
// boxes (in working-image pixels). 0 = identical, 1 = no overlap; a candidate
// with sum p^2 + sum m^2 = 0 scores 1. NumPy reference:
// src/armpose_gpu/reference/score.py.
//
// Bindings (group 0):
//   0  uniform            params    : Params
//   1  texture_2d<u32>    inputs    : r8uint; arm a's graded crop at texel (org[a].x, org[a].y)
//   2  texture_2d_array<u32> atlas  : r8uint; the library's crops, shelf-packed in layers
//   3  read-only storage  table     : array<vec4<i32>>, 2 per entry:
//                                     main:    [atlas x, atlas y, layer, arm], [x0, y0, x1, y1]
//                                     windows: [x0, y0, arm, 0], unused
//   4  read-only storage  cand      : array<u32>, template index per candidate (main)
//   5  read-only storage  sum_m2    : array<f32>, per template (main)
//   6  storage            scores    : array<f32>, per candidate
//   7  read-only storage  windows   : array<u32>, graded windows (4 u8 per u32) of the
//                                     grade kernel, dims.y x dims.z each (windows entry point)
// Workgroup: 8 x 8 x 1, one workgroup per candidate; lanes stride the intersection.
// Dispatch:  (min(n, 65535), ceil(n / 65535), 1).

struct Params {
    ibox0: vec4<i32>,   // input bbox x0, y0, x1, y1 (exclusive) of arm 0 (left)
    ibox1: vec4<i32>,   // of arm 1 (right)
    org: vec4<i32>,     // texel origin of arm 0's crop (x, y) and arm 1's (z, w) in `inputs`
    sums: vec4<f32>,    // sum p^2 of arm 0, of arm 1, 0, 0
    dims: vec4<u32>,    // n candidates, window width, window height, window qwords
};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var inputs: texture_2d<u32>;
@group(0) @binding(2) var atlas: texture_2d_array<u32>;
@group(0) @binding(3) var<storage, read> table: array<vec4<i32>>;
@group(0) @binding(4) var<storage, read> cand: array<u32>;
@group(0) @binding(5) var<storage, read> sum_m2: array<f32>;
@group(0) @binding(6) var<storage, read_write> scores: array<f32>;
@group(0) @binding(7) var<storage, read> windows: array<u32>;

var<workgroup> partial: array<vec2<f32>, 64>;

fn input_box(arm: i32) -> vec4<i32> {
    if (arm == 0) {
        return params.ibox0;
    }
    return params.ibox1;
}

fn input_origin(arm: i32) -> vec2<i32> {
    if (arm == 0) {
        return params.org.xy;
    }
    return params.org.zw;
}

fn p_at(arm: i32, x: i32, y: i32) -> u32 {
    let b = input_box(arm);
    return textureLoad(inputs, input_origin(arm) + vec2<i32>(x - b.x, y - b.y), 0).r;
}

// the sums across the workgroup's 64 lanes of (cross, extra); lane 0 gets them
fn reduce(lane: u32, v: vec2<f32>) -> vec2<f32> {
    partial[lane] = v;
    workgroupBarrier();
    for (var s = 32u; s > 0u; s = s >> 1u) {
        if (lane < s) {
            partial[lane] = partial[lane] + partial[lane + s];
        }
        workgroupBarrier();
    }
    return partial[0];
}

fn eq2(cross: f32, sp2: f32, sm2: f32) -> f32 {
    let denom = sp2 + sm2;
    if (denom <= 0.0) {
        return 1.0;
    }
    return clamp(1.0 - 2.0 * cross / denom, 0.0, 1.0);
}

fn candidate_index(wid: vec3<u32>) -> u32 {
    return wid.y * 65535u + wid.x;
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let c = candidate_index(wid);
    let lane = lid.y * 8u + lid.x;
    let n = params.dims.x;
    let valid = c < n;
    var acc = 0u;
    var t = 0u;
    var arm = 0;
    if (valid) {
        t = cand[c];
        let a = table[2u * t];
        let tb = table[2u * t + 1u];
        arm = a.w;
        let ib = input_box(arm);
        let lo = max(ib.xy, tb.xy);
        let hi = min(ib.zw, tb.zw);
        for (var y = lo.y + i32(lid.y); y < hi.y; y = y + 8) {
            for (var x = lo.x + i32(lid.x); x < hi.x; x = x + 8) {
                let m = textureLoad(atlas, vec2<i32>(a.x + x - tb.x, a.y + y - tb.y), a.z, 0).r;
                acc = acc + p_at(arm, x, y) * m;
            }
        }
    }
    let total = reduce(lane, vec2<f32>(f32(acc), 0.0));
    if (valid && lane == 0u) {
        scores[c] = eq2(total.x, params.sums[arm], sum_m2[t]);
    }
}

// refinement: score freshly graded windows (still on the GPU) against the input;
// sum m^2 is taken over the whole window here
@compute @workgroup_size(8, 8, 1)
fn windows_main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let c = candidate_index(wid);
    let lane = lid.y * 8u + lid.x;
    let n = params.dims.x;
    let ww = i32(params.dims.y);
    let wh = i32(params.dims.z);
    let qw = params.dims.w;
    let valid = c < n;
    var cross = 0u;
    var m2 = 0u;
    var arm = 0;
    if (valid) {
        let info = table[2u * c];
        arm = info.z;
        let ib = input_box(arm);
        let base = c * u32(wh) * qw;
        for (var y = i32(lid.y); y < wh; y = y + 8) {
            for (var x = i32(lid.x); x < ww; x = x + 8) {
                let word = windows[base + u32(y) * qw + u32(x) / 4u];
                let m = (word >> (8u * (u32(x) % 4u))) & 255u;
                if (m != 0u) {
                    m2 = m2 + m * m;
                    let gx = info.x + x;
                    let gy = info.y + y;
                    if (gx >= ib.x && gx < ib.z && gy >= ib.y && gy < ib.w) {
                        cross = cross + p_at(arm, gx, gy) * m;
                    }
                }
            }
        }
    }
    let total = reduce(lane, vec2<f32>(f32(cross), f32(m2)));
    if (valid && lane == 0u) {
        scores[c] = eq2(total.x, params.sums[arm], total.y);
    }
}
