"""Shared fixtures. GPU tests run on whatever adapter wgpu finds (lavapipe in CI)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from armpose_gpu.model import quaternion as quat
from armpose_gpu.poses.mocap import bvh_clips

# the project's own copy of the motion-capture clips (CMU, compressed; see data/mocap/SOURCES.md)
MOCAP_TRAIN = Path(__file__).resolve().parents[1] / "data" / "mocap" / "train"
TRAIN_CLIPS = bvh_clips(MOCAP_TRAIN)


@pytest.fixture(scope="session")
def gpu():
    from armpose_gpu.gpu import GPUUnavailableError, get_gpu

    try:
        return get_gpu()
    except GPUUnavailableError as exc:
        if require_lavapipe():
            pytest.fail(f"CI must run the GPU tests, but: {exc}")
        pytest.skip(f"no wgpu adapter: {exc}")


def require_lavapipe() -> bool:
    """CI (CI=true) or ARMPOSE_GPU_REQUIRE_LAVAPIPE=1 demand the software adapter."""
    return (
        os.environ.get("CI", "").lower() in ("1", "true", "yes")
        or os.environ.get("ARMPOSE_GPU_REQUIRE_LAVAPIPE") == "1"
    )


def pytest_configure(config):
    """No test writes outside a temporary folder: template libraries and the synthetic loop are cached in one
    folder per test session (served and CLI subprocesses inherit it), removed at the end."""
    import atexit
    import shutil
    import tempfile

    cache = tempfile.mkdtemp(prefix="armpose-gpu-test-cache-")
    os.environ["ARMPOSE_GPU_CACHE"] = cache
    # Mesa keeps compiled shaders in ~/.cache/mesa_shader_cache: this session's go beside the libraries
    os.environ["MESA_SHADER_CACHE_DIR"] = os.path.join(cache, "mesa_shader_cache")
    atexit.register(shutil.rmtree, cache, ignore_errors=True)
    config._armpose_repo_files = _repository_files()


REPO = Path(__file__).resolve().parents[1]
_NOT_OURS = {".git", ".venv", "__pycache__", ".pytest_cache", ".ruff_cache", "build"}


def _repository_files() -> set[str]:
    """The repository's files, without the virtual environment, caches and build output."""
    out = set()
    for dirpath, dirnames, filenames in os.walk(REPO):
        dirnames[:] = [d for d in dirnames if d not in _NOT_OURS and not d.endswith(".egg-info")]
        out.update(os.path.relpath(os.path.join(dirpath, f), REPO) for f in filenames)
    return out


def pytest_sessionfinish(session, exitstatus):
    """Fail the run if a test left a file in the repository: outputs belong in tmp_path."""
    before = getattr(session.config, "_armpose_repo_files", None)
    if before is None:
        return
    new = sorted(_repository_files() - before)
    if new:
        session.config.get_terminal_writer().line(
            f"tests wrote into the repository (write under tmp_path): {', '.join(new[:10])}", red=True
        )
        session.exitstatus = pytest.ExitCode.TESTS_FAILED


def pytest_report_header(config):
    try:
        from armpose_gpu.gpu import get_gpu

        info = get_gpu().info
        return f"wgpu adapter: {info.get('device')} ({info.get('backend_type')}, {info.get('description')})"
    except Exception as exc:  # the header must never break collection
        return f"wgpu adapter: none ({exc})"


@pytest.fixture
def refine_calls(monkeypatch) -> list:
    """The ``tracked`` flags of every GPU refinement run (``gpu.refine_loop.run_and_search``) while the
    test runs, in order: a list the test may clear between frames."""
    from armpose_gpu.gpu import refine_loop

    calls = []
    real = refine_loop.run_and_search

    def spy(*args, tracked=(False, False), **kw):
        calls.append(tuple(tracked))
        return real(*args, tracked=tracked, **kw)

    monkeypatch.setattr(refine_loop, "run_and_search", spy)
    return calls


def random_poses(n: int, seed: int = 0, *, max_elbow: float = 2.4) -> np.ndarray:
    """(n, 10) random poses: uniform shoulder rotations, elbows in [0, max_elbow]."""
    rng = np.random.default_rng(seed)
    q = quat.canonical(rng.normal(size=(n, 2, 4)))
    return np.concatenate([q.reshape(n, 8), rng.uniform(0, max_elbow, (n, 2))], axis=1)


def touching_hands_pose() -> np.ndarray:
    """(10,) both forearms raised in front of the chest, the hands touching: one skin region."""
    q_l = quat.canonical(quat.multiply(quat.from_axis_angle([0, 0, 1.0], 0.5), quat.from_axis_angle([-1.0, 0, 0], 1.2)))
    q_r = quat.canonical(
        quat.multiply(quat.from_axis_angle([0, 0, -1.0], 0.5), quat.from_axis_angle([-1.0, 0, 0], 1.2))
    )
    return np.concatenate([q_l, q_r, [1.9, 1.9]])


def frames_apart_agree(staged, plain, scene, timing: str) -> int:
    """Match every 400th default pose, rendered by ``scene``, from scratch with ``staged`` (a matcher
    with a stage on) and ``plain`` (without it); on each frame where no arm is merged, the stage did not
    run (``timing`` not in the staged result's timings) and both give the same pose bit for bit.
    Returns how many frames were compared."""
    import armpose_gpu as ap

    compared = 0
    for pose in ap.PoseSet.default().poses[::400]:
        shot = scene.render(pose)
        staged.reset_tracking()
        plain.reset_tracking()
        a, b = staged.match_frame(shot.frame), plain.match_frame(shot.frame)
        if any(x.status == "merged" for x in a.arms):
            continue
        assert timing not in a.timings
        np.testing.assert_array_equal(a.pose_array(), b.pose_array())
        compared += 1
    return compared


def iou(a: np.ndarray, b: np.ndarray) -> float:
    union = np.logical_or(a, b).sum()
    return 1.0 if union == 0 else float(np.logical_and(a, b).sum() / union)


def write_video(path: Path, frames) -> None:
    """``frames`` (each (h, w, 3) uint8 BGR, all one size) as a 30 fps video: FFV1 (lossless) for .mkv, mp4v
    otherwise."""
    import cv2

    frames = list(frames)
    h, w = frames[0].shape[:2]
    fourcc = cv2.VideoWriter_fourcc(*("FFV1" if Path(path).suffix == ".mkv" else "mp4v"))
    writer = cv2.VideoWriter(str(path), fourcc, 30.0, (w, h))
    assert writer.isOpened(), path
    for f in frames:
        writer.write(f)
    writer.release()
