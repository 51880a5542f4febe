"""Labeling: connected regions after the paper's expansion, each with its own skin, bbox, centre and area."""

import numpy as np

from armpose_gpu.reference.morphology import dilate
from armpose_gpu.segmentation.regions import chain_disk, crop_region, half_resolution, label_regions


def skin(shape=(100, 120)):
    return np.zeros(shape, np.uint8)


def test_blobs_apart_are_regions_and_fragments_close_by_join():
    s = skin()
    s[10:30, 10:20] = 1  # a blob
    s[10:30, 24:30] = 1  # a fragment 4 px away: joined by the expansion (radius 5)
    s[60:80, 80:100] = 1  # another blob
    s[90:92, 5:7] = 1  # a speck: dropped
    regions = label_regions(s, chain_disk(5), 60)
    assert len(regions) == 2
    a, b = sorted(regions, key=lambda r: r.cog[0])
    assert a.area == 20 * 10 + 20 * 6 and b.area == 400
    assert np.allclose(b.cog, [89.5, 69.5])
    assert np.array_equal(
        a.full_mask((120, 100)), s.astype(bool) & (np.arange(120) < 40)[None, :] & (np.arange(100) < 50)[:, None]
    )
    # the expanded mask is the chain's dilation of the region's skin, over the same bbox
    x0, y0, x1, y1 = b.bbox
    assert np.array_equal(dilate(b.full_mask((120, 100)), 5)[y0:y1, x0:x1], b.dilated)
    assert label_regions(skin(), chain_disk(5), 60) == []


def test_chain_disk_is_the_digital_disk():
    d = chain_disk(2)
    assert d.shape == (5, 5) and d.sum() == 13 and d[0, 2] == 1 and d[0, 1] == 0


def test_distance_to_the_nearest_skin_pixel():
    m = np.zeros((40, 40), bool)
    m[10:20, 10:30] = True
    r = crop_region(m, (100, 200))
    assert r.bbox == (110, 210, 130, 220) and r.area == 200 and np.allclose(r.cog, [119.5, 214.5])
    assert r.distance_to(np.array([115.0, 215.0])) == 0.0
    ys, xs = np.nonzero(m)
    for p in ([100.0, 200.0], [140.0, 215.0], [120.0, 230.3]):
        brute = np.min(np.hypot(xs + 100 - p[0], ys + 200 - p[1]))
        assert r.distance_to(np.array(p)) == np.float64(brute)


def test_half_resolution():
    m = np.zeros((40, 40), bool)
    m[10:20, 10:30] = True
    half = half_resolution(crop_region(m, (0, 0)))
    assert half.bbox == (5, 5, 15, 10) and half.area == 50 and half.mask.all()
    speck = crop_region(np.eye(2, dtype=bool), (7, 7))  # half of each 2x2 block or less
    empty = half_resolution(speck)
    assert empty.area == 0 and empty.bbox == (3, 3, 4, 4)
