"""tools/bench_accuracy.py's split of the wrist error by whether the true wrist shows in the image."""

import sys
from pathlib import Path

import numpy as np

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.model.pose import ELBOW
from armpose_gpu.model.solids import Label

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from bench_accuracy import on_face_summary, seen_summary, swap_summary, swapped, wrist_seen  # noqa: E402


def test_a_wrist_shows_where_the_renderer_draws_its_arm_there():
    labels = np.full((40, 60), int(Label.SHIRT), np.uint8)
    labels[10:13, 10:13] = int(Label.LEFT)
    joints = np.zeros((2, 4, 2))
    joints[0, 2] = (12.4, 10.6)  # on the left arm's pixels
    joints[1, 2] = (30.0, 20.0)  # on the torso: hidden behind it
    assert wrist_seen(labels, joints) == (True, False)
    joints[0, 2] = (-5.0, 10.0)  # out of the image
    assert wrist_seen(labels, joints) == (False, False)


def test_arms_out_to_the_sides_show_their_wrists_and_the_summary_splits_the_frames():
    camera = default_camera((320, 240))
    body = ap.BodyModel()
    pose = ap.Pose.rest().to_array()
    pose[:8] = [0.92, 0.0, 0.0, 0.39, 0.92, 0.0, 0.0, -0.39]  # both arms out, clear of the body
    pose[ELBOW[0]] = pose[ELBOW[1]] = 0.3
    fr = SceneRenderer(camera, body, noise_sigma=0.0, seed=0).render(pose)
    assert wrist_seen(fr.labels, fr.joints2d) == (True, True)
    rows = [[(True, 2.0), (True, 4.0), (False, 50.0)], [(True, np.nan), (False, 30.0)]]
    got = seen_summary(rows)
    assert got["left"]["seen"] == {"n": 2, "median": 3.0, "p90": 3.8}
    assert got["left"]["hidden"]["median"] == 50.0 and got["right"]["seen"] == {"n": 1, "median": None, "p90": None}


def test_the_arm_on_the_face_is_summarised_over_the_frames_it_was_found_in():
    got = on_face_summary([2.0, 4.0, np.nan, 6.0])
    assert got == {"n": 4, "found_rate": 0.75, "median": 4.0, "p90": 5.6}
    assert on_face_summary([np.nan])["median"] is None


def test_an_arm_placed_on_the_other_arm_counts_as_exchanged():
    truth = np.zeros((2, 4, 2))
    truth[0, 1:3] = [(300, 200), (300, 260)]  # the left forearm
    truth[1, 1:3] = [(200, 200), (200, 260)]  # the right forearm
    right_place = truth[:, 1:3].copy()
    assert swapped(right_place, truth, [True, True]) == [False, False]
    on_other = right_place.copy()
    on_other[1] = truth[0, 1:3] + 4  # the right arm's estimate on the left arm
    assert swapped(on_other, truth, [True, True]) == [False, True]
    assert swapped(on_other, truth, [True, False]) == [False, False]  # an arm not found is not exchanged
    near = right_place.copy()
    near[1] += (30, 0)  # 30 px toward the left arm, but still nearer its own forearm
    assert swapped(near, truth, [True, True]) == [False, False]
    got = swap_summary([[[False, True], [False, True], [False, False]], [[True, False]]])
    assert got == {"frames": 4, "left": 1, "right": 2, "longest_run": {"left": 1, "right": 2}}
