// grade.wgsl - graded "bone" image from a packed skeleton bitmask (paper 2.4: "expand 10 px with a gradient").
//
// For every pixel, d^2 = the squared Euclidean distance to the nearest
// skeleton pixel within R, separably: per row the nearest set bit left and
// right of x (countLeadingZeros / countTrailingZeros), then the minimum of
// dx^2 + dy^2 over the rows y-R..y+R. The output is table[d^2] =
// round(255 (R + 1 - d) / (R + 1)), 0 beyond R.
// NumPy reference: src/armpose_gpu/reference/morphology.py::grade.
//
// Bindings (group 0):
//   0  uniform            params : Params (with the u8 value table)
//   1  read-only storage  src    : array<u32>   n windows of h * words bitmask words
//   2  storage            dst    : array<u32>   n windows of h * qwords u32, 4 u8 values each
//                                                (pixel x in byte x % 4 of word x / 4)
//   3  read-only storage  tiles  : array<vec4<u32>>  the tiles to run, (window, word, row block, 0);
//                                                extra.z of them. The host lists every tile, or (after
//                                                clearing dst) those that can hold a nonzero value
// Workgroup: 8 x 8 x 1 covers a tile, a strip of 32 pixels (one bitmask word) and 32 rows:
// first each row's horizontal distance (rows y - R .. y + 31 + R) goes to workgroup
// memory, then each invocation takes the vertical minimum for 16 rows of one column.
// Dispatch:  (x, y, 1) with x * y >= tiles, x <= 65535; qwords = ceil(width / 4).

struct Params {
    dims: vec4<u32>,          // words, h, n, radius R (1..31)
    extra: vec4<u32>,         // width, qwords, tiles, 0
    table: array<vec4<u32>, 256>,  // u8 value of d^2 = i, packed 16 per vec4 (4 per u32)
};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;
@group(0) @binding(3) var<storage, read> tiles: array<vec4<u32>>;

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

const TILE_H: u32 = 32u;           // output rows per workgroup
const MAX_ROWS: u32 = 94u;         // TILE_H + 2 * 31: rows of horizontal distances a tile needs

// horizontal distance to the nearest skeleton pixel of each (row, column) of the
// tile's 32-pixel strip, rows y_top - R .. y_top + TILE_H - 1 + R
var<workgroup> hd: array<u32, 3008>;  // MAX_ROWS * 32
var<workgroup> words3: array<vec3<u32>, 94>;  // per row: the words left of, at and right of the strip
var<workgroup> tile_any: atomic<u32>;  // does any skeleton pixel reach this tile?

@compute @workgroup_size(8, 8, 1)
fn main(
    @builtin(local_invocation_id) lid: vec3<u32>,
    @builtin(workgroup_id) wid: vec3<u32>,
    @builtin(num_workgroups) nwg: vec3<u32>,
) {
    let index = wid.y * nwg.x + wid.x;
    if (index >= params.extra.z) {
        return;
    }
    let tile = tiles[index];
    let words = params.dims.x;
    let h = params.dims.y;
    let r = params.dims.w;
    let width = params.extra.x;
    let qwords = params.extra.y;
    let w = tile.y;             // the strip: pixels 32 w .. 32 w + 31
    let y_top = tile.z * TILE_H;
    let win = tile.x;
    let base = win * h * words;
    let lane = lid.y * 8u + lid.x;
    // pass 1: horizontal distances (capped at 255) for every row the tile can reach
    let rows = TILE_H + 2u * r;
    if (lane == 0u) {
        atomicStore(&tile_any, 0u);
    }
    workgroupBarrier();
    // the skeleton words the tile needs, read once from the storage buffer (loads at
    // per-lane addresses are slow on lavapipe; each word is used by 32 lanes)
    for (var li = lane; li < rows; li = li + 64u) {
        let yy = i32(y_top) - i32(r) + i32(li);
        var v = vec3<u32>(0u);
        if (yy >= 0 && yy < i32(h)) {
            let row = base + u32(yy) * words;
            v.y = src[row + w];
            if (w > 0u) {
                v.x = src[row + w - 1u];
            }
            if (w + 1u < words) {
                v.z = src[row + w + 1u];
            }
        }
        words3[li] = v;
        if ((v.x | v.y | v.z) != 0u) {
            atomicOr(&tile_any, 1u);
        }
    }
    workgroupBarrier();
    let tile_has_bone = atomicLoad(&tile_any) != 0u;
    for (var i = lane; i < rows * 32u && tile_has_bone; i = i + 64u) {
        let v = words3[i / 32u];
        var dist = 255u;
        if ((v.x | v.y | v.z) != 0u) {
            dist = row_distance(v.x, v.y, v.z, i % 32u);
        }
        hd[i] = dist;
    }
    workgroupBarrier();
    // pass 2: d^2 = min over dy of hd^2 + dy^2. Each invocation takes one column and 16
    // consecutive rows, so a loaded hd serves up to 16 outputs (2r + 16 loads for 16 rows);
    // the values go back into hd (free after the barrier) and are packed 4 per u32 below.
    // 64 lanes x 16 rows measured 1.4x faster on the template build's batches (lavapipe) than
    // 256 lanes x 4 rows: fewer invocations to step through each barrier, fewer loads per output.
    // The 16 minima are scalars, not an array: a function-space array lives in memory on
    // lavapipe (one in silhouette.wgsl's nearest-hit test measured 1.3x slower)
    let col = lane % 32u;
    let yy0 = (lane / 32u) * 16u;
    var b0 = 0xffffffffu;
    var b1 = 0xffffffffu;
    var b2 = 0xffffffffu;
    var b3 = 0xffffffffu;
    var b4 = 0xffffffffu;
    var b5 = 0xffffffffu;
    var b6 = 0xffffffffu;
    var b7 = 0xffffffffu;
    var b8 = 0xffffffffu;
    var b9 = 0xffffffffu;
    var b10 = 0xffffffffu;
    var b11 = 0xffffffffu;
    var b12 = 0xffffffffu;
    var b13 = 0xffffffffu;
    var b14 = 0xffffffffu;
    var b15 = 0xffffffffu;
    let ri = i32(r);
    for (var k = 0u; k < 2u * r + 16u && tile_has_bone; k = k + 1u) {
        let dx = hd[(yy0 + k) * 32u + col];
        if (dx <= r) {
            let dx2 = dx * dx;
            let d = i32(k) - ri;
            if (abs(d) <= ri) { b0 = min(b0, dx2 + u32(d * d)); }
            let d1 = d - 1;
            if (abs(d1) <= ri) { b1 = min(b1, dx2 + u32(d1 * d1)); }
            let d2 = d - 2;
            if (abs(d2) <= ri) { b2 = min(b2, dx2 + u32(d2 * d2)); }
            let d3 = d - 3;
            if (abs(d3) <= ri) { b3 = min(b3, dx2 + u32(d3 * d3)); }
            let d4 = d - 4;
            if (abs(d4) <= ri) { b4 = min(b4, dx2 + u32(d4 * d4)); }
            let d5 = d - 5;
            if (abs(d5) <= ri) { b5 = min(b5, dx2 + u32(d5 * d5)); }
            let d6 = d - 6;
            if (abs(d6) <= ri) { b6 = min(b6, dx2 + u32(d6 * d6)); }
            let d7 = d - 7;
            if (abs(d7) <= ri) { b7 = min(b7, dx2 + u32(d7 * d7)); }
            let d8 = d - 8;
            if (abs(d8) <= ri) { b8 = min(b8, dx2 + u32(d8 * d8)); }
            let d9 = d - 9;
            if (abs(d9) <= ri) { b9 = min(b9, dx2 + u32(d9 * d9)); }
            let d10 = d - 10;
            if (abs(d10) <= ri) { b10 = min(b10, dx2 + u32(d10 * d10)); }
            let d11 = d - 11;
            if (abs(d11) <= ri) { b11 = min(b11, dx2 + u32(d11 * d11)); }
            let d12 = d - 12;
            if (abs(d12) <= ri) { b12 = min(b12, dx2 + u32(d12 * d12)); }
            let d13 = d - 13;
            if (abs(d13) <= ri) { b13 = min(b13, dx2 + u32(d13 * d13)); }
            let d14 = d - 14;
            if (abs(d14) <= ri) { b14 = min(b14, dx2 + u32(d14 * d14)); }
            let d15 = d - 15;
            if (abs(d15) <= ri) { b15 = min(b15, dx2 + u32(d15 * d15)); }
        }
    }
    workgroupBarrier();
    let inside = w * 32u + col < width;
    let rr = r * r;
    hd[(yy0 + 0u) * 32u + col] = select(0u, value_of(min(b0, 1023u)), inside && b0 <= rr);
    hd[(yy0 + 1u) * 32u + col] = select(0u, value_of(min(b1, 1023u)), inside && b1 <= rr);
    hd[(yy0 + 2u) * 32u + col] = select(0u, value_of(min(b2, 1023u)), inside && b2 <= rr);
    hd[(yy0 + 3u) * 32u + col] = select(0u, value_of(min(b3, 1023u)), inside && b3 <= rr);
    hd[(yy0 + 4u) * 32u + col] = select(0u, value_of(min(b4, 1023u)), inside && b4 <= rr);
    hd[(yy0 + 5u) * 32u + col] = select(0u, value_of(min(b5, 1023u)), inside && b5 <= rr);
    hd[(yy0 + 6u) * 32u + col] = select(0u, value_of(min(b6, 1023u)), inside && b6 <= rr);
    hd[(yy0 + 7u) * 32u + col] = select(0u, value_of(min(b7, 1023u)), inside && b7 <= rr);
    hd[(yy0 + 8u) * 32u + col] = select(0u, value_of(min(b8, 1023u)), inside && b8 <= rr);
    hd[(yy0 + 9u) * 32u + col] = select(0u, value_of(min(b9, 1023u)), inside && b9 <= rr);
    hd[(yy0 + 10u) * 32u + col] = select(0u, value_of(min(b10, 1023u)), inside && b10 <= rr);
    hd[(yy0 + 11u) * 32u + col] = select(0u, value_of(min(b11, 1023u)), inside && b11 <= rr);
    hd[(yy0 + 12u) * 32u + col] = select(0u, value_of(min(b12, 1023u)), inside && b12 <= rr);
    hd[(yy0 + 13u) * 32u + col] = select(0u, value_of(min(b13, 1023u)), inside && b13 <= rr);
    hd[(yy0 + 14u) * 32u + col] = select(0u, value_of(min(b14, 1023u)), inside && b14 <= rr);
    hd[(yy0 + 15u) * 32u + col] = select(0u, value_of(min(b15, 1023u)), inside && b15 <= rr);
    workgroupBarrier();
    let q = w * 8u + lid.x;     // output word: pixels 4 q .. 4 q + 3
    if (win >= params.dims.z || q >= qwords) {
        return;
    }
    for (var ly = lid.y; ly < TILE_H; ly = ly + 8u) {
        let y = y_top + ly;
        if (y < h) {
            let o = ly * 32u + lid.x * 4u;
            dst[(win * h + y) * qwords + q] = hd[o] | (hd[o + 1u] << 8u) | (hd[o + 2u] << 16u) | (hd[o + 3u] << 24u);
        }
    }
}
