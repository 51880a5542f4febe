"""The graded input (paper 2.3-2.4): the arms' regions packed into one batch of windows for the operator chain
(dilate -> thin -> grade, the same as the templates'), and the graded windows cropped back to their pixels."""

from __future__ import annotations

import numpy as np

from ..templates.chain import crop_nonzero
from .regions import Region

__all__ = ["crop_windows", "pack_windows"]


def pack_windows(
    regions: list[Region], margin: int, image_size: tuple[int, int], *, dilated: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Each region's bbox grown by ``margin`` (clipped to ``image_size``), and its mask in a batch.

    Returns ``windows`` (n, 4) int (x0, y0, x1, y1) and ``masks`` (n, h, w)
    bool, each region's mask (or with ``dilated`` its ``dilated`` mask) at its
    window's corner, h and w the largest window's.
    """
    iw, ih = image_size
    wins = []
    for r in regions:
        x0, y0, x1, y1 = r.bbox
        wins.append((max(x0 - margin, 0), max(y0 - margin, 0), min(x1 + margin, iw), min(y1 + margin, ih)))
    wins = np.array(wins)
    w = int((wins[:, 2] - wins[:, 0]).max())
    h = int((wins[:, 3] - wins[:, 1]).max())
    masks = np.zeros((len(regions), h, w), bool)
    for j, r in enumerate(regions):
        ox, oy = r.bbox[0] - wins[j, 0], r.bbox[1] - wins[j, 1]
        masks[j, oy : oy + r.mask.shape[0], ox : ox + r.mask.shape[1]] = r.dilated if dilated else r.mask
    return wins, masks


def crop_windows(graded: np.ndarray, windows: np.ndarray) -> list[tuple[np.ndarray, tuple] | None]:
    """Each graded window (n, h, w) cropped to its nonzero pixels: (image, bbox in image pixels), None if empty."""
    out: list = []
    for j in range(len(windows)):
        ww, wh = windows[j, 2] - windows[j, 0], windows[j, 3] - windows[j, 1]
        g = graded[j, :wh, :ww]
        crop = crop_nonzero(g, int(windows[j, 0]), int(windows[j, 1]))
        out.append((crop.image, crop.bbox) if crop.image.size else None)
    return out
