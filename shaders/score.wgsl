// score.wgsl - the paper's eq.(2) for many candidates in one dispatch.
//
//   eval = sum (p - m)^2 / sum (p^2 + m^2) = 1 - 2 sum(p m) / (sum p^2 + sum m^2)
//
// p is an arm's graded input image, m a graded model image; both are 0 outside
// their bounding boxes, so sum(p m) only runs over the intersection of the two
// boxes (in working-image pixels). 0 = identical, 1 = no overlap; a candidate
// with sum p^2 + sum m^2 = 0 scores 1. Three entry points, by where m comes from:
//   main          library templates in the atlas (the template search);
//                 NumPy reference src/armpose_gpu/reference/score.py
//   windows_main  graded windows the grade kernel just wrote (silhouette refinement)
//   bones_main    bones drawn here from 3 segments per pose (the default refinement);
//                 NumPy reference src/armpose_gpu/reference/bone.py
//   pairs_main    both arms' bones together, 6 segments per pose, against a region they share
//                 (the same reference)
//
// Bindings (group 0):
//   0  uniform            params    : Params
//   1  texture_2d<u32>    inputs    : r8uint; arm a's graded crop at texel (org[a].x, org[a].y)
//   2  texture_2d_array<u32> atlas  : rgba32uint; the library's crops, shelf-packed in layers at x
//                                     multiples of 16 pixels (texel u, channel c, byte k: pixel
//                                     16 u + 4 c + k)
//   3  read-only storage  table     : array<vec4<i32>>, per entry:
//                                     main:    [atlas x, atlas y, layer, arm], [x0, y0, x1, y1]
//                                     windows: [x0, y0, arm, 0], unused
//                                     bones:   [box], [arm, R, 0, 0], 3 x [segment ends, f32 bits]
//                                     pairs:   [box], [arm, R, 0, 0], 6 x [segment ends, f32 bits]
//   4  read-only storage  cand      : array<u32>, template index per candidate (main)
//   5  read-only storage  sum_m2    : array<f32>, per template (main)
//   6  storage            scores    : array<f32>, per candidate
//   7  read-only storage  windows   : array<u32>, graded windows (4 u8 per u32) of the
//                                     grade kernel, dims.y x dims.z each (windows entry point)
//   8  texture_2d<u32>    inputs4   : rgba8uint; per arm 4 copies of its crop side by side, copy s
//                                     from texel column org4[arm][s] (rows as in `inputs`), its
//                                     texel u holding crop columns 4 u - s .. 4 u - s + 3 (0 outside)
//   9  texture_2d<u32>    inputs16  : rgba32uint; the same with 16 pixels a texel, 16 copies: copy s
//                                     from texel column org16[arm][s], its texel u holding crop
//                                     columns 16 u - s .. 16 u - s + 15 (channel c, byte k: 16 u - s
//                                     + 4 c + k)
//  10  read-only storage  gate      : array<vec4<f32>>, GATE_STRIDE per arm (refine_loop.wgsl's Arm state),
//                                     entry GATE_AT of arm a holding (its start's score, its gate): main
//                                     skips a candidate of arm a (scores it SKIPPED) when score <= gate, so
//                                     that a search recorded after the refinement loop in one submit does no
//                                     work for an arm the loop's first iteration tracked (gate -1: never)
// Workgroup: 8 x 8 x 1, one workgroup per candidate (main: MAIN_PER_GROUP candidates, MAIN_LANES
// lanes each; bones_main: BONES_PER_GROUP poses, BONES_LANES lanes each); lanes stride the intersection
// (bones_main, pairs_main: one row of the pose's box per lane, 4 columns at a time: one texel of
// inputs4 each).
// Dispatch:  (min(g, 65535), ceil(g / 65535), 1) for g workgroups (main: g = ceil(n / MAIN_PER_GROUP),
// bones_main: ceil(n / BONES_PER_GROUP), else n).

struct Params {
    ibox0: vec4<i32>,   // input bbox x0, y0, x1, y1 (exclusive) of arm 0 (left)
    ibox1: vec4<i32>,   // of arm 1 (right)
    org: vec4<i32>,     // texel origin of arm 0's crop (x, y) and arm 1's (z, w) in `inputs`
    sums: vec4<f32>,    // sum p^2 of arm 0, of arm 1, 0, 0
    dims: vec4<u32>,    // n candidates, window width, window height, window qwords
    org4: array<vec4<i32>, 2>,  // per arm, the texel column in `inputs4` of its copy shifted by s = 0..3
    org16: array<vec4<i32>, 8>, // arm a's copy shifted by s = 0..15 in `inputs16`: org16[4 a + s / 4][s % 4]
};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var inputs: texture_2d<u32>;
@group(0) @binding(2) var atlas: texture_2d_array<u32>;
@group(0) @binding(3) var<storage, read> table: array<vec4<i32>>;
@group(0) @binding(4) var<storage, read> cand: array<u32>;
@group(0) @binding(5) var<storage, read> sum_m2: array<f32>;
@group(0) @binding(6) var<storage, read_write> scores: array<f32>;
@group(0) @binding(7) var<storage, read> windows: array<u32>;
@group(0) @binding(8) var inputs4: texture_2d<u32>;
@group(0) @binding(9) var inputs16: texture_2d<u32>;
@group(0) @binding(10) var<storage, read> gate: array<vec4<f32>>;

const GATE_STRIDE: u32 = 5u;  // vec4s per arm of the gate (refine_loop.wgsl's Arm: q, e, flags, start, views)
const GATE_AT: u32 = 3u;      // the one holding (the start's score, the gate)
const SKIPPED: f32 = 2.0;     // the score of a candidate the gate skipped (eq.(2) is at most 1)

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

// the products of 16 template pixels with 16 input pixels, summed (4 bytes a channel)
fn dot16(m: vec4<u32>, p: vec4<u32>) -> u32 {
    return dot4U8Packed(m.x, p.x) + dot4U8Packed(m.y, p.y) + dot4U8Packed(m.z, p.z) + dot4U8Packed(m.w, p.w);
}

// candidates per workgroup of `main`, 64 / MAIN_PER_GROUP lanes each: on lavapipe one workgroup a
// candidate left most lanes idle on the small intersections (measured 2x slower than 16 a group)
const MAIN_PER_GROUP: u32 = 16u;
const MAIN_LANES: u32 = 4u;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let lane = lid.y * 8u + lid.x;
    let sub = lane % MAIN_LANES;  // this lane's place among its candidate's lanes
    let c = candidate_index(wid) * MAIN_PER_GROUP + lane / MAIN_LANES;
    let n = params.dims.x;
    let valid = c < n;
    var acc = 0u;
    var t = 0u;
    var arm = 0;
    var skip = false;
    if (valid) {
        t = cand[c];
        arm = table[2u * t].w;
        let g = gate[GATE_STRIDE * u32(arm) + GATE_AT];
        skip = g.x <= g.y;
    }
    if (valid && !skip) {
        let a = table[2u * t];
        let tb = table[2u * t + 1u];
        let ib = input_box(arm);
        let lo = max(ib.xy, tb.xy);
        let hi = min(ib.zw, tb.zw);
        // 16 template pixels per texel: groups g of template columns 16 g .. 16 g + 15 over the
        // intersection; pixels of a group outside it are 0 on one side (the template's
        // padding, or the input copy's zeros), so whole groups can be summed
        let g0 = (lo.x - tb.x) / 16;
        let ng = (hi.x - tb.x + 15) / 16 - g0;
        let nr = hi.y - lo.y;
        let col0 = tb.x - ib.x;                    // input column of template column 0
        let s = (16 - (col0 % 16 + 16) % 16) % 16;  // the copy whose texels start where groups do
        let copy_x = params.org16[4 * arm + s / 4][s % 4] + (col0 + s) / 16 + g0;
        let ax = a.x / 16 + g0;
        let ay = a.y + lo.y - tb.y;
        let iy = input_origin(arm).y + lo.y - ib.y;
        if (ng > 0 && nr > 0) {
            // the candidate's lanes walk the intersection's (row, group) cells in row order
            let cells = nr * ng;
            let step = i32(MAIN_LANES);
            let dr = step / ng;
            let dg = step % ng;
            var r = i32(sub) / ng;
            var g = i32(sub) % ng;
            for (var k = i32(sub); k < cells; k = k + step) {
                let m16 = textureLoad(atlas, vec2<i32>(ax + g, ay + r), a.z, 0);
                let p16 = textureLoad(inputs16, vec2<i32>(copy_x + g, iy + r), 0);
                acc = acc + dot16(m16, p16);
                g = g + dg;
                r = r + dr;
                if (g >= ng) {
                    g = g - ng;
                    r = r + 1;
                }
            }
        }
    }
    partial[lane] = vec2<f32>(f32(acc), 0.0);
    workgroupBarrier();
    if (valid && sub == 0u) {
        var total = 0.0;
        for (var k = 0u; k < MAIN_LANES; k = k + 1u) {
            total = total + partial[lane + k].x;
        }
        scores[c] = select(eq2(total, params.sums[arm], sum_m2[t]), SKIPPED, skip);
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

// refinement with drawn bones (src/armpose_gpu/matching/bone.py): the model image of a pose is
// graded from its bone, 3 segments (the links' visible stretches), instead of a thinned
// render; sum m^2 is taken over the pose's box. table, 5 per candidate: [x0, y0, x1, y1]
// (the box, clipped to the image), [arm, R, 0, 0], and per segment its ends' pixels as
// f32 bits [start, end] (a hidden segment lies far outside, at (-1e6, -1e6)).
// m = 255 (R + 1 - d) / (R + 1) within d <= R of the polyline (the chain's fall-off, not
// rounded). NumPy reference: src/armpose_gpu/reference/bone.py.
fn segment_d2(p: vec2<f32>, a: vec2<f32>, d: vec2<f32>, inv_len2: f32) -> f32 {
    let e = p - a;
    let t = clamp(dot(e, d) * inv_len2, 0.0, 1.0);
    let v = e - t * d;
    return dot(v, v);
}

// the columns (lo, hi) of row y within r of segment a + t d (t in 0..1), with a pixel to
// spare; (1e9, -1e9) if none: the segment's points within r rows of y, widened by r
fn band(a: vec2<f32>, d: vec2<f32>, y: f32, r: f32) -> vec2<f32> {
    var t0 = 0.0;
    var t1 = 1.0;
    if (abs(d.y) > 1e-6) {
        let u = (y - r - a.y) / d.y;
        let v = (y + r - a.y) / d.y;
        t0 = max(min(u, v), 0.0);
        t1 = min(max(u, v), 1.0);
    } else if (abs(y - a.y) > r) {
        return vec2<f32>(1e9, -1e9);
    }
    if (t0 > t1) {
        return vec2<f32>(1e9, -1e9);
    }
    let xa = a.x + t0 * d.x;
    let xb = a.x + t1 * d.x;
    return vec2<f32>(min(xa, xb) - r - 1.0, max(xa, xb) + r + 1.0);
}

// the input's 4 pixels of columns x .. x + 3 of row y (0 outside arm `arm`'s box): one texel of
// the copy of `inputs4` whose texels start at column x
fn p4_at(arm: i32, ib: vec4<i32>, x: i32, y: i32) -> vec4<f32> {
    let cx = x - ib.x;
    if (y < ib.y || y >= ib.w || cx <= -4 || cx >= ib.z - ib.x) {
        return vec4<f32>(0.0);
    }
    let s = (4 - (cx % 4 + 4) % 4) % 4;
    let iy = input_origin(arm).y + y - ib.y;
    return vec4<f32>(textureLoad(inputs4, vec2<i32>(params.org4[arm][s] + (cx + s) / 4, iy), 0));
}

// squared distances of the 4 pixels (x .. x + 3, y) to segment a + t d (t in 0..1)
fn segment_d2_4(x: vec4<f32>, y: f32, a: vec2<f32>, d: vec2<f32>, inv_len2: f32) -> vec4<f32> {
    let ex = x - a.x;
    let ey = y - a.y;
    let t = clamp((ex * d.x + ey * d.y) * inv_len2, vec4<f32>(0.0), vec4<f32>(1.0));
    let vx = ex - t * d.x;
    let vy = ey - t * d.y;
    return vx * vx + vy * vy;
}

// the columns x .. x + 3 as floats
fn columns4(x: i32) -> vec4<f32> {
    return f32(x) + vec4<f32>(0.0, 1.0, 2.0, 3.0);
}

// poses per workgroup of `bones_main`, 64 / BONES_PER_GROUP lanes (rows) each: 1.2-1.3x faster on
// lavapipe than one pose a workgroup, whose lanes outnumbered the rows of most boxes
const BONES_PER_GROUP: u32 = 4u;
const BONES_LANES: u32 = 16u;

@compute @workgroup_size(8, 8, 1)
fn bones_main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let lane = lid.y * 8u + lid.x;
    let sub = lane % BONES_LANES;  // this lane's place among its pose's lanes
    let c = candidate_index(wid) * BONES_PER_GROUP + lane / BONES_LANES;
    let valid = c < params.dims.x;
    var cross = 0.0;
    var m2 = 0.0;
    var arm = 0;
    if (valid) {
        let box = table[5u * c];
        let info = table[5u * c + 1u];
        arm = info.x;
        let r = f32(info.y);
        let s0 = bitcast<vec4<f32>>(table[5u * c + 2u]);
        let s1 = bitcast<vec4<f32>>(table[5u * c + 3u]);
        let s2 = bitcast<vec4<f32>>(table[5u * c + 4u]);
        let a0 = s0.xy;
        let a1 = s1.xy;
        let a2 = s2.xy;
        let d0 = s0.zw - a0;
        let d1 = s1.zw - a1;
        let d2 = s2.zw - a2;
        let i0 = 1.0 / max(dot(d0, d0), 1e-12);
        let i1 = 1.0 / max(dot(d1, d1), 1e-12);
        let i2 = 1.0 / max(dot(d2, d2), 1e-12);
        let rr = r * r;
        let scale = 255.0 / (r + 1.0);
        let ib = input_box(arm);
        // one row per invocation; in it only the columns that a segment's band can reach, 4 at a time
        for (var y = box.y + i32(sub); y < box.w; y = y + i32(BONES_LANES)) {
            let fy = f32(y);
            let c0 = band(a0, d0, fy, r);
            let c1 = band(a1, d1, fy, r);
            let c2 = band(a2, d2, fy, r);
            let x_lo = max(box.x, i32(floor(min(c0.x, min(c1.x, c2.x)))));
            let x_hi = min(box.z - 1, i32(ceil(max(c0.y, max(c1.y, c2.y)))));
            for (var x = x_lo; x <= x_hi; x = x + 4) {
                let px = columns4(x);
                let dd = min(segment_d2_4(px, fy, a0, d0, i0), min(segment_d2_4(px, fy, a1, d1, i1), segment_d2_4(px, fy, a2, d2, i2)));
                let inside = (dd <= vec4<f32>(rr)) & (px < vec4<f32>(f32(box.z)));
                let m = select(vec4<f32>(0.0), (r + 1.0 - sqrt(dd)) * scale, inside);
                m2 = m2 + dot(m, m);
                cross = cross + dot(p4_at(arm, ib, x, y), m);
            }
        }
    }
    partial[lane] = vec2<f32>(cross, m2);
    workgroupBarrier();
    if (valid && sub == 0u) {
        var total = vec2<f32>(0.0);
        for (var k = 0u; k < BONES_LANES; k = k + 1u) {
            total = total + partial[lane + k];
        }
        scores[c] = eq2(total.x, params.sums[arm], total.y);
    }
}

// both arms together (a region they share: hands together, arms crossed): the model image is the
// union of the two arms' bones, 6 segments (left arm's 3 links, then the right's), graded as one
// (m from the nearest of the 6), scored against input `arm` (the shared region's graded crop).
// table, 8 per candidate: [x0, y0, x1, y1] (the union's box), [arm, R, 0, 0], 6 segments as in
// bones_main. Per row, the columns of each arm's bands, their overlap taken once.
// NumPy reference: src/armpose_gpu/reference/bone.py (score_bone on the 6 segments).
const PAIR_SEGMENTS: u32 = 6u;
const PAIR_STRIDE: u32 = 8u;

@compute @workgroup_size(8, 8, 1)
fn pairs_main(@builtin(local_invocation_id) lid: vec3<u32>, @builtin(workgroup_id) wid: vec3<u32>) {
    let c = candidate_index(wid);
    let lane = lid.y * 8u + lid.x;
    let valid = c < params.dims.x;
    var cross = 0.0;
    var m2 = 0.0;
    var arm = 0;
    if (valid) {
        let base = PAIR_STRIDE * c;
        let box = table[base];
        let info = table[base + 1u];
        arm = info.x;
        let r = f32(info.y);
        var a: array<vec2<f32>, 6>;
        var d: array<vec2<f32>, 6>;
        var inv: array<f32, 6>;
        for (var k = 0u; k < PAIR_SEGMENTS; k = k + 1u) {
            let s = bitcast<vec4<f32>>(table[base + 2u + k]);
            a[k] = s.xy;
            d[k] = s.zw - s.xy;
            inv[k] = 1.0 / max(dot(d[k], d[k]), 1e-12);
        }
        let rr = r * r;
        let scale = 255.0 / (r + 1.0);
        let ib = input_box(arm);
        for (var y = box.y + i32(lane); y < box.w; y = y + 64) {
            let fy = f32(y);
            // each arm's columns in this row: [lo.x, hi.x] for the left arm, [lo.y, hi.y] for the right
            var lo = vec2<f32>(1e9, 1e9);
            var hi = vec2<f32>(-1e9, -1e9);
            for (var k = 0u; k < PAIR_SEGMENTS; k = k + 1u) {
                let b = band(a[k], d[k], fy, r);
                if (k < 3u) {
                    lo.x = min(lo.x, b.x);
                    hi.x = max(hi.x, b.y);
                } else {
                    lo.y = min(lo.y, b.x);
                    hi.y = max(hi.y, b.y);
                }
            }
            let x0 = max(box.x, i32(floor(lo.x)));
            let x1 = min(box.z - 1, i32(ceil(hi.x)));
            let x2 = max(box.x, i32(floor(lo.y)));
            let x3 = min(box.z - 1, i32(ceil(hi.y)));
            // each arm's columns 4 at a time; the second arm's skip the first's, counted once
            for (var pass_ = 0; pass_ < 2; pass_ = pass_ + 1) {
                var xa = x0;
                var xb = x1;
                if (pass_ == 1) {
                    xa = x2;
                    xb = x3;
                }
                for (var x = xa; x <= xb; x = x + 4) {
                    let px = columns4(x);
                    var dd = vec4<f32>(1e30);
                    for (var k = 0u; k < PAIR_SEGMENTS; k = k + 1u) {
                        dd = min(dd, segment_d2_4(px, fy, a[k], d[k], inv[k]));
                    }
                    var inside = (dd <= vec4<f32>(rr)) & (px <= vec4<f32>(f32(xb)));
                    if (pass_ == 1) {
                        inside = inside & ((px < vec4<f32>(f32(x0))) | (px > vec4<f32>(f32(x1))));
                    }
                    let m = select(vec4<f32>(0.0), (r + 1.0 - sqrt(dd)) * scale, inside);
                    m2 = m2 + dot(m, m);
                    cross = cross + dot(p4_at(arm, ib, x, y), m);
                }
            }
        }
    }
    let total = reduce(lane, vec2<f32>(cross, m2));
    if (valid && lane == 0u) {
        scores[c] = eq2(total.x, params.sums[arm], total.y);
    }
}
