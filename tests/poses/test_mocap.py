from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.poses.mocap import BvhError, arm_track, read_bvh, retarget

from conftest import TRAIN_CLIPS

DATA = Path(__file__).parents[1] / "data"


def _angle(a, b):
    return np.degrees(np.arccos(np.clip(np.sum(a * b, -1), -1, 1)))


@pytest.mark.parametrize("name", ["daz_cmu94_04_first30.bvh", "cc3_cmu06_14_first30.bvh"])
def test_reads_both_skeleton_conventions(name):
    clip = read_bvh(DATA / name)
    assert clip.n_frames == 30
    assert len(clip.names) in (43, 99, 100)
    pos, rot = clip.world()
    assert pos.shape == (30, len(clip.names), 3)
    np.testing.assert_allclose(rot[0, 5] @ rot[0, 5].T, np.eye(3), atol=1e-9)
    # standing: the head joint is above the hips
    head = [i for i, n in enumerate(clip.names) if "head" in n.lower()][0]
    assert np.all(pos[:, head, 1] > pos[:, 0, 1])


def _check_clip(clip):
    track = arm_track(clip)
    poses = retarget(clip)
    j = ap.forward_kinematics(ap.BodyModel(upper_arm_length=0.31, forearm_length=0.22), poses)
    u = j[:, :, 1] - j[:, :, 0]
    f = j[:, :, 2] - j[:, :, 1]
    u /= np.linalg.norm(u, axis=-1, keepdims=True)
    f /= np.linalg.norm(f, axis=-1, keepdims=True)
    assert _angle(u, track.upper).max() < 1.0
    assert _angle(f, track.fore).max() < 1.0


@pytest.mark.parametrize("name", ["daz_cmu94_04_first30.bvh", "cc3_cmu06_14_first30.bvh"])
def test_retarget_keeps_elbow_and_wrist_directions(name):
    _check_clip(read_bvh(DATA / name))


def test_the_project_keeps_its_own_clips():
    assert len(TRAIN_CLIPS) == 20  # data/mocap/train: every clip the pose set and the benchmarks use
    # a compressed clip reads as its plain text: the test file is its first 30 frames, cut verbatim
    whole = read_bvh(next(p for p in TRAIN_CLIPS if p.name == "cmu94_04_indian_dance.bvh.gz"))
    first = read_bvh(DATA / "daz_cmu94_04_first30.bvh")
    assert whole.names == first.names and whole.n_frames == 300
    np.testing.assert_array_equal(whole.motion[:30], first.motion)


@pytest.mark.parametrize("path", TRAIN_CLIPS, ids=[p.name.split(".")[0] for p in TRAIN_CLIPS])
def test_retarget_every_train_clip_within_one_degree(path):
    _check_clip(read_bvh(path))


def test_torso_motion_is_removed():
    clip = read_bvh(DATA / "daz_cmu94_04_first30.bvh")
    base = retarget(clip)
    # turn and tilt the whole dancer: the arm pose relative to the chest stays
    turned = read_bvh(DATA / "daz_cmu94_04_first30.bvh")
    ch = turned.channels[0]
    for axis, add in (("Yrotation", 70.0), ("Xrotation", 25.0)):
        turned.motion[:, turned.channel_start[0] + ch.index(axis)] += add
    turned.motion[:, turned.channel_start[0] + ch.index("Xposition")] += 100.0
    np.testing.assert_allclose(retarget(turned), base, atol=1e-6)


def test_mirror_option_doubles_and_reflects():
    clip = read_bvh(DATA / "daz_cmu94_04_first30.bvh")
    both = retarget(clip, mirror=True)
    assert len(both) == 60
    np.testing.assert_allclose(both[30:], ap.mirror_poses(both[:30]))


def test_bad_files_give_clear_errors(tmp_path):
    with pytest.raises(BvhError, match="no such file"):
        read_bvh(tmp_path / "missing.bvh")
    (tmp_path / "a.bvh").write_text("hello")
    with pytest.raises(BvhError, match="not a BVH file"):
        read_bvh(tmp_path / "a.bvh")
    text = (DATA / "daz_cmu94_04_first30.bvh").read_text()
    (tmp_path / "short.bvh").write_text(text[: len(text) // 2])
    with pytest.raises(BvhError, match="MOTION has"):
        read_bvh(tmp_path / "short.bvh")
    (tmp_path / "nan.bvh").write_text(
        text.replace("Frames: 30", "Frames: 30", 1).rsplit("\n", 2)[0] + "\nnan " * 132 + "\n"
    )
    with pytest.raises(BvhError):
        read_bvh(tmp_path / "nan.bvh")


def test_unknown_skeleton_names_the_joints_looked_for(tmp_path):
    text = (DATA / "daz_cmu94_04_first30.bvh").read_text().replace("lShldr", "upperarm_left_x")
    (tmp_path / "odd.bvh").write_text(text)
    clip = read_bvh(tmp_path / "odd.bvh")
    with pytest.raises(BvhError, match="joint_map"):
        retarget(clip)
    poses = retarget(clip, joint_map={("left", "shoulder"): "upperarm_left_x"})
    assert poses.shape == (30, 10)
