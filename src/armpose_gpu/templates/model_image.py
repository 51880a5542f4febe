"""CG model images of one arm, graded (paper 2.2 and 2.4), for batches of poses.

For each (pose, arm): the arm's window is found on the host from the
projected capsules, the silhouette kernel renders the arm's visible skin in
that window as a bitmask, and dilate -> thin -> grade turn it into the
graded "bone" image; each result is cropped to the bounding box of its
nonzero values. ``backend="wgpu"`` runs the whole batch in one submit;
``backend="numpy"`` runs the reference kernels (the oracle).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._checks import check_backend, check_working_camera
from ..model.body import BodyModel
from ..camera.camera import Camera
from ..model.pose import as_pose_array
from ..model.solids import Label, capsules

__all__ = ["ChainParams", "GradedCrop", "arm_windows", "crop_nonzero", "ModelImageRenderer", "PoseScorer"]

REFERENCE_WIDTH = 640


@dataclass(frozen=True)
class ChainParams:
    """Radii of the section-2.4 chain in working pixels (given at 640 px, scaled with the width)."""

    dilate_radius: int
    grade_radius: int

    @classmethod
    def for_width(cls, width: int, *, dilate_px_at_640: float = 5.0, grade_px_at_640: float = 10.0) -> "ChainParams":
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


def crop_nonzero(graded: np.ndarray, x0: int, y0: int) -> GradedCrop:
    """``graded`` (placed at x0, y0) cropped to the bounding box of its nonzero values."""
    ys = np.flatnonzero(graded.any(axis=1))
    if len(ys) == 0:
        return GradedCrop(np.zeros((0, 0), np.uint8), x0, y0)
    xs = np.flatnonzero(graded.any(axis=0))
    return GradedCrop(graded[ys[0] : ys[-1] + 1, xs[0] : xs[-1] + 1].copy(), x0 + int(xs[0]), y0 + int(ys[0]))


class ModelImageRenderer:
    """Graded model images of arms for batches of poses, on the GPU or in NumPy.

    ``camera`` is the working-resolution camera (with ``image_size``).
    """

    def __init__(self, camera: Camera, body: BodyModel, params: ChainParams | None = None, *, backend: str = "wgpu", gpu=None):
        check_working_camera(camera)
        check_backend(backend)
        self.camera = camera
        self.body = body
        self.params = params or ChainParams.for_width(camera.image_size[0])
        self.backend = backend
        if backend == "wgpu":
            from ..gpu.morphology import GradedChain
            from ..gpu.silhouette import SilhouetteKernel

            self.silhouette = SilhouetteKernel(gpu)
            self.chain = GradedChain(self.silhouette.gpu)

    def windows(self, poses, side: int) -> np.ndarray:
        return arm_windows(self.camera, self.body, poses, side, self.params.margin)

    def render(self, poses, sides) -> list[GradedCrop]:
        """Graded crops of arm ``sides[i]`` (0 left, 1 right) in ``poses[i]``.

        All (pose, arm) pairs are rendered in windows of one size (the largest
        of the batch), in one GPU submit.
        """
        p = as_pose_array(poses)
        sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(p),))
        win = np.empty((len(p), 4), dtype=np.int64)
        for s in (0, 1):
            sel = sides == s
            if sel.any():
                win[sel] = self.windows(p[sel], s)
        size = np.maximum(win[:, 2:] - win[:, :2], 1).max(axis=0)
        w, h = int(size[0]), int(size[1])
        labels = np.where(sides == 0, int(Label.LEFT), int(Label.RIGHT))
        graded = self._render_windows(p, labels, win[:, :2], w, h)
        out = []
        for i in range(len(p)):
            x0, y0, x1, y1 = win[i]
            g = graded[i, : max(y1 - y0, 0), : max(x1 - x0, 0)]
            out.append(crop_nonzero(g, int(x0), int(y0)))
        return out

    def _render_windows(self, poses, labels, offsets, w: int, h: int) -> np.ndarray:
        pr = self.params
        if self.backend == "numpy":
            from ..reference.morphology import graded_chain
            from ..reference.silhouette import render_labels

            lab = render_labels(self.camera, self.body, poses, size=(w, h), offsets=offsets)
            masks = lab == labels[:, None, None]
            return graded_chain(masks, pr.dilate_radius, pr.grade_radius)
        enc = self.silhouette.device.create_command_encoder()
        n, _ = self.silhouette.encode(enc, self.camera, self.body, poses, size=(w, h), offsets=offsets, mask_labels=labels)
        buf, nbytes, stride = self.chain.encode(enc, self.silhouette.labels, width=w, height=h, n=n,
                                                dilate_radius=pr.dilate_radius, grade_radius=pr.grade_radius)
        rb = self.chain.readback
        rb.prepare(nbytes)
        rb.copy(enc, buf.buffer, nbytes)
        self.silhouette.device.queue.submit([enc.finish()])
        return np.frombuffer(rb.read(nbytes), np.uint8).reshape(n, h, stride * 4)[:, :, :w]


class PoseScorer:
    """Renders, grades and scores (eq.2) arm images of poses against the current inputs.

    The GPU path records silhouette -> thin -> grade -> score into one submit
    and reads back only the scores (refinement and tracking); the NumPy path
    uses the reference kernels.
    """

    def __init__(self, renderer: ModelImageRenderer, score_kernel=None) -> None:
        self.renderer = renderer
        self.kernel = score_kernel
        self._inputs = None

    def set_inputs(self, arms) -> None:
        self._inputs = arms
        if self.kernel is not None:
            self.kernel.set_inputs(arms)

    def score(self, poses, sides) -> np.ndarray:
        """eq.(2) of arm ``sides[i]`` rendered in ``poses[i]`` against that arm's input (N,)."""
        from ..reference.score import cross_term, eq2

        r = self.renderer
        p = as_pose_array(poses)
        sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(p),))
        if r.backend == "numpy" or self.kernel is None:
            crops = r.render(p, sides)
            out = np.empty(len(p))
            for i, c in enumerate(crops):
                a = self._inputs[sides[i]]
                m2 = float(np.sum(c.image.astype(np.float64) ** 2))
                cross = cross_term(a.graded, a.bbox, c.image, c.bbox) if c.image.size and a.graded is not None else 0.0
                out[i] = eq2(cross, a.sum_p2 if a.graded is not None else 0.0, m2)
            return out
        win = np.empty((len(p), 4), dtype=np.int64)
        for s in (0, 1):
            sel = sides == s
            if sel.any():
                win[sel] = r.windows(p[sel], s)
        # a batch renders at its largest window: when the two arms' windows differ much,
        # one submit per arm is cheaper (1.6x less work measured at 640x480); when they are
        # alike or small, one submit saves the per-submit overhead
        wh = np.maximum(win[:, 2:] - win[:, :2], 1)
        padded = len(p) * np.prod(wh.max(axis=0))
        split = sum((sides == s).sum() * np.prod(wh[sides == s].max(axis=0)) for s in (0, 1) if (sides == s).any())
        if padded <= 1.25 * split + 20000:
            return self._score_gpu(p, sides, win)
        out = np.empty(len(p))
        for s in (0, 1):
            sel = np.flatnonzero(sides == s)
            if len(sel):
                out[sel] = self._score_gpu(p[sel], sides[sel], win[sel])
        return out

    def _score_gpu(self, p: np.ndarray, sides: np.ndarray, win: np.ndarray) -> np.ndarray:
        r = self.renderer
        size = np.maximum(win[:, 2:] - win[:, :2], 1).max(axis=0)
        w, h = int(size[0]), int(size[1])
        labels = np.where(sides == 0, int(Label.LEFT), int(Label.RIGHT))
        pr = r.params
        enc = r.silhouette.device.create_command_encoder()
        n, _ = r.silhouette.encode(enc, r.camera, r.body, p, size=(w, h), offsets=win[:, :2], mask_labels=labels)
        buf, _, qwords = r.chain.encode(enc, r.silhouette.labels, width=w, height=h, n=n,
                                        dilate_radius=pr.dilate_radius, grade_radius=pr.grade_radius)
        # the window's pixels beyond its own (smaller) extent are still inside the image
        # and hold only this arm's bone, so scoring the padded window is exact
        nbytes = self.kernel.encode_windows(enc, buf, win[:, :2], sides, width=w, height=h, qwords=qwords)
        rb = self.kernel.readback
        rb.prepare(nbytes)
        rb.copy(enc, self.kernel.scores.buffer, nbytes)
        r.silhouette.device.queue.submit([enc.finish()])
        return np.frombuffer(rb.read(nbytes), np.float32).astype(np.float64)
