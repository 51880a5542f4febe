"""The independent renderer of the accuracy benchmark (tools/mesh_scene.py), and the matcher on it."""

import sys
from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.metrics import ArmErrors, arm_errors
from armpose_gpu.model.solids import Label
from armpose_gpu.poses.mocap import read_bvh, retarget

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from mesh_scene import MeshScene, MeshShape  # noqa: E402

SIZE = (640, 480)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()
HELD_OUT = Path(ap.__file__).parent / "data" / "demo_heldout.bvh"


def test_mesh_scene_draws_both_arms_skin_on_a_dark_shirt():
    scene = MeshScene(CAMERA, BODY, seed=2)
    fr = scene.render(ap.Pose.rest())
    assert fr.frame.shape == (480, 640, 3) and fr.frame.dtype == np.uint8
    grey = fr.frame.mean(axis=2)
    arms = [(fr.labels == lab) for lab in (Label.LEFT, Label.RIGHT)]
    assert all(a.sum() > 500 for a in arms)
    assert min(grey[a].mean() for a in arms) > grey[fr.labels == Label.SHIRT].mean() + 50
    # its own shape: not the model's capsules (wider shirt shoulders, tapered arms)
    assert MeshShape().sleeve_length != BODY.sleeve_length


@pytest.mark.slow
def test_the_matcher_finds_the_arms_of_the_independent_renderer(gpu, tmp_path):
    poses = ap.PoseSet(ap.PoseSet.default().poses[::3])
    m = ap.Matcher(CAMERA, BODY, poses=poses, working_width=640, cache_dir=tmp_path, track=False)
    scene = MeshScene(CAMERA, BODY, seed=3)
    m.set_background(scene.background)
    truth = retarget(read_bvh(HELD_OUT))[:60:12]
    errs = [ArmErrors(), ArmErrors()]
    for t in truth:
        fr = scene.render(t)
        arm_errors(errs, t, m.match_frame(fr.frame).pose_array(), BODY, CAMERA)
    for e in errs:
        assert all(e.found)
        assert np.median(e.wrist2d) < 8.0, e.wrist2d
