// thin.wgsl - dilation by a disk, then Zhang-Suen thinning to convergence, of packed
// bitmasks, one workgroup per window.
//
// Paper 2.4: the region is expanded by r px and thinned to a one-pixel skeleton.
// The window (h rows of `words` u32, pixel x in bit x % 32 of word x / 32) is
// loaded into workgroup memory and dilated there by the digital disk
// dx^2 + dy^2 <= r^2 (pixels outside the window count as 0; r = 0 copies);
// then each thinning sub-iteration decides all 32 pixels of a word at once
// with bit-sliced logic (neighbour count B in 2..6, exactly one 0->1
// transition A, and the sub-iteration's two products), then deletes; the
// loop ends when an iteration deletes nothing (or after max_iterations; 0
// returns the dilated mask). Thinning only visits the box of nonzero words after the
// dilation (it only deletes), each invocation walking down part of one word column with
// the 3x3 neighbourhood of words in registers. NumPy references:
// src/armpose_gpu/reference/morphology.py::dilate and ::thin (identical decisions).
// Fusing the dilation here saves a dispatch, about 0.5 ms per frame on lavapipe.
//
// Bindings (group 0):
//   0  uniform            params : Params
//   1  read-only storage  src    : array<u32>   n windows of h * words
//   2  storage            dst    : array<u32>   same layout
// Workgroup: 32 x 1 x 1, one workgroup per window; words * h <= MAX_WORDS (on lavapipe 32
// lanes measured 1.2x faster than 64 on the template build's batches, and 64 1.35x faster
// than 256: fewer invocations to step through each barrier).
// Dispatch:  (1, 1, n).

struct Params {
    dims: vec4<u32>,   // words, h, n, max_iterations
    extra: vec4<u32>,  // width in pixels, dilation radius (0..31), 0, 0
};

// two arrays of 2000 words (16 000 bytes) keep workgroup memory under WebGPU's
// 16 KiB minimum with the small arrays below (16 292 bytes in all; deletions held in
// registers instead measured 1.7x slower on lavapipe)
const MAX_WORDS: u32 = 2000u;
const WG: u32 = 32u;

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;

var<workgroup> img: array<u32, MAX_WORDS>;
var<workgroup> del: array<u32, MAX_WORDS>;
var<workgroup> changed: atomic<u32>;
var<workgroup> flag: u32;
// the box of nonzero words after the dilation (thinning only deletes, so it holds throughout):
// row min, row max, word min, word max
var<workgroup> box: array<atomic<u32>, 4>;
var<workgroup> box_u: vec4<u32>;  // the same, read uniformly by every invocation
// bit w * h + y: word (y, w) of the input is nonzero (words * h <= MAX_WORDS bits); the
// dilation skips every word with no nonzero input word within r rows and one word of it
var<workgroup> nonzero: array<atomic<u32>, 63>;  // ceil(MAX_WORDS / 32)

// is any bit lo..hi (inclusive, hi - lo < 64) of `nonzero` set?
fn any_nonzero(lo: u32, hi: u32) -> bool {
    let first = lo / 32u;
    let last = hi / 32u;
    for (var q = first; q <= last; q = q + 1u) {
        var m = atomicLoad(&nonzero[q]);
        if (q == first) {
            m = m & (0xffffffffu << (lo % 32u));
        }
        if (q == last) {
            m = m & (0xffffffffu >> (31u - hi % 32u));
        }
        if (m != 0u) {
            return true;
        }
    }
    return false;
}

fn word_at(y: i32, w: i32, words: i32, h: i32) -> u32 {
    if (y < 0 || y >= h || w < 0 || w >= words) {
        return 0u;
    }
    return img[u32(y * words + w)];
}

// the three words of a row around word w, shifted so that bit k holds pixel x + dx
fn west(p: u32, c: u32) -> u32 { return (c << 1u) | (p >> 31u); }  // pixel x - 1
fn east(c: u32, n: u32) -> u32 { return (c >> 1u) | (n << 31u); }  // pixel x + 1

// the Zhang-Suen deletions of the 32 pixels of word p1, from its 3x3 neighbourhood of words
// (up / md / dn rows; p = the word west of it, n = east)
fn decide(up_p: u32, up_c: u32, up_n: u32, md_p: u32, p1: u32, md_n: u32, dn_p: u32, dn_c: u32, dn_n: u32, sub: u32) -> u32 {
    let p2 = up_c;                 // N
    let p3 = east(up_c, up_n);     // NE
    let p4 = east(p1, md_n);       // E
    let p5 = east(dn_c, dn_n);     // SE
    let p6 = dn_c;                 // S
    let p7 = west(dn_p, dn_c);     // SW
    let p8 = west(md_p, p1);       // W
    let p9 = west(up_p, up_c);     // NW
    // B = number of set neighbours, as 4 bit planes b3 b2 b1 b0
    let s1 = p2 ^ p3 ^ p4;
    let c1 = (p2 & p3) | (p4 & (p2 ^ p3));
    let s2 = p5 ^ p6 ^ p7;
    let c2 = (p5 & p6) | (p7 & (p5 ^ p6));
    let s3 = p8 ^ p9;
    let c3 = p8 & p9;
    let b0 = s1 ^ s2 ^ s3;
    let c4 = (s1 & s2) | (s3 & (s1 ^ s2));
    let t1 = c1 ^ c2 ^ c3;
    let d1 = (c1 & c2) | (c3 & (c1 ^ c2));
    let b1 = t1 ^ c4;
    let d2 = t1 & c4;
    let b2 = d1 ^ d2;
    let b3 = d1 & d2;
    let b_ok = (b1 | b2 | b3) & ~(b3 | (b2 & b1 & b0));   // 2 <= B <= 6
    // A = number of 0 -> 1 transitions in P2 P3 ... P9 P2: exactly one
    var one = 0u;
    var two = 0u;
    var t = ~p2 & p3; two = two | (one & t); one = one | t;
    t = ~p3 & p4; two = two | (one & t); one = one | t;
    t = ~p4 & p5; two = two | (one & t); one = one | t;
    t = ~p5 & p6; two = two | (one & t); one = one | t;
    t = ~p6 & p7; two = two | (one & t); one = one | t;
    t = ~p7 & p8; two = two | (one & t); one = one | t;
    t = ~p8 & p9; two = two | (one & t); one = one | t;
    t = ~p9 & p2; two = two | (one & t); one = one | t;
    let a_ok = one & ~two;
    var c_ok: u32;
    if (sub == 0u) {
        c_ok = ~(p2 & p4 & p6) & ~(p4 & p6 & p8);
    } else {
        c_ok = ~(p2 & p4 & p8) & ~(p2 & p6 & p8);
    }
    return p1 & b_ok & a_ok & c_ok;
}

@compute @workgroup_size(32, 1, 1)
fn main(@builtin(local_invocation_index) lid: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let words = params.dims.x;
    let h = params.dims.y;
    let total = words * h;
    let base = wid.z * total;
    // the input goes to `del` (scratch), its dilation to `img`
    if (lid == 0u) {
        atomicStore(&box[0], 0xffffffffu);
        atomicStore(&box[1], 0u);
        atomicStore(&box[2], 0xffffffffu);
        atomicStore(&box[3], 0u);
    }
    for (var i = lid; i < 63u; i = i + WG) {
        atomicStore(&nonzero[i], 0u);
    }
    workgroupBarrier();
    for (var i = lid; i < total; i = i + WG) {
        let v = src[base + i];
        del[i] = v;
        if (v != 0u) {
            let bit = (i % words) * h + i / words;
            atomicOr(&nonzero[bit / 32u], 1u << (bit % 32u));
        }
    }
    workgroupBarrier();
    var y_lo = 0xffffffffu;
    var y_hi = 0u;
    var w_lo = 0xffffffffu;
    var w_hi = 0u;
    let r = i32(params.extra.y);
    let width = params.extra.x;
    for (var i = lid; i < total; i = i + WG) {
        let y = i32(i / words);
        let w = i32(i % words);
        var acc = 0u;
        // rows y - r .. y + r of word columns w - 1 .. w + 1: the only input the disk can reach
        let lo = u32(max(y - r, 0));
        let hi = u32(min(y + r, i32(h) - 1));
        var near = any_nonzero(u32(w) * h + lo, u32(w) * h + hi);
        if (w > 0) {
            near = near || any_nonzero(u32(w - 1) * h + lo, u32(w - 1) * h + hi);
        }
        if (u32(w) + 1u < words) {
            near = near || any_nonzero(u32(w + 1) * h + lo, u32(w + 1) * h + hi);
        }
        for (var dy = -r; dy <= r && near; dy = dy + 1) {
            let yy = y + dy;
            if (yy < 0 || yy >= i32(h)) {
                continue;
            }
            let row = u32(yy) * words;
            let c = del[row + u32(w)];
            var p = 0u;
            if (w > 0) {
                p = del[row + u32(w) - 1u];
            }
            var n = 0u;
            if (u32(w) + 1u < words) {
                n = del[row + u32(w) + 1u];
            }
            // half-width of the disk on this row: the largest k with k^2 + dy^2 <= r^2
            var k = 0;
            loop {
                if ((k + 1) * (k + 1) + dy * dy > r * r) {
                    break;
                }
                k = k + 1;
            }
            var line = c;
            for (var s = 1u; s <= u32(k); s = s + 1u) {
                line = line | (c << s) | (p >> (32u - s)) | (c >> s) | (n << (32u - s));
            }
            acc = acc | line;
        }
        let first = u32(w) * 32u;
        if (first + 32u > width) {
            acc = acc & ((1u << (width - first)) - 1u);  // bits past the width stay 0
        }
        img[i] = acc;
        if (acc != 0u) {
            y_lo = min(y_lo, u32(y));
            y_hi = max(y_hi, u32(y));
            w_lo = min(w_lo, u32(w));
            w_hi = max(w_hi, u32(w));
        }
    }
    if (y_lo != 0xffffffffu) {
        atomicMin(&box[0], y_lo);
        atomicMax(&box[1], y_hi);
        atomicMin(&box[2], w_lo);
        atomicMax(&box[3], w_hi);
    }
    workgroupBarrier();
    // thin only inside the box (the window's margin for the grade is empty here):
    // 1.5-2x less work on the arm windows
    if (lid == 0u) {
        box_u = vec4<u32>(atomicLoad(&box[0]), atomicLoad(&box[1]), atomicLoad(&box[2]), atomicLoad(&box[3]));
    }
    let b = workgroupUniformLoad(&box_u);
    let by0 = b.x;
    let bw0 = b.z;
    var bh = 0u;
    var bw = 1u;
    if (by0 != 0xffffffffu) {
        bh = b.y - by0 + 1u;
        bw = b.w - bw0 + 1u;
    }
    let btotal = bh * bw;
    let nchunks = max(1u, WG / bw);                      // row chunks per word column
    let rows_per_chunk = (bh + nchunks - 1u) / nchunks;
    let iw = i32(words);
    let ih = i32(h);
    for (var iter = 0u; iter < params.dims.w && btotal > 0u; iter = iter + 1u) {
        if (lid == 0u) {
            atomicStore(&changed, 0u);
        }
        for (var sub = 0u; sub < 2u; sub = sub + 1u) {
            workgroupBarrier();
            // decide every pixel from the image as it is, then apply all deletions
            var any = 0u;
            // each invocation walks down part of one word column of the box, keeping the
            // 3x3 neighbourhood in registers: 3 workgroup-memory loads per word instead of 9
            for (var task = lid; task < bw * nchunks; task = task + WG) {
                let wc = task % bw;
                let r0 = (task / bw) * rows_per_chunk;
                let r1 = min(r0 + rows_per_chunk, bh);
                let w = i32(bw0 + wc);
                var y = i32(by0 + r0);
                var up_p = word_at(y - 1, w - 1, iw, ih);
                var up_c = word_at(y - 1, w, iw, ih);
                var up_n = word_at(y - 1, w + 1, iw, ih);
                var md_p = word_at(y, w - 1, iw, ih);
                var md_c = word_at(y, w, iw, ih);
                var md_n = word_at(y, w + 1, iw, ih);
                for (var rr = r0; rr < r1; rr = rr + 1u) {
                    let dn_p = word_at(y + 1, w - 1, iw, ih);
                    let dn_c = word_at(y + 1, w, iw, ih);
                    let dn_n = word_at(y + 1, w + 1, iw, ih);
                    var d = 0u;
                    if (md_c != 0u) {
                        d = decide(up_p, up_c, up_n, md_p, md_c, md_n, dn_p, dn_c, dn_n, sub);
                    }
                    del[rr * bw + wc] = d;
                    any = any | d;
                    up_p = md_p;
                    up_c = md_c;
                    up_n = md_n;
                    md_p = dn_p;
                    md_c = dn_c;
                    md_n = dn_n;
                    y = y + 1;
                }
            }
            if (any != 0u) {
                atomicOr(&changed, 1u);
            }
            workgroupBarrier();
            for (var j = lid; j < btotal; j = j + WG) {
                let i = (by0 + j / bw) * words + bw0 + j % bw;
                img[i] = img[i] & ~del[j];
            }
        }
        workgroupBarrier();
        if (lid == 0u) {
            flag = atomicLoad(&changed);
        }
        // all invocations see the same flag, so the loop (and its barriers) stays uniform
        let again = workgroupUniformLoad(&flag);
        if (again == 0u) {
            break;
        }
    }
    workgroupBarrier();
    for (var i = lid; i < total; i = i + WG) {
        dst[base + i] = img[i];
    }
}
