from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.poses.poseset import CMU_ACKNOWLEDGEMENT, PoseSet, farthest_point_sampling, pose_features

DATA = Path(__file__).parents[1] / "data"
CLIPS = [DATA / "daz_cmu94_04_first30.bvh", DATA / "cc3_cmu06_14_first30.bvh"]


def test_farthest_point_sampling_spreads_and_drops_duplicates():
    x = np.concatenate([np.zeros((50, 2)), np.eye(2), [[1, 1]]])
    idx = farthest_point_sampling(x, 10, min_distance=1e-6)
    assert len(idx) == 4  # the 50 duplicates count once
    assert sorted(map(tuple, x[idx].tolist())) == [(0, 0), (0, 1), (1, 0), (1, 1)]


def test_from_clips_builds_a_set_with_provenance(tmp_path):
    ps = PoseSet.from_clips(CLIPS, n=40)
    assert len(ps) == 40
    assert ap.JointLimits().contains(ps.poses).all()
    prov = ps.provenance
    assert [c["file"] for c in prov["clips"]] == [c.name for c in CLIPS]
    assert prov["candidates"] <= 120 and len(prov["sources"]) == 40
    ps.save(tmp_path / "p.npz")
    again = PoseSet.load(tmp_path / "p.npz")
    np.testing.assert_allclose(again.poses, ps.poses, atol=1e-6)
    assert again.provenance["clips"] == prov["clips"]


def test_sampled_poses_cover_the_candidates_better_than_random():
    from armpose_gpu.poses.mocap import read_bvh, retarget

    allp = np.concatenate([retarget(read_bvh(c), mirror=True) for c in CLIPS])
    f = pose_features(allp)
    fps = pose_features(PoseSet.from_clips(CLIPS, n=20).poses)
    rnd = f[np.random.default_rng(0).choice(len(f), 20, replace=False)]

    def cover(s):
        return np.max(np.min(np.linalg.norm(f[:, None] - s[None], axis=-1), axis=1))

    assert cover(fps) < cover(rnd)


def test_default_pose_set_ships_with_the_package():
    ps = PoseSet.default()
    assert len(ps) == 4796
    assert ps.provenance["acknowledgement"] == CMU_ACKNOWLEDGEMENT
    assert len(ps.provenance["clips"]) == 16 and len(ps.provenance["held_out"]) == 4
    assert not {c["file"] for c in ps.provenance["clips"]} & set(ps.provenance["held_out"])
    assert all(len(c["sha256"]) == 64 for c in ps.provenance["clips"])


def test_bad_files(tmp_path):
    with pytest.raises(ValueError, match="armpose-gpu poses"):
        PoseSet.load(tmp_path / "none.npz")
    (tmp_path / "bad.npz").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="not a pose set"):
        PoseSet.load(tmp_path / "bad.npz")
    np.savez(tmp_path / "shape.npz", poses=np.zeros((3, 7)))
    with pytest.raises(ValueError, match=r"\(N, 10\)"):
        PoseSet.load(tmp_path / "shape.npz")
