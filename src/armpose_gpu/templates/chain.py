"""The section-2.4 operator chain's parameters and what it leaves: the radii of
dilate -> thin -> grade (the same chain grades the camera's input and the CG
model images), graded images cropped to their nonzero box, and the windows
that hold an arm's graded image.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import as_pose_array
from ..model.solids import capsules

__all__ = [
    "ChainParams",
    "GradedCrop",
    "arm_windows",
    "crop_nonzero",
    "crops_in_windows",
    "fit_working_scale",
    "REFERENCE_WIDTH",
]

REFERENCE_WIDTH = 640


@dataclass(frozen=True)
class ChainParams:
    """Radii of the section-2.4 chain in working pixels (given at 640 px, scaled with the width)."""

    dilate_radius: int
    grade_radius: int

    @classmethod
    def for_width(cls, width: int, *, dilate_px_at_640: float = 5.0, grade_px_at_640: float = 10.0) -> ChainParams:
        s = width / REFERENCE_WIDTH
        return cls(max(1, int(round(dilate_px_at_640 * s))), max(1, int(round(grade_px_at_640 * s))))

    @property
    def margin(self) -> int:
        """Pixels a graded image can reach beyond its mask."""
        return self.dilate_radius + self.grade_radius + 1


@dataclass
class GradedCrop:
    """A graded arm image cropped to its nonzero bounding box."""

    image: np.ndarray  # (h, w) uint8, empty (0, 0) when the arm is not visible
    x0: int
    y0: int

    @property
    def bbox(self) -> tuple[int, int, int, int]:
        """(x0, y0, x1, y1), x1 and y1 exclusive."""
        return (self.x0, self.y0, self.x0 + self.image.shape[1], self.y0 + self.image.shape[0])


def arm_windows(camera: Camera, body: BodyModel, poses, side: int, margin: int) -> np.ndarray:
    """Integer windows (N, 4) ``x0, y0, x1, y1`` that hold an arm's graded image.

    Conservative: every capsule end's sphere is projected with its radius
    (scaled by depth), plus ``margin``; clipped to the image. ``side`` 0 is
    the subject's left arm, 1 the right.
    """
    caps = capsules(body, as_pose_array(poses))[:, 1 + 3 * side : 4 + 3 * side]  # (N, 3, 8)
    pts = np.concatenate([caps[:, :, 0:3], caps[:, :, 4:7]], axis=1)  # (N, 6, 3)
    radii = np.concatenate([caps[:, :, 3], caps[:, :, 3]], axis=1)
    px = camera.project(pts)
    r = camera.sphere_radius_px(pts, radii) + margin
    x0 = np.floor((px[..., 0] - r).min(1))
    y0 = np.floor((px[..., 1] - r).min(1))
    x1 = np.ceil((px[..., 0] + r).max(1)) + 1
    y1 = np.ceil((px[..., 1] + r).max(1)) + 1
    w, h = camera.image_size
    win = np.stack([np.clip(x0, 0, w), np.clip(y0, 0, h), np.clip(x1, 0, w), np.clip(y1, 0, h)], axis=1)
    return win.astype(np.int64)


def fit_working_scale(camera: Camera, body: BodyModel, poses, scale: float) -> tuple[float, Camera, ChainParams]:
    """The working scale of ``camera``, lowered from ``scale`` if the arms would look too large
    for the GPU thinning kernel: (scale, the working camera, its chain's parameters).

    A camera close to the subject makes an arm's window (its image plus the
    chain's reach) larger than one workgroup's memory holds; the arms' shape
    needs no more than about 200 pixels, so the working resolution is
    reduced until every window of a sample of ``poses`` (a PoseSet) fits.
    """
    from ..gpu.bitmask import words_for
    from ..gpu.morphology import MAX_WINDOW_WORDS

    for _ in range(8):
        cam = camera if scale == 1.0 else camera.scaled(scale)
        params = ChainParams.for_width(cam.image_size[0])
        sample = poses.poses[:: max(1, len(poses) // 400)]
        worst = 0
        for side in (0, 1):
            w = arm_windows(cam, body, sample, side, params.margin)
            wh = w[:, 2:] - w[:, :2]
            worst = max(worst, int(np.max([words_for(a) * b for a, b in wh])))
        if worst <= 0.9 * MAX_WINDOW_WORDS:
            return scale, cam, params
        scale *= np.sqrt(0.8 * MAX_WINDOW_WORDS / worst)
    return scale, cam, params


def crop_nonzero(graded: np.ndarray, x0: int, y0: int) -> GradedCrop:
    """``graded`` (placed at x0, y0) cropped to the bounding box of its nonzero values."""
    ys = np.flatnonzero(graded.any(axis=1))
    if len(ys) == 0:
        return GradedCrop(np.zeros((0, 0), np.uint8), x0, y0)
    xs = np.flatnonzero(graded.any(axis=0))
    return GradedCrop(graded[ys[0] : ys[-1] + 1, xs[0] : xs[-1] + 1].copy(), x0 + int(xs[0]), y0 + int(ys[0]))


def crops_in_windows(graded: np.ndarray, win: np.ndarray) -> list[GradedCrop]:
    """:func:`crop_nonzero` of each of ``graded`` (N, h, w) cut to its window ``win[i]`` (x0, y0, x1, y1,
    placed at the batch's top left): the nonzero rows and columns of the whole batch found in two calls
    (one call per template took 0.4 s of a library's build). An item with values beyond its window (a
    window clipped at the image's edge, the batch's larger) is cut and cropped alone."""
    n, h, w = graded.shape
    wh = np.maximum(win[:, 2:] - win[:, :2], 0)
    rows, cols = graded.any(axis=2), graded.any(axis=1)  # (N, h), (N, w)
    seen = rows.any(axis=1)
    top, bottom = rows.argmax(axis=1), h - 1 - rows[:, ::-1].argmax(axis=1)
    left, right = cols.argmax(axis=1), w - 1 - cols[:, ::-1].argmax(axis=1)
    out = []
    for i in range(n):
        x0, y0 = int(win[i, 0]), int(win[i, 1])
        if seen[i] and (bottom[i] >= wh[i, 1] or right[i] >= wh[i, 0]):
            out.append(crop_nonzero(graded[i, : wh[i, 1], : wh[i, 0]], x0, y0))
        elif not seen[i]:
            out.append(GradedCrop(np.zeros((0, 0), np.uint8), x0, y0))
        else:
            t, b, lft, r = int(top[i]), int(bottom[i]), int(left[i]), int(right[i])
            out.append(GradedCrop(graded[i, t : b + 1, lft : r + 1].copy(), x0 + lft, y0 + t))
    return out
