// dilate.wgsl - binary dilation of packed bitmasks by a digital disk (paper 2.4: "expand 5 px").
//
// A window is h rows of `words` u32; pixel x is bit x % 32 of word x / 32.
// Output pixel is set if any input pixel within the disk dx^2 + dy^2 <= r^2
// is set; pixels outside the window count as 0. NumPy reference:
// src/armpose_gpu/reference/morphology.py::dilate.
//
// Bindings (group 0):
//   0  uniform            params : Params
//   1  read-only storage  src    : array<u32>   n windows of h * words
//   2  storage            dst    : array<u32>   same layout
// Workgroup: 8 x 8 x 1; one invocation per output word (32 pixels).
// Dispatch:  (ceil(words / 8), ceil(h / 8), n).

struct Params {
    dims: vec4<u32>,   // words, h, n, radius (0..31)
    extra: vec4<u32>,  // width in pixels, 0, 0, 0
};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<u32>;
@group(0) @binding(2) var<storage, read_write> dst: array<u32>;

@compute @workgroup_size(8, 8, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let words = params.dims.x;
    let h = params.dims.y;
    let r = i32(params.dims.w);
    let w = gid.x;
    let y = gid.y;
    let win = gid.z;
    if (w >= words || y >= h || win >= params.dims.z) {
        return;
    }
    let base = win * h * words;
    var acc = 0u;
    for (var dy = -r; dy <= r; dy = dy + 1) {
        let yy = i32(y) + dy;
        if (yy < 0 || yy >= i32(h)) {
            continue;
        }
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
    // clear the bits past the window's width
    let width = params.extra.x;
    let first = w * 32u;
    if (first + 32u > width) {
        let keep = width - first;
        acc = acc & ((1u << keep) - 1u);
    }
    dst[base + y * words + w] = acc;
}
