import os
import subprocess
import sys

import pytest

from armpose_gpu.gpu.shaders import ShaderCompileError, compile_shader, load_source

from conftest import require_lavapipe


def test_guard_ci_runs_on_lavapipe(gpu):
    """In CI the adapter must be Mesa's software Vulkan (llvmpipe)."""
    if not require_lavapipe():
        pytest.skip("not CI: any adapter will do (set ARMPOSE_GPU_REQUIRE_LAVAPIPE=1 to check)")
    device = gpu.info.get("device", "").lower()
    assert "llvmpipe" in device or "lavapipe" in device, f"CI used {gpu.info}"
    assert gpu.is_software


def test_adapter_info_is_reported(gpu):
    info = gpu.info
    assert info.get("device")
    assert info.get("backend_type")


def test_unknown_adapter_name_gives_clear_error():
    env = dict(os.environ, ARMPOSE_GPU_ADAPTER="no-such-gpu-9000")
    r = subprocess.run(
        [sys.executable, "-m", "armpose_gpu.app.cli", "info"], env=env, capture_output=True, text=True, timeout=120
    )
    assert r.returncode == 2
    assert "no-such-gpu-9000" in r.stderr and "mesa-vulkan-drivers" in r.stderr
    assert "Traceback" not in r.stderr


def test_shader_compile_error_prints_numbered_source(gpu, capsys):
    bad = "@compute @workgroup_size(1)\nfn main() {\n  let x: f32 = undefined_thing;\n}\n"
    with pytest.raises(ShaderCompileError, match="broken.wgsl failed to compile"):
        compile_shader(gpu.device, "broken", bad)
    err = capsys.readouterr().err
    assert "   3|   let x: f32 = undefined_thing;" in err


def test_shaders_are_loaded_from_the_installed_package():
    src = load_source("silhouette")
    assert "@compute" in src and "Bindings" in src
    with pytest.raises(ShaderCompileError, match="not installed"):
        load_source("no_such_kernel")


def test_grow_buffer_sizes_stay_bindable(gpu):
    import wgpu

    from armpose_gpu.gpu.kernel import GrowBuffer

    b = GrowBuffer(gpu.device, wgpu.BufferUsage.STORAGE, label="t", min_size=16)
    gens = set()
    for n in (17, 100, 2484, 3000, 3727, 10_001):
        b.ensure(n)
        assert b.size >= n and b.size % 16 == 0
        gens.add(b.generation)
    size = b.size
    assert not b.ensure(size - 1) and b.size == size  # never shrinks, no new buffer


def test_pipelines_are_made_once_per_device(gpu):
    """A second wrapper of a kernel on the same device reuses its module, layout and pipelines."""
    from armpose_gpu.gpu.morphology import GradeKernel, ThinKernel
    from armpose_gpu.gpu.score import ScoreKernel

    a, b = ThinKernel(gpu), ThinKernel(gpu)
    assert a.pipeline is b.pipeline and a.layout is b.layout and a.module is b.module
    assert GradeKernel(gpu).pipeline is not a.pipeline  # another shader, another pipeline
    s1, s2 = ScoreKernel(None, gpu), ScoreKernel(None, gpu)
    assert all(s1.pipelines[e] is s2.pipelines[e] for e in ScoreKernel.entry_points)
    assert s1.params is not s2.params  # each wrapper keeps its own buffers
    assert any(key[0] == "thin" for key in gpu.pipelines)


def test_submit_and_read_returns_the_copied_bytes(gpu):
    import numpy as np
    import wgpu

    from armpose_gpu.gpu.kernel import GrowBuffer, Readback

    src = GrowBuffer(
        gpu.device, wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC | wgpu.BufferUsage.COPY_DST, label="t"
    )
    data = np.arange(37, dtype=np.uint8)
    src.write(np.concatenate([data, np.zeros(3, np.uint8)]))
    rb = Readback(gpu.device)
    assert rb.submit_and_read(gpu.device.create_command_encoder(), src, 37) == data.tobytes()
    assert rb.submit_and_read(gpu.device.create_command_encoder(), src.buffer, 5) == data[:5].tobytes()
