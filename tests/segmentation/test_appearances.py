"""Every look of eval/appearance on both renderers (the package's capsules and the independent mesh body):
the arms are found and their masks match the truth; a shirt of the skin's colour is low contrast, and the
matcher then says so instead of placing arms (issue 17)."""

import sys
from pathlib import Path

import numpy as np
import pytest

import armpose_gpu as ap
from armpose_gpu.camera.camera import default_camera
from armpose_gpu.eval.appearance import APPEARANCES, LOW_CONTRAST
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.model.pose import forward_kinematics
from armpose_gpu.model.solids import Label
from armpose_gpu.poses.mocap import read_bvh, retarget
from armpose_gpu.segmentation import Segmenter, Status

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "tools"))
from mesh_scene import MeshScene  # noqa: E402

SIZE = (640, 480)
CAMERA = default_camera(SIZE)
BODY = ap.BodyModel()
HELD_OUT = Path(ap.__file__).parent / "data" / "demo_heldout.bvh"
RENDERERS = {"capsule": SceneRenderer, "mesh": MeshScene}


@pytest.fixture(scope="module")
def poses():
    """Two frames of held-out motion with both arms apart from the body and each other."""
    clip = retarget(read_bvh(HELD_OUT))
    return clip[[0, 120]]


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return np.count_nonzero(a & b) / max(np.count_nonzero(a | b), 1)


@pytest.mark.parametrize("renderer", RENDERERS)
@pytest.mark.parametrize("look", sorted(APPEARANCES))
def test_the_arms_are_segmented_in_every_look(gpu, poses, renderer, look):
    scene = RENDERERS[renderer](CAMERA, BODY, appearance=APPEARANCES[look], seed=5)
    seg = Segmenter(CAMERA, BODY)
    seg.set_background(scene.background)
    for pose in poses:
        fr = scene.render(pose)
        s = seg.segment(fr.frame)
        if look in LOW_CONTRAST:
            assert s.left.status == s.right.status == Status.LOW_CONTRAST, (look, s.thresholds)
            assert s.thresholds["low_contrast"] and not s.left.usable and not s.right.usable
            continue
        assert not s.thresholds["low_contrast"], s.thresholds
        for arm, label in zip(s.arms, (Label.LEFT, Label.RIGHT)):
            assert arm.status == Status.FOUND, (look, renderer, arm.side, arm.status)
            truth = fr.labels == label
            assert iou(arm.region.full_mask(SIZE), truth) > 0.88, (look, renderer, arm.side)
        assert np.count_nonzero(s.skin & (fr.labels == Label.SHIRT)) < 0.02 * np.count_nonzero(
            fr.labels == Label.SHIRT
        )  # the shirt is not skin


@pytest.fixture(scope="module")
def matcher(gpu, tmp_path_factory):
    poses = ap.PoseSet(ap.PoseSet.default().poses[::3])
    return ap.Matcher(CAMERA, BODY, poses=poses, working_width=320, cache_dir=tmp_path_factory.mktemp("cache"))


def wrist_errors(matcher, poses, look: str) -> np.ndarray:
    """(frames, 2) wrist 2D errors of the matcher on the mesh body in ``look``; NaN where not found."""
    scene = MeshScene(CAMERA, BODY, appearance=APPEARANCES[look], seed=6)
    matcher.set_background(scene.background)
    out = []
    for pose in poses:
        r = matcher.match_frame(scene.render(pose).frame)
        truth = CAMERA.project(forward_kinematics(BODY, pose[None])[0])  # (2, 4, 2)
        out.append(
            [np.linalg.norm(a.joints2d["wrist"] - truth[s, 2]) if a.found else np.nan for s, a in enumerate(r.arms)]
        )
    return np.array(out)


@pytest.fixture(scope="module")
def paper_errors(matcher, poses):
    return wrist_errors(matcher, poses, "paper")


@pytest.mark.parametrize("look", ["grey_shirt_dark_skin", "shirt_striped", "warm_light", "skin_very_dark"])
def test_the_matcher_places_the_arms_in_ordinary_clothes_as_in_the_black_shirt(matcher, poses, paper_errors, look):
    errors = wrist_errors(matcher, poses, look)
    assert not np.isnan(errors).any() and not np.isnan(paper_errors).any()
    # issue 17's bound: at most 1.3x the black shirt's (one of these frames is hard in any look: 23-27 px)
    assert np.median(errors) <= 1.3 * np.median(paper_errors) + 0.5, (look, errors, paper_errors)
    assert np.mean(errors) <= 1.3 * np.mean(paper_errors), (look, errors, paper_errors)


def test_a_shirt_of_the_skins_colour_gives_low_contrast_not_arms(matcher, poses):
    scene = MeshScene(CAMERA, BODY, appearance=APPEARANCES["shirt_skin"], seed=7)
    matcher.set_background(scene.background)
    for pose in poses:
        r = matcher.match_frame(scene.render(pose).frame)
        for arm in (r.left, r.right):
            assert arm.status == "low_contrast" and not arm.found and arm.confidence == 0.0
            assert arm.joints2d == {} and arm.shoulder_quat is None
        assert r.to_dict()["left"]["status"] == "low_contrast"
    assert matcher.last_segmentation.thresholds["colour_confusion"] > ap.SegmentationConfig().low_contrast_confusion
