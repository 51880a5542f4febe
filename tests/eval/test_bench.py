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
    assert {"silhouette", "dilate+thin", "grade", "score eq.(2)", "refinement step (32 silhouettes)",
            "refinement step (32 bones)"} <= set(res["kernels"])
    assert res["meta"]["adapter"] and res["ceiling"]["gflops"] > 0
    assert main(["bench", "--compare", str(tmp_path / "a.json"), str(tmp_path / "a.json")]) == 0
    assert "1.00x" in capsys.readouterr().out
