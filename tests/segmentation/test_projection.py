"""Where the body is seen: the geometry the assignment and the split measure regions against."""

import numpy as np
from synthetic_regions import SIZE, box, ellipse, projected_body, region

from armpose_gpu.segmentation import SegmentationConfig


def test_head_above_the_shoulders_and_the_left_shoulder_on_the_image_right():
    v = projected_body()
    left, right = v.shoulder_px
    assert left[0] > v.head_px[0] > right[0]  # the subject faces the camera
    assert v.head_px[1] < left[1] and left[1] == right[1]
    assert v.head_radius_px > 10 and np.all(v.reach_px > 2 * v.head_radius_px)
    assert 0.5 * v.arm_area_px < v.face_area_px < 2 * v.arm_area_px
    x0, y0, x1, y1 = v.roi
    for p in (v.head_px, left, right):
        assert x0 < p[0] < x1 and y0 < p[1] < y1
    assert v.face_mask.shape == (SIZE[1], SIZE[0]) and v.face_mask[int(v.head_px[1]), int(v.head_px[0])]


def test_reach_and_smallest_region_follow_the_config():
    v, w = projected_body(), projected_body(SegmentationConfig(reach_factor=3.2, min_area_at_640=120.0))
    assert np.all(w.reach_px > v.reach_px) and w.min_area == 2 * v.min_area == 120.0


def test_without_face_keeps_what_lies_outside_the_expected_face():
    v = projected_body()
    face = region(ellipse(*v.head_px, 20, 26))
    assert np.count_nonzero(v.outside_face(face)) == 0 and v.without_face(face) is None
    arm_and_face = ellipse(*v.head_px, 20, 26, box(360, 190, 420, 210))
    part = v.without_face(region(arm_and_face))
    assert part is not None and part.bbox[0] > v.head_px[0] and part.area < np.count_nonzero(arm_and_face)
    assert np.all(part.full_mask(SIZE) <= arm_and_face) and not np.any(part.full_mask(SIZE) & v.face_mask)
