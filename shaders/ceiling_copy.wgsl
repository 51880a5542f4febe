// ceiling_copy.wgsl - memory-bandwidth microkernel: copy a storage buffer (vec4 per invocation).
//
// Bytes moved per dispatch: 2 * 16 * n (one load and one store per vec4).
// NumPy reference: the identity (src/armpose_gpu/reference/ceiling.py::copy_result).
//
// Bindings (group 0):
//   0  uniform            params : Params
//   1  read-only storage  src    : array<vec4<f32>>
//   2  storage            dst    : array<vec4<f32>>
// Workgroup: 64 x 1 x 1. Dispatch: (min(ceil(n / 64), 65535), ceil(ceil(n / 64) / 65535), 1).

struct Params {
    dims: vec4<u32>,   // n vec4s, groups per row (x dimension of the dispatch), 0, 0
};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read> src: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> dst: array<vec4<f32>>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.y * params.dims.y * 64u + gid.x;
    if (i >= params.dims.x) {
        return;
    }
    dst[i] = src[i];
}
