// grade.wgsl - graded "bone" image from a packed skeleton bitmask (paper 2.4: "expand 10 px with a gradient").
//
// For every pixel, d^2 = the squared Euclidean distance to the nearest
// skeleton pixel within R (rows y-R..y+R; per row the nearest set bit left
// and right of x is found with countLeadingZeros / countTrailingZeros), and
// the output is table[d^2] = round(255 (R + 1 - d) / (R + 1)), 0 beyond R.
// NumPy reference: src/armpose_gpu/reference/morphology.py::grade.
//
// Bindings (group 0):
//   0  uniform            params : Params (with the u8 value table)
//   1  read-only storage  src    : array<u32>   n windows of h * words bitmask words
//   2  storage            dst    : array<u32>   n windows of h * qwords u32, 4 u8 values each
//                                                (pixel x in byte x % 4 of word x / 4)
// Workgroup: 8 x 8 x 1; one invocation per 4 output pixels.
// Dispatch:  (ceil(qwords / 8), ceil(h / 8), n), qwords = ceil(width / 4).

struct Params {
    dims: vec4<u32>,          // words, h, n, radius R (1..31)
    extra: vec4<u32>,         // width, qwords, 0, 0
    table: array<vec4<u32>, 256>,  // u8 value of d^2 = i, packed 16 per vec4 (4 per u32)
};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;

fn value_of(d2: u32) -> u32 {
    let word = params.table[d2 / 16u][(d2 / 4u) % 4u];
    return (word >> (8u * (d2 % 4u))) & 255u;
}

// horizontal distance from bit b of word c (p, n: the words left and right of it)
// to the nearest set bit, or 255; R <= 31 keeps the search inside p, c, n
fn row_distance(p: u32, c: u32, n: u32, b: u32) -> u32 {
    var right = 255u;
    let rm = c >> b;
    if (rm != 0u) {
        right = countTrailingZeros(rm);
    } else if (n != 0u) {
        right = (32u - b) + countTrailingZeros(n);
    }
    var left = 255u;
    let lm = c << (31u - b);
    if (lm != 0u) {
        left = countLeadingZeros(lm);
    } else if (p != 0u) {
        left = (b + 1u) + countLeadingZeros(p);
    }
    return min(left, right);
}

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let words = params.dims.x;
    let h = params.dims.y;
    let r = params.dims.w;
    let width = params.extra.x;
    let qwords = params.extra.y;
    let q = gid.x;
    let y = gid.y;
    let win = gid.z;
    if (q >= qwords || y >= h || win >= params.dims.z) {
        return;
    }
    let base = win * h * words;
    var best = vec4<u32>(0xffffffffu);
    let y0 = max(i32(y) - i32(r), 0);
    let y1 = min(i32(y) + i32(r), i32(h) - 1);
    // the 4 pixels share one word: x = 4q .. 4q + 3 lie in word (4q) / 32
    let w = (q * 4u) / 32u;
    let b0 = (q * 4u) % 32u;
    for (var yy = y0; yy <= y1; yy = yy + 1) {
        let row = base + u32(yy) * words;
        let c = src[row + w];
        var p = 0u;
        if (w > 0u) {
            p = src[row + w - 1u];
        }
        var n = 0u;
        if (w + 1u < words) {
            n = src[row + w + 1u];
        }
        if ((p | c | n) == 0u) {
            continue;
        }
        let dy = u32(abs(yy - i32(y)));
        for (var k = 0u; k < 4u; k = k + 1u) {
            let dx = row_distance(p, c, n, b0 + k);
            if (dx <= r) {
                best[k] = min(best[k], dx * dx + dy * dy);
            }
        }
    }
    var packed = 0u;
    for (var k = 0u; k < 4u; k = k + 1u) {
        if (best[k] <= r * r && q * 4u + k < width) {
            packed = packed | (value_of(best[k]) << (8u * k));
        }
    }
    dst[(win * h + y) * qwords + q] = packed;
}
