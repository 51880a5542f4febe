"""The eq.(3)-(7) prefilter on its own, on a hand-made table of template boxes."""

import numpy as np

from armpose_gpu.matching import MatchConfig
from armpose_gpu.matching.prefilter import bbox_iou, prefilter


class BoxTable:
    """What the prefilter reads of a TemplateLibrary: per arm the visible templates' boxes."""

    image_size = (640, 480)

    def __init__(self, boxes, arms) -> None:
        self.boxes = np.asarray(boxes, dtype=np.float64)
        self.arms = np.asarray(arms)

    def prefilter_table(self, side):
        sel = np.flatnonzero(self.arms == side)
        b = self.boxes[sel]
        size = b[:, 2:] - b[:, :2]
        centre = np.stack([(b[:, 0] + b[:, 2] - 1) / 2, (b[:, 1] + b[:, 3] - 1) / 2], axis=1)
        return sel, b, np.log(np.maximum(size[:, 0] / np.maximum(size[:, 1], 1), 1e-6)), centre


def test_bbox_iou():
    box = np.array([0, 0, 10, 10])
    boxes = np.array([[0, 0, 10, 10], [5, 0, 15, 10], [20, 20, 30, 30], [0, 0, 0, 0]])
    np.testing.assert_allclose(bbox_iou(box, boxes), [1.0, 50 / 150, 0.0, 0.0])


def test_each_threshold_rejects_on_its_own():
    inp = (100, 100, 140, 200)  # 40 x 100
    boxes = [
        (100, 100, 140, 200),  # the same box: passes
        (102, 104, 142, 204),  # a few pixels off: passes
        (80, 50, 160, 250),  # eq.(3)-(4) only: the same centre and aspect, twice the size (IoU 0.25)
        (90, 110, 150, 190),  # eq.(5)-(6) only: the same centre, IoU 0.57, aspect 0.75 against 0.4
        (100, 135, 140, 235),  # eq.(7) only: the same shape, IoU 0.48, the centre 35 px away
    ]
    lib = BoxTable(boxes, [0] * 5)
    cfg = MatchConfig(min_iou=0.45, max_aspect_diff=0.45, max_centre_dist=30.0, min_candidates=1)
    sel, steps = prefilter(lib, 0, inp, cfg)
    assert sorted(sel.tolist()) == [0, 1] and steps == 0


def test_only_the_arm_asked_for_and_everything_when_disabled():
    lib = BoxTable([(0, 0, 10, 10), (0, 0, 10, 10), (300, 300, 310, 310)], [0, 1, 0])
    sel, _ = prefilter(lib, 1, (0, 0, 10, 10), MatchConfig(min_candidates=1))
    assert sel.tolist() == [1]
    sel, steps = prefilter(lib, 0, (0, 0, 10, 10), MatchConfig(), enabled=False)
    assert sel.tolist() == [0, 2] and steps == 0


def test_no_template_passing_relaxes_the_thresholds_instead_of_returning_nothing():
    lib = BoxTable([(200, 200, 260, 300), (400, 50, 420, 60)], [0, 0])
    cfg = MatchConfig(min_candidates=1)
    sel, steps = prefilter(lib, 0, (150, 180, 210, 280), cfg)  # IoU 0.09 with the first: fails at first
    assert steps >= 1 and 0 in sel.tolist()
    # relaxed to the end, every template of the arm comes back
    sel, steps = prefilter(lib, 0, (0, 0, 5, 400), MatchConfig(min_candidates=2, max_relax_steps=2))
    assert sorted(sel.tolist()) == [0, 1] and steps == 3


def test_the_centre_distance_scales_with_the_working_width():
    boxes = [(140, 100, 180, 200)]  # 40 px right of the input
    lib = BoxTable(boxes, [0])
    cfg = MatchConfig(min_iou=0.0, max_aspect_diff=10.0, max_centre_dist=30.0, min_candidates=1, max_relax_steps=0)
    assert prefilter(lib, 0, (100, 100, 140, 200), cfg)[1] == 1  # 40 px > 30 px: relaxed past the last step
    lib.image_size = (1280, 960)  # 30 px at 640 is 60 px at 1280
    assert prefilter(lib, 0, (100, 100, 140, 200), cfg)[1] == 0
