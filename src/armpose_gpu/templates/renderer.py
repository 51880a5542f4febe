"""CG model images of one arm, graded (paper 2.2 and 2.4), for batches of poses.

For each (pose, arm): the arm's window is found on the host from the
projected capsules, the silhouette kernel renders the arm's visible skin in
that window as a bitmask, and dilate -> thin -> grade turn it into the
graded "bone" image; each result is cropped to the bounding box of its
nonzero values. The backend (:mod:`armpose_gpu.backend`) renders: the GPU
runs the whole batch in one submit, NumPy the reference kernels (the oracle).
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from .._checks import check_working_camera
from ..backend import Backend, make_backend
from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import as_pose_array
from ..model.solids import Label
from .chain import ChainParams, GradedCrop, arm_windows, crops_in_windows

__all__ = ["ModelImageRenderer"]


class ModelImageRenderer:
    """Graded model images of arms for batches of poses, on the GPU or in NumPy.

    ``camera`` is the working-resolution camera (with ``image_size``); ``backend``
    a :class:`~armpose_gpu.backend.Backend` or its name ("wgpu" on ``gpu``, "numpy").
    """

    def __init__(
        self,
        camera: Camera,
        body: BodyModel,
        params: ChainParams | None = None,
        *,
        backend: str | Backend = "wgpu",
        gpu=None,
    ):
        check_working_camera(camera)
        self.camera = camera
        self.body = body
        self.params = params or ChainParams.for_width(camera.image_size[0])
        self.backend = make_backend(backend, gpu)

    def windows(self, poses, side: int) -> np.ndarray:
        return arm_windows(self.camera, self.body, poses, side, self.params.margin)

    def render(self, poses, sides) -> list[GradedCrop]:
        """Graded crops of arm ``sides[i]`` (0 left, 1 right) in ``poses[i]``.

        All (pose, arm) pairs are rendered in windows of one size (the largest
        of the batch), in one GPU submit.
        """
        finish, win = self._start(poses, sides)
        return crops_in_windows(finish(), win)

    def render_batches(self, batches) -> Iterator[list[GradedCrop]]:
        """:meth:`render` of each (poses, sides) of ``batches`` in turn, the next batch submitted before
        this one is read back and cropped (the GPU is not left idle while the host works)."""
        pending = None  # (finish, windows) of the batch begun and not yet read back
        try:
            for poses, sides in batches:
                done, pending = pending, self._start(poses, sides)
                if done is not None:
                    yield crops_in_windows(done[0](), done[1])
            if pending is not None:
                done, pending = pending, None
                yield crops_in_windows(done[0](), done[1])
        finally:
            if pending is not None:  # left before the end (an error, a cancelled build): its staging freed
                try:
                    pending[0]()
                except Exception:  # noqa: BLE001 - the error that ended the loop is the one to report
                    pass

    def _start(self, poses, sides) -> tuple[Callable[[], np.ndarray], np.ndarray]:
        """:meth:`render` begun (:meth:`Backend.start_graded <armpose_gpu.backend.Backend.start_graded>`):
        the function that gives the batch's graded windows, and the windows (N, 4)."""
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
        return self.backend.start_graded(self.camera, self.body, p, labels, win[:, :2], (w, h), self.params), win
