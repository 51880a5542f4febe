"""The graded input's batch: each region in a window of the chain's reach, and the graded windows cropped back."""

import numpy as np

from armpose_gpu.segmentation.grading import crop_windows, pack_windows
from armpose_gpu.segmentation.regions import crop_region


def test_windows_hold_the_masks_at_their_corner_and_crop_back():
    m = np.zeros((50, 60), bool)
    m[2:10, 3:8] = True  # near the image's corner: its window is clipped
    n = np.zeros((50, 60), bool)
    n[30:45, 40:58] = True
    regions = [crop_region(m, (0, 0)), crop_region(n, (0, 0))]
    windows, masks = pack_windows(regions, 4, (60, 50), dilated=False)
    assert windows.tolist() == [[0, 0, 12, 14], [36, 26, 60, 49]]
    assert masks.shape == (2, 23, 24)
    assert masks[0, 2:10, 3:8].all() and masks[0].sum() == 40
    assert masks[1, 4:19, 4:22].all() and masks[1].sum() == 15 * 18
    out = crop_windows(masks.astype(np.uint8) * 255, windows)
    assert [bbox for _, bbox in out] == [r.bbox for r in regions]
    assert crop_windows(np.zeros_like(masks, np.uint8), windows) == [None, None]
