// silhouette.wgsl - label images of posed bodies by ray casting (exact under perspective).
//
// Each pixel centre casts a ray from the camera centre through Minv * (x, y, 1);
// the nearest hit among the 7 capsules of the pose, the torso box and the head
// ellipsoid decides the label (pixels outside the image are background): 0 background, 1 left-arm skin, 2 right-arm skin,
// 3 face (head, neck), 4 shirt (torso and upper arm up to the sleeve length).
// NumPy reference: src/armpose_gpu/reference/silhouette.py (same formulas).
//
// Bindings (group 0):
//   0  uniform            params : Params
//   1  read-only storage  poses  : array<vec4<f32>>, POSE_VEC4 per pose:
//                          [2k]   = (a.xyz, radius)   of capsule k (k = 0..6)
//                          [2k+1] = (b.xyz, sleeve)
//                          [14]   = (x0, y0, 0, 0)    window offset in pixels
//                          [15]   = (label, 0, 0, 0)  the label entry point `mask` keeps
//                          [16+k] = (a'.xy, b'.xy)    projected ends of the wanted arm's capsule k (0..2)
//                          [19]   = (R'0, R'1, R'2, 0) radii (px) of 2D stadiums around a'b' that
//                                                      contain each capsule's image (host-made, conservative)
//   2  storage            out    : array<u32>, per pose win_h rows of
//                          words_per_row words (dims.z).
// Entry points:
//   main  4 labels of 8 bits per word: pixel x = 4 * word + k in bits 8k..8k+7;
//         one invocation per word (4 pixels), words_per_row = ceil(win_w / 4).
//   mask  a bitmask of the pixels whose label is poses[15].x (1 = left or 2 = right
//         arm): pixel x = 32 * word + k in bit k, words_per_row = ceil(win_w / 32).
//         Only the tiles (one word on 8 rows) listed after the poses run: the host lists
//         those that the wanted arm's 2D stadiums can reach, and clears the output
//         before, so unlisted tiles are 0. Tile t is poses[image.z + t] read as u32
//         (pose, word, row block, solids), image.w tiles in all; `solids` has bit c for
//         capsule c, SOLID_HEAD and SOLID_BOX for the solids whose image can reach the
//         tile (host-made, conservative), the only ones its pixels test. One invocation
//         per row of a tile; a 2D stadium test per pixel skips pixels the arm cannot reach.
// Workgroup: main 8 x 8 x 1; mask 8 x MASK_TILES x 1.
// Dispatch:  main (ceil(words_per_row / 8), ceil(win_h / 8), n_poses);
//            mask (x, y, 1) with x * y >= ceil(tiles / MASK_TILES), x <= 65535.

struct Params {
    minv0: vec4<f32>,   // rows of the inverse of C[:, :3]
    minv1: vec4<f32>,
    minv2: vec4<f32>,
    origin: vec4<f32>,  // camera centre (world metres)
    box_min: vec4<f32>, // torso box
    box_max: vec4<f32>,
    head_c: vec4<f32>,  // head ellipsoid centre
    head_r: vec4<f32>,  // head ellipsoid semi-axes
    dims: vec4<u32>,    // win_w, win_h, words_per_row, n_poses
    image: vec4<u32>,   // image width, height (pixels outside are background), mask: tile list start, tiles
};

const POSE_VEC4: u32 = 20u;
const N_CAPS: u32 = 7u;
const FAR: f32 = 3.0e38;
// the label ids (armpose_gpu.model.solids.Label; tests/gpu/test_wgsl_constants.py holds them equal)
const LABEL_BACKGROUND: u32 = 0u;
const LABEL_LEFT: u32 = 1u;
const LABEL_RIGHT: u32 = 2u;
const LABEL_FACE: u32 = 3u;
const LABEL_SHIRT: u32 = 4u;
// the mask entry point's tile bits for the head and the torso box (bits 0..6 are the capsules)
const SOLID_HEAD: u32 = 128u;
const SOLID_BOX: u32 = 256u;
const ALL_SOLIDS: u32 = 511u;
const MASK_TILES: u32 = 8u;  // tiles per workgroup of the mask entry point

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> poses: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> out: array<u32>;

fn capsule_t(ro: vec3<f32>, rd: vec3<f32>, pa: vec3<f32>, pb: vec3<f32>, r: f32) -> f32 {
    let ba = pb - pa;
    let oa = ro - pa;
    let baba = dot(ba, ba);
    let bard = dot(ba, rd);
    let baoa = dot(ba, oa);
    let rdoa = dot(rd, oa);
    let oaoa = dot(oa, oa);
    let a = baba - bard * bard;
    let b = baba * rdoa - baoa * bard;
    let c = baba * oaoa - baoa * baoa - r * r * baba;
    let h = b * b - a * c;
    if (h < 0.0) {
        return FAR;
    }
    let t = (-b - sqrt(h)) / a;
    let y = baoa + t * bard;
    if (y > 0.0 && y < baba && t > 0.0) {
        return t;
    }
    if (y > 0.0 && y < baba) {
        return FAR;
    }
    var oc = ro - pb;
    if (y <= 0.0) {
        oc = oa;
    }
    let b2 = dot(rd, oc);
    let c2 = dot(oc, oc) - r * r;
    let h2 = b2 * b2 - c2;
    if (h2 > 0.0) {
        let t2 = -b2 - sqrt(h2);
        if (t2 > 0.0) {
            return t2;
        }
    }
    return FAR;
}

fn box_t(ro: vec3<f32>, rd: vec3<f32>) -> f32 {
    let tiny = vec3<f32>(1e-12);
    let safe = select(rd, select(-tiny, tiny, rd >= vec3<f32>(0.0)), abs(rd) < tiny);
    let inv = 1.0 / safe;
    let t0 = (params.box_min.xyz - ro) * inv;
    let t1 = (params.box_max.xyz - ro) * inv;
    let lo = min(t0, t1);
    let hi = max(t0, t1);
    let tmin = max(max(lo.x, lo.y), lo.z);
    let tmax = min(min(hi.x, hi.y), hi.z);
    if (tmax >= max(tmin, 0.0) && tmin > 0.0) {
        return tmin;
    }
    return FAR;
}

fn head_t(ro: vec3<f32>, rd: vec3<f32>) -> f32 {
    let o = (ro - params.head_c.xyz) / params.head_r.xyz;
    let d = rd / params.head_r.xyz;
    let a = dot(d, d);
    let b = dot(d, o);
    let c = dot(o, o) - 1.0;
    let h = b * b - a * c;
    if (h < 0.0) {
        return FAR;
    }
    let t = (-b - sqrt(h)) / a;
    if (t > 0.0) {
        return t;
    }
    return FAR;
}

fn cap_label(k: u32) -> u32 {
    if (k == 0u) {
        return LABEL_FACE;
    }
    if (k <= 3u) {
        return LABEL_LEFT;
    }
    return LABEL_RIGHT;
}

// the label of pixel (px, py) of the pose at poses[base]: the nearest hit among the solids
// in `solids` (bit c capsule c, SOLID_HEAD, SOLID_BOX). A solid left out must be one whose
// image misses the pixel (the mask entry point's tiles say which), so the label is the same
// as with every solid tested.
fn label_at(base: u32, px: f32, py: f32, solids: u32) -> u32 {
    if (px < 0.0 || py < 0.0 || px >= f32(params.image.x) || py >= f32(params.image.y)) {
        return LABEL_BACKGROUND;
    }
    let ro = params.origin.xyz;
    let hom = vec3<f32>(px, py, 1.0);
    let dir = vec3<f32>(dot(params.minv0.xyz, hom), dot(params.minv1.xyz, hom), dot(params.minv2.xyz, hom));
    let rd = normalize(dir);
    var best = FAR;
    var label = LABEL_BACKGROUND;
    if ((solids & SOLID_BOX) != 0u) {
        best = box_t(ro, rd);
        if (best < FAR) {
            label = LABEL_SHIRT;
        }
    }
    if ((solids & SOLID_HEAD) != 0u) {
        let th = head_t(ro, rd);
        if (th < best) {
            best = th;
            label = LABEL_FACE;
        }
    }
    for (var c = 0u; c < N_CAPS; c = c + 1u) {
        if ((solids & (1u << c)) == 0u) {
            continue;
        }
        let a = poses[base + 2u * c];
        let b = poses[base + 2u * c + 1u];
        let t = capsule_t(ro, rd, a.xyz, b.xyz, a.w);
        if (t < best) {
            best = t;
            label = cap_label(c);
            // the sleeve: shirt closer to the shoulder than b.w along the axis
            let axis = normalize(b.xyz - a.xyz);
            if (dot(ro + t * rd - a.xyz, axis) < b.w) {
                label = LABEL_SHIRT;
            }
        }
    }
    return label;
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let win_w = params.dims.x;
    let win_h = params.dims.y;
    let words = params.dims.z;
    let word = gid.x;
    let row = gid.y;
    let pose = gid.z;
    if (word >= words || row >= win_h || pose >= params.dims.w) {
        return;
    }
    let base = pose * POSE_VEC4;
    let off = poses[base + 14u];
    let py = off.y + f32(row);
    var packed = 0u;
    for (var k = 0u; k < 4u; k = k + 1u) {
        let col = word * 4u + k;
        if (col >= win_w) {
            break;
        }
        packed = packed | (label_at(base, off.x + f32(col), py, ALL_SOLIDS) << (8u * k));
    }
    out[(pose * win_h + row) * words + word] = packed;
}

// is the pixel's label the wanted arm? Pixels outside the 2D stadiums of the arm's
// capsules in `solids` (host-made, conservative) cannot be, nor can rays that miss
// those capsules; only the rest run the full nearest-hit test.
fn is_label(base: u32, px: f32, py: f32, want: u32, solids: u32) -> bool {
    if (px < 0.0 || py < 0.0 || px >= f32(params.image.x) || py >= f32(params.image.y)) {
        return false;
    }
    let radii = poses[base + 19u];
    let first = 1u + 3u * (want - 1u);
    var inside = false;
    for (var k = 0u; k < 3u; k = k + 1u) {
        if ((solids & (1u << (first + k))) == 0u) {
            continue;
        }
        let seg = poses[base + 16u + k];
        let pa = vec2<f32>(px, py) - seg.xy;
        let ba = seg.zw - seg.xy;
        let t = clamp(dot(pa, ba) / max(dot(ba, ba), 1e-6), 0.0, 1.0);
        let d = pa - t * ba;
        if (dot(d, d) <= radii[k] * radii[k]) {
            inside = true;
        }
    }
    if (!inside) {
        return false;
    }
    let ro = params.origin.xyz;
    let hom = vec3<f32>(px, py, 1.0);
    let dir = vec3<f32>(dot(params.minv0.xyz, hom), dot(params.minv1.xyz, hom), dot(params.minv2.xyz, hom));
    let rd = normalize(dir);
    var arm = FAR;
    for (var c = first; c < first + 3u; c = c + 1u) {
        if ((solids & (1u << c)) == 0u) {
            continue;
        }
        let a = poses[base + 2u * c];
        let b = poses[base + 2u * c + 1u];
        arm = min(arm, capsule_t(ro, rd, a.xyz, b.xyz, a.w));
    }
    if (arm >= FAR) {
        return false;
    }
    return label_at(base, px, py, solids) == want;
}

// the columns x of row py (image pixels) that the 2D stadium of segment seg (a.xy, b.xy)
// with radius rad can reach: the segment clipped to the band |y - py| <= rad, widened by
// rad (and half a pixel for float32); x > y when it reaches none
fn row_span(seg: vec4<f32>, rad: f32, py: f32) -> vec2<f32> {
    let a = seg.xy;
    let b = seg.zw;
    let dy = b.y - a.y;
    var t0 = 0.0;
    var t1 = 1.0;
    if (abs(dy) < 1e-6) {
        if (abs(a.y - py) > rad + 0.5) {
            return vec2<f32>(1.0, 0.0);
        }
    } else {
        let ta = (py - rad - 0.5 - a.y) / dy;
        let tb = (py + rad + 0.5 - a.y) / dy;
        t0 = max(0.0, min(ta, tb));
        t1 = min(1.0, max(ta, tb));
        if (t0 > t1) {
            return vec2<f32>(1.0, 0.0);
        }
    }
    let x0 = a.x + t0 * (b.x - a.x);
    let x1 = a.x + t1 * (b.x - a.x);
    return vec2<f32>(min(x0, x1) - rad - 0.5, max(x0, x1) + rad + 0.5);
}

// Each invocation is one row of a listed tile and tests its 32 pixels in turn, building
// the row's word in a register: no workgroup memory, barriers or atomics (on lavapipe
// those cost more than the pixels of a sparse tile). A workgroup is MASK_TILES tiles of
// 8 rows; the 8 lanes of a tile read the same pose, the addresses of a SIMD group alike.
@compute @workgroup_size(8, 8, 1)  // (tile rows, MASK_TILES)
fn mask(
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let index = (wid.y * nwg.x + wid.x) * MASK_TILES + lid.y;
    if (index >= params.image.w) {
        return;
    }
    let tile = bitcast<vec4<u32>>(poses[params.image.z + index]);
    let win_w = params.dims.x;
    let win_h = params.dims.y;
    let pose = tile.x;
    let word = tile.y;
    let row = tile.z * 8u + lid.x;
    if (row >= win_h || pose >= params.dims.w || word >= params.dims.z) {
        return;
    }
    let base = pose * POSE_VEC4;
    let off = poses[base + 14u];
    let want = u32(poses[base + 15u].x);
    let py = off.y + f32(row);
    // only the row's pixels that one of the arm's stadiums can reach run the pixel test
    let radii = poses[base + 19u];
    let first = 1u + 3u * (want - 1u);
    var lo = 3.0e38;
    var hi = -3.0e38;
    for (var k = 0u; k < 3u; k = k + 1u) {
        if ((tile.w & (1u << (first + k))) != 0u) {
            let span = row_span(poses[base + 16u + k], radii[k], py);
            if (span.x <= span.y) {
                lo = min(lo, span.x);
                hi = max(hi, span.y);
            }
        }
    }
    let x0 = off.x + f32(word * 32u);  // the image column of the word's bit 0
    let k0 = u32(clamp(floor(lo - x0), 0.0, 32.0));
    let k1 = u32(clamp(ceil(hi - x0) + 1.0, 0.0, 32.0));  // exclusive
    var bits = 0u;
    for (var k = k0; k < k1; k = k + 1u) {
        let col = word * 32u + k;
        if (col >= win_w) {
            break;
        }
        if (is_label(base, off.x + f32(col), py, want, tile.w)) {
            bits = bits | (1u << k);
        }
    }
    out[(pose * win_h + row) * params.dims.z + word] = bits;
}
