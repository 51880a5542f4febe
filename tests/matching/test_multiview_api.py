"""Several cameras through the public API: counts, sizes and cameras checked; an empty view adds nothing."""

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.model.pose import ELBOW

from conftest import random_poses

BODY = ap.BodyModel()
FRONT = default_camera((320, 240))
SIDE = ap.Camera.look_at(eye=(1.55, 0.9, 1.55), target=(0.0, 0.5, 0.0), image_size=(320, 240), fov_y_deg=48.0)


def small_matcher(tmp_path, cameras, **kw):
    poses = ap.PoseSet(ap.PoseSet.default().poses[::40])  # 120 poses: a library per camera in about a second
    return ap.Matcher(cameras, BODY, poses=poses, cache_dir=tmp_path, **kw)


def test_the_cameras_are_checked_before_anything_is_built():
    with pytest.raises(ValueError, match="empty list"):
        ap.Matcher([], BODY)
    with pytest.raises(ValueError, match="list holding str"):
        ap.Matcher([FRONT, "camera_b.json"], BODY)
    with pytest.raises(ValueError, match="Camera or a list of Cameras, got dict"):
        ap.Matcher({"a": FRONT}, BODY)


def test_counts_and_sizes_of_backgrounds_and_frames_fit_the_cameras(tmp_path):
    m = small_matcher(tmp_path, [FRONT, SIDE])
    bg = np.zeros((240, 320, 3), np.uint8)
    with pytest.raises(ValueError, match="2 cameras need 2 backgrounds, one per camera"):
        m.set_background(bg)
    with pytest.raises(ValueError, match="2 cameras need 2 backgrounds"):
        m.set_background([bg])
    with pytest.raises(ValueError, match="background is 160x120 but the camera is calibrated for 320x240"):
        m.set_background([bg, bg[::2, ::2]])
    m.set_background([bg, bg])
    with pytest.raises(ValueError, match="2 cameras need 2 synchronised frames, one per camera"):
        m.match_frame(bg)
    with pytest.raises(ValueError, match="2 cameras need 2 synchronised frames"):
        m.match_frame([bg, bg, bg])
    with pytest.raises(ValueError, match="frame of camera 1"):
        m.match_frame([bg, bg[::2, ::2]])


def test_a_bad_frame_of_one_camera_is_refused_before_any_view_segments(tmp_path, monkeypatch):
    """The views are prepared side by side (Matcher._prepare); a frame one camera cannot take stops the
    frame before any view's segmentation learns from it, and the error is that camera's."""
    m = small_matcher(tmp_path, [FRONT, SIDE, FRONT])
    bg = np.zeros((240, 320, 3), np.uint8)
    m.set_background([bg, bg, bg])
    prepared = []
    for v in m.views:
        real = v.segmenter.prepare
        monkeypatch.setattr(v.segmenter, "prepare", lambda f, real=real, v=v: prepared.append(v) or real(f))
    for at in (0, 1, 2):
        for bad in (bg[::2, ::2], bg[..., 0], bg.astype(np.float32)):
            frames = [bg, bg, bg]
            frames[at] = bad
            with pytest.raises(ValueError, match=f"frame of camera {at}"):
                m.match_frame(frames)
    assert prepared == []
    r = m.match_frame([bg, bg, bg])
    assert sorted(map(id, prepared)) == sorted(map(id, m.views)) and len(r.left.joints2d_views) == 3


def test_one_camera_in_a_list_is_the_multi_view_form(tmp_path):
    m = small_matcher(tmp_path, [FRONT])
    bg = np.zeros((240, 320, 3), np.uint8)
    m.set_background([bg])  # one background per camera, not frames to take the median of
    r = m.match_frame([bg])
    assert not r.left.found and r.left.joints2d_views == [{}]


@pytest.mark.slow
def test_a_view_that_sees_no_subject_adds_nothing_and_the_other_view_gives_the_arms(tmp_path):
    pose = random_poses(1, seed=0)[0]
    pose[:8] = [0.92, 0.0, 0.0, 0.39, 0.92, 0.0, 0.0, -0.39]  # both arms out to the sides, clear of the body
    pose[ELBOW[0]] = pose[ELBOW[1]] = 0.6
    front = SceneRenderer(FRONT, BODY, noise_sigma=2.0, seed=1)
    side = SceneRenderer(SIDE, BODY, noise_sigma=2.0, seed=2)
    m = small_matcher(tmp_path, [FRONT, SIDE])
    m.set_background([front.background, side.background])
    shot = front.render(pose)
    r = m.match_frame([shot.frame, side.background])  # the side camera sees an empty scene
    for s, arm in enumerate(r.arms):
        assert arm.found and arm.status == "found"
        assert len(arm.joints2d_views) == 2 and arm.joints2d_views[0] is arm.joints2d
        assert arm.view_scores[1] is None and 0.0 <= arm.view_scores[0] <= 1.0
        assert np.linalg.norm(arm.joints2d["wrist"] - shot.joints2d[s, 2]) < 12.0
    d = r.to_dict()
    assert len(d["left"]["joints2d_views"]) == 2 and d["left"]["view_scores"][1] is None
    # one camera's JSON keeps its keys
    one = small_matcher(tmp_path, FRONT)
    one.set_background(front.background)
    assert "joints2d_views" not in one.match_frame(shot.frame).to_dict()["left"]
