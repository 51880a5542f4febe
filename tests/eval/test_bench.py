"""The benchmark tool runs (quick mode, no timing assertions) and its microkernels match their references."""

import json

import numpy as np
import pytest

from armpose_gpu.app.cli import main
from armpose_gpu.gpu.shaders import check_uniform_dtype, load_source
from armpose_gpu.reference.ceiling import copy_result, flops_result


def test_ceiling_kernels_match_references(gpu):
    from armpose_gpu.gpu.ceiling import COPY_PARAMS, FLOPS_PARAMS, CopyKernel, FlopsKernel

    check_uniform_dtype(load_source("ceiling_flops"), "Params", FLOPS_PARAMS)
    check_uniform_dtype(load_source("ceiling_copy"), "Params", COPY_PARAMS)
    fk = FlopsKernel(gpu)
    np.testing.assert_allclose(fk.run(1000, 37), flops_result(1000, 37, 0.999, 0.001), rtol=1e-5)
    ck = CopyKernel(gpu)
    data = np.random.default_rng(0).random((5000, 4), np.float32)
    ck.upload(data)
    np.testing.assert_array_equal(ck.run(5000), copy_result(data))


@pytest.mark.slow
def test_quick_bench_and_compare(gpu, tmp_path, capsys):
    assert main(["bench", "--quick", "--json", str(tmp_path / "a.json")]) == 0
    text = capsys.readouterr().out
    assert "ceiling:" in text and "match_frame:" in text and "frame budget" in text
    res = json.loads((tmp_path / "a.json").read_text())
    assert res["meta"]["adapter"] and res["ceiling"]["gflops"] > 0
    assert_bench_layout(res)
    assert main(["bench", "--compare", str(tmp_path / "a.json"), str(tmp_path / "a.json")]) == 0
    assert "1.00x" in capsys.readouterr().out


def assert_bench_layout(res: dict) -> None:
    """The JSON's keys and their order, which `bench --compare` and older result files rely on."""
    assert list(res) == ["meta", "params", "kernels", "ceiling", "frame"]
    assert list(res["meta"]) == [
        "adapter",
        "driver",
        "backend",
        "adapter_type",
        "timestamp_query",
        "cpu",
        "threads",
        "python",
        "numpy",
        "wgpu",
        "opencv",
        "time",
    ]
    assert list(res["params"]) == ["size", "poses", "candidates", "frames", "repeat", "quick"]
    timing = ["median_ms", "p10_ms", "p90_ms", "runs"]
    assert list(res["ceiling"]) == ["gflops", "bandwidth_gbs", "flops_timing", "copy_timing"]
    assert list(res["ceiling"]["flops_timing"]) == list(res["ceiling"]["copy_timing"]) == timing
    row = ["gpu", "numpy", "unit", "units", "timestamps_ms", "gpu_rate", "numpy_rate", "speedup"]
    flops, bandwidth = ["fraction_of_flops_ceiling"], ["fraction_of_bandwidth"]
    rows = {
        "silhouette": row + flops,
        "dilate+thin": row + flops,
        "grade": row + flops,
        "score eq.(2)": row + flops + bandwidth + ["macs_per_s"],
        "refinement step (32 silhouettes)": row,
        "refinement step (32 bones)": row,
        "refinement loop (bones)": row,
    }
    assert list(res["kernels"]) == list(rows)
    timed = res["kernels"]["silhouette"]["timestamps_ms"] is not None  # the device has timestamp queries
    for name, keys in rows.items():
        k = res["kernels"][name]
        assert list(k) == keys, name
        assert list(k["gpu"]) == timing and list(k["numpy"]) == ["seconds", "units", "units_per_s"], name
        assert (k["timestamps_ms"] is None) == (not timed or name == "grade"), name
    frame = ["fps", "median_ms", "mean_ms", "fps_of_mean", "p10_ms", "p90_ms", "submits_per_frame", "stages_ms"]
    if timed:
        frame += ["gpu_ms_per_shader", "dispatches", "host_and_overhead_ms"]
    modes = ["refine+track", "refine, no tracking", "no refinement"]
    assert list(res["frame"]) == modes + ["numpy, refine+track", "numpy, no refinement"]
    for name in modes:
        assert list(res["frame"][name]) == frame, name
        sub = res["frame"][name]["submits_per_frame"]
        # every frame grades its arms on the GPU and scores them: one submit at the least, a few at most
        assert 1 <= sub["median"] <= sub["max"] <= 40, (name, sub)
    for name in ("numpy, refine+track", "numpy, no refinement"):
        assert list(res["frame"][name]) == ["fps"], name


@pytest.mark.slow
def test_quick_bench_with_two_views_adds_them_beside_one_view(gpu, tmp_path, capsys):
    assert main(["bench", "--quick", "--views", "2", "--json", str(tmp_path / "v.json")]) == 0
    text = capsys.readouterr().out
    assert "match_frame, 2 views (rig front+45), beside one view of this run:" in text
    res = json.loads((tmp_path / "v.json").read_text())
    views = res.pop("views")
    assert_bench_layout(res)  # every key of one view as it was
    assert list(views) == ["rig", "views", "cameras", "refine+track", "refine, no tracking", "no refinement"]
    assert views["rig"] == "front+45" and views["views"] == 2 and len(views["cameras"]) == 2
    for name in ("refine+track", "refine, no tracking", "no refinement"):
        f = views[name]
        assert list(f) == [
            "fps",
            "median_ms",
            "mean_ms",
            "fps_of_mean",
            "p10_ms",
            "p90_ms",
            "submits_per_frame",
            "stages_ms",
            "one_view_fps",
            "ratio_to_one_view",
        ]
        assert f["one_view_fps"] == res["frame"][name]["fps"] and f["fps"] > 0
    assert main(["bench", "--compare", str(tmp_path / "v.json"), str(tmp_path / "v.json")]) == 0
    assert "2 views refine+track" in capsys.readouterr().out
