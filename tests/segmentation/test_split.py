"""Both arms in one region, split in two: by a pose's links, or grown from the shoulders."""

import numpy as np
from synthetic_regions import SIZE, box, projected_body, region

from armpose_gpu.segmentation import ArmInput, Segmentation, Status
from armpose_gpu.segmentation.split import (
    grow_from_shoulders,
    labels_by_links,
    merged_region,
    split_merged,
    split_merged_at_shoulders,
    use_split,
)

VIEW = projected_body()  # shoulders near (366, 240) left and (273, 240) right
BAR = box(275, 245, 365, 265)  # the forearms across the chest from shoulder to shoulder, below the face


def outline(parts):
    """A stand-in for the graded chain: each part's mask as 255s at its bbox."""
    return [None if p is None else (p.mask.astype(np.uint8) * 255, p.bbox) for p in parts]


def merged(mask):
    r = region(mask)
    arms = [ArmInput(side=s, status=Status.MERGED, region=r) for s in range(2)]
    return Segmentation(arms[0], arms[1], None, mask, [r], {})


def test_split_by_the_pose_gives_each_arm_the_pixels_nearer_its_links():
    seg = merged(BAR)
    # the left arm's links down the image right, the right arm's down the image left
    joints = np.array(
        [[[350, 240], [350, 300], [350, 340], [350, 360]], [[290, 240], [290, 300], [290, 340], [290, 360]]], float
    )
    assert split_merged(seg, joints, VIEW, outline)
    left, right = (a.region.full_mask(SIZE) for a in seg.arms)
    assert np.array_equal(left | right, BAR) and not np.any(left & right)
    assert left[:, 320:].sum() == left.sum() and right[:, :320].sum() == right.sum()  # x = 320 is as near both: left
    for a in seg.arms:
        assert a.best_effort and a.usable and a.status == Status.MERGED
        assert a.sum_p2 == float(np.sum(a.graded.astype(np.float64) ** 2)) and a.bbox == a.region.bbox
    assert seg.shared is not None and np.array_equal(seg.shared.full_mask(SIZE), BAR)


def test_labels_by_links_on_the_region_only():
    r = region(box(10, 10, 30, 20))
    joints = np.array([[[29, 0], [29, 10], [29, 20], [29, 30]], [[10, 0], [10, 10], [10, 20], [10, 30]]], float)
    labels = labels_by_links(r, joints)
    assert labels.shape == r.mask.shape and set(np.unique(labels)) == {1, 2}
    assert np.all(labels[:, 10:] == 1) and np.all(labels[:, :9] == 2)  # x >= 20 nearer x = 29; x < 19 nearer x = 10


def test_split_at_the_shoulders_grows_each_arm_from_its_shoulder():
    seg = merged(BAR)
    assert split_merged_at_shoulders(seg, VIEW, outline, 5)
    left, right = (a.region.full_mask(SIZE) for a in seg.arms)
    assert np.array_equal(left | right, BAR) and not np.any(left & right)
    mid = (VIEW.shoulder_px[0, 0] + VIEW.shoulder_px[1, 0]) / 2
    assert abs(np.nonzero(left)[1].min() - mid) <= 2 and abs(np.nonzero(right)[1].max() - mid) <= 2
    # the shared region is kept: a pose can draw the line again
    joints = np.array(
        [[[350, 240], [350, 300], [350, 340], [350, 360]], [[290, 240], [290, 300], [290, 340], [290, 360]]], float
    )
    assert split_merged(seg, joints, VIEW, outline)


def test_seeds_that_touch_give_nothing_to_grow_from():
    blob = region(box(318, 420, 321, 423))  # far below both shoulders: both nearest at one place
    assert grow_from_shoulders(blob, blob, VIEW.shoulder_px, 5.0) is None
    assert not split_merged_at_shoulders(merged(box(318, 420, 321, 423)), VIEW, outline, 5)


def test_arms_apart_or_a_part_too_small_are_not_split():
    seg = merged(BAR)
    seg.right.region = region(box(240, 250, 260, 380))
    assert merged_region(seg, VIEW) is None and not split_merged_at_shoulders(seg, VIEW, outline, 5)
    seg = merged(BAR)
    all_left = seg.left.region.mask.astype(np.uint8)
    assert not use_split(seg, seg.left.region, all_left, VIEW.min_area, outline)
    assert seg.shared is None and not seg.left.best_effort and seg.left.graded is None
    assert not use_split(seg, seg.left.region, 1 + all_left, VIEW.min_area, lambda parts: [None, None])
