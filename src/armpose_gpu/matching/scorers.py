"""The refinement's two scorers, one interface: eq.(2) of poses against the current inputs.

* :class:`PoseScorer` renders, thins and grades each pose's arm like the
  templates (the silhouette model; tracking and refinement with
  ``refine_model="silhouette"``);
* :class:`BoneScorer` draws each pose's bone directly (:mod:`armpose_gpu.matching.bone`,
  refinement's fast model, the default).

Both have ``set_inputs(arms)`` and ``score(poses, sides) -> (N,)``.
"""

from __future__ import annotations

import numpy as np

from .._checks import check_backend, check_working_camera
from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import as_pose_array
from ..model.solids import Label
from ..reference.bone import score_bone
from ..reference.score import sum_sq
from ..templates.renderer import ModelImageRenderer
from .bone import bone_boxes, bone_segments, link_visibility

__all__ = ["PoseScorer", "BoneScorer"]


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
                m2 = sum_sq(c.image)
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
        data = self.kernel.readback.submit_and_read(enc, self.kernel.scores, nbytes)
        return np.frombuffer(data, np.float32).astype(np.float64)


class BoneScorer:
    """eq.(2) of poses' drawn bones against the current inputs; the PoseScorer interface.

    ``kernel`` a :class:`~armpose_gpu.gpu.score.ScoreKernel` (GPU, one dispatch per
    call) or None (the NumPy reference).
    """

    def __init__(self, camera: Camera, body: BodyModel, radius: int, *, backend: str = "wgpu", kernel=None,
                 occlusion: bool = True) -> None:
        check_working_camera(camera)
        check_backend(backend)
        if backend == "wgpu" and kernel is None:
            raise ValueError("the wgpu backend needs a ScoreKernel")
        self.camera = camera
        self.body = body
        self.radius = int(radius)
        self.occlusion = bool(occlusion)
        self._held = None
        self.kernel = kernel if backend == "wgpu" else None
        self._inputs = None

    def set_inputs(self, arms) -> None:
        self._inputs = arms
        if self.kernel is not None:
            self.kernel.set_inputs(arms)

    def hold_visibility(self, pose) -> None:
        """Score every pose of an arm with the visible stretches of that arm in ``pose`` (10,),
        until ``hold_visibility(None)``. A refinement's perturbations move an arm by a few
        degrees: computing its occlusion once per frame instead of per pose saves ~1 ms a call."""
        if pose is None or not self.occlusion:
            self._held = None
            return
        row = as_pose_array(pose)
        self._held = link_visibility(self.camera, self.body, np.repeat(row, 2, axis=0), np.array([0, 1]))

    def score(self, poses, sides) -> np.ndarray:
        """eq.(2) (N,) of arm ``sides[i]``'s bone in ``poses[i]`` against that arm's input."""
        p = as_pose_array(poses)
        sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(p),))
        visible = None
        if self.occlusion and self._held is not None:
            visible = self._held[sides]
        seg = bone_segments(self.camera, self.body, p, sides, occlusion=self.occlusion, visible=visible)
        boxes = bone_boxes(seg, self.radius, self.camera.image_size)
        if self.kernel is not None:
            return self.kernel.score_bones(seg, boxes, sides, self.radius).astype(np.float64)
        out = np.empty(len(p))
        for i in range(len(p)):
            a = self._inputs[sides[i]]
            out[i] = score_bone(a.graded, a.bbox, a.sum_p2 if a.graded is not None else 0.0, seg[i], boxes[i], self.radius)
        return out
