// ceiling_flops.wgsl - arithmetic-throughput microkernel: the adapter's f32 FMA ceiling.
//
// Each invocation runs `iterations` steps of 4 independent vec4 chains
// x = x * a + b (8 flops per vec4 step: 4 multiplies, 4 adds), then writes
// the sum of its chains so the compiler cannot drop the work. Flops per
// dispatch: invocations * iterations * 4 chains * 4 lanes * 2.
// NumPy reference: src/armpose_gpu/reference/ceiling.py::flops_result.
//
// Bindings (group 0):
//   0  uniform  params : Params
//   1  storage  out    : array<f32>, one per invocation
// Workgroup: 64 x 1 x 1. Dispatch: (ceil(n / 64), 1, 1).

struct Params {
    dims: vec4<u32>,   // n invocations, iterations, 0, 0
    coef: vec4<f32>,   // a, b, 0, 0
};

@group(0) @binding(0) var<uniform> params: Params;
@group(0) @binding(1) var<storage, read_write> out: array<f32>;

@compute @workgroup_size(64, 1, 1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    if (i >= params.dims.x) {
        return;
    }
    let a = vec4<f32>(params.coef.x);
    let b = vec4<f32>(params.coef.y);
    let s = f32(i % 7u) * 0.125;
    var x0 = vec4<f32>(s, s + 1.0, s + 2.0, s + 3.0);
    var x1 = x0 + 0.5;
    var x2 = x0 + 0.25;
    var x3 = x0 + 0.75;
    for (var k = 0u; k < params.dims.y; k = k + 1u) {
        x0 = x0 * a + b;
        x1 = x1 * a + b;
        x2 = x2 * a + b;
        x3 = x3 * a + b;
    }
    let t = x0 + x1 + x2 + x3;
    out[i] = t.x + t.y + t.z + t.w;
}
