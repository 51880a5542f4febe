import json
from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.poses.poseset import PoseSet
from armpose_gpu.templates.chain import ChainParams
from armpose_gpu.templates.library import LibraryError, TemplateLibrary, library_key

SIZE = (320, 240)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()


@pytest.fixture(scope="module")
def poses():
    return PoseSet(PoseSet.default().poses[:10])


@pytest.fixture(scope="module")
def lib(gpu, poses):
    return TemplateLibrary.build(CAMERA, BODY, poses)


def test_library_holds_both_arms_of_every_pose(lib, poses):
    assert len(lib) == 2 * len(poses)
    assert lib.arm.tolist() == [0] * 10 + [1] * 10
    assert lib.pose_index.tolist() == list(range(10)) * 2
    assert lib.params == ChainParams.for_width(320) == ChainParams(2, 5)
    for i in np.flatnonzero(lib.valid):
        t = lib.template(i)
        assert t.shape == (lib.size[i, 1], lib.size[i, 0])
        assert t.max() == 255  # the bone is in every visible template
        assert t[0].any() and t[-1].any() and t[:, 0].any() and t[:, -1].any()  # cropped to its bbox
        assert lib.sum_m2[i] == pytest.approx(np.sum(t.astype(float) ** 2))
    np.testing.assert_allclose(lib.aspect[lib.valid], lib.size[lib.valid, 0] / lib.size[lib.valid, 1])


def test_gpu_library_matches_the_numpy_reference(lib, poses):
    ref = TemplateLibrary.build(CAMERA, BODY, poses, backend="numpy")
    assert ref.key == lib.key
    np.testing.assert_array_equal(ref.valid, lib.valid)
    for i in np.flatnonzero(lib.valid):
        assert np.abs(ref.bbox[i] - lib.bbox[i]).max() <= 1
        # paste both into a common canvas and compare
        canvas = np.zeros((2, SIZE[1], SIZE[0]), np.int32)
        for k, L in enumerate((ref, lib)):
            x0, y0, x1, y1 = L.bbox[i]
            canvas[k, y0:y1, x0:x1] = L.template(i)
        a, b = canvas[0] > 0, canvas[1] > 0
        assert (a & b).sum() / (a | b).sum() >= 0.97
        assert np.mean(np.abs(canvas[0] - canvas[1])[a | b]) < 8


def test_save_load_round_trip(lib, tmp_path):
    path = lib.save(tmp_path / "lib.npz")
    again = TemplateLibrary.load(path, expect_key=lib.key)
    np.testing.assert_array_equal(again.data, lib.data)
    np.testing.assert_array_equal(again.bbox, lib.bbox)
    assert again.params == lib.params


def test_key_depends_on_camera_body_poses_and_radii(poses):
    params = ChainParams.for_width(SIZE[0])
    k = library_key(CAMERA, BODY, poses, params)
    assert k != library_key(default_camera((320, 240)).scaled(1.0001), BODY, poses, params)
    assert k != library_key(CAMERA, ap.BodyModel(forearm_length=0.26), poses, params)
    assert k != library_key(CAMERA, BODY, PoseSet(poses.poses[:9]), params)
    assert k != library_key(CAMERA, BODY, poses, ChainParams(3, 5))


def test_stale_and_corrupt_files_are_detected_and_rebuilt(lib, poses, tmp_path):
    built, path, was_built = TemplateLibrary.load_or_build(CAMERA, BODY, poses, cache_dir=tmp_path)
    assert was_built and path.exists()
    _, _, again = TemplateLibrary.load_or_build(CAMERA, BODY, poses, cache_dir=tmp_path)
    assert not again  # served from the cache
    with pytest.raises(LibraryError, match="another camera"):
        TemplateLibrary.load(path, expect_key="0" * 32)
    # flip bytes inside the file: the loader must refuse it, load_or_build must rebuild it
    raw = bytearray(path.read_bytes())
    raw[len(raw) // 2 : len(raw) // 2 + 64] = bytes(64)
    path.write_bytes(bytes(raw))
    with pytest.raises(LibraryError, match="corrupt"):
        TemplateLibrary.load(path)
    rebuilt, path2, was_built = TemplateLibrary.load_or_build(CAMERA, BODY, poses, cache_dir=tmp_path)
    assert was_built and path2 == path
    np.testing.assert_array_equal(rebuilt.data, built.data)
    # a checksum that does not match the arrays
    z = dict(np.load(path))
    meta = json.loads(str(z["meta"]))
    meta["checksum"] = "0" * 64
    z["meta"] = np.array(json.dumps(meta))
    np.savez(path, **z)
    with pytest.raises(LibraryError, match="checksum"):
        TemplateLibrary.load(path)


def test_cli_build_library(tmp_path, gpu, capsys):
    from armpose_gpu.app.cli import main

    CAMERA.save(tmp_path / "camera.json")
    PoseSet(PoseSet.default().poses[:6]).save(tmp_path / "poses.npz")
    args = [
        "build-library",
        "--camera",
        str(tmp_path / "camera.json"),
        "--poses",
        str(tmp_path / "poses.npz"),
        "--cache-dir",
        str(tmp_path / "cache"),
    ]
    assert main(args) == 0
    out = capsys.readouterr()
    assert "12 templates" in out.out and "MB on disk" in out.out and "templates/s" in out.err
    assert main(args) == 0
    assert "already cached" in capsys.readouterr().out
    assert main(["build-library", "--camera", str(tmp_path / "nope.json")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_the_suite_caches_in_a_temporary_folder():
    """conftest points the cache at a per-session temporary folder: the tests never write into ~/.cache."""
    import tempfile

    from armpose_gpu.templates.library import default_cache_dir

    assert Path(default_cache_dir()).resolve().is_relative_to(Path(tempfile.gettempdir()).resolve())


def test_batches_rendered_back_to_back_are_those_rendered_one_at_a_time(gpu, poses):
    """render_batches (the next batch submitted before this one is read) gives what render gives; a
    loop left early frees the batch it had begun, so the next renders still run."""
    from armpose_gpu.templates.renderer import ModelImageRenderer

    r = ModelImageRenderer(CAMERA, BODY, gpu=gpu)
    jobs = [(poses.poses[k : k + 3], np.array([0, 1, 0])[: len(poses.poses[k : k + 3])]) for k in range(0, 10, 3)]
    together = list(r.render_batches(jobs))
    assert len(together) == len(jobs)
    for (p, s), got in zip(jobs, together):
        for a, b in zip(got, r.render(p, s)):
            assert a.bbox == b.bbox
            np.testing.assert_array_equal(a.image, b.image)
    for _ in range(3):
        for _got in r.render_batches(jobs):
            break  # left with the second batch begun
    assert len(r.render(*jobs[0])) == 3


def test_a_saved_library_is_compressed(lib, tmp_path):
    path = lib.save(tmp_path / "lib.npz")
    assert path.stat().st_size < lib.data.nbytes / 4
