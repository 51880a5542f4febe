"""The refinement's two scorers, one interface: eq.(2) of poses against the current inputs.

* :class:`PoseScorer` renders, thins and grades each pose's arm like the
  templates (the silhouette model; tracking and refinement with
  ``refine_model="silhouette"``);
* :class:`BoneScorer` draws each pose's bone directly (:mod:`armpose_gpu.matching.bone`,
  refinement's fast model, the default).

Both have ``set_inputs(arms)`` and ``score(poses, sides) -> (N,)``, and score
through a :class:`~armpose_gpu.backend.Scoring` (the inputs where the backend
keeps them): scorers that share one share their inputs, set once.
"""

from __future__ import annotations

import numpy as np

from .._checks import check_working_camera
from ..backend import Backend, Scoring, as_scoring, make_backend
from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import as_pose_array
from ..templates.renderer import ModelImageRenderer
from .bone import bone_boxes, bone_segments, link_visibility

__all__ = ["PoseScorer", "BoneScorer", "gpu_loops"]


class PoseScorer:
    """Renders, grades and scores (eq.2) arm images of poses against the current inputs.

    ``scoring``: a :class:`~armpose_gpu.backend.Scoring` of the renderer's backend (on the
    GPU, silhouette -> thin -> grade -> score in one submit that reads back only the
    scores), a :class:`~armpose_gpu.gpu.score.ScoreKernel` (wrapped in one), or None
    (a new one of the renderer's backend).
    """

    def __init__(self, renderer: ModelImageRenderer, scoring: Scoring | None = None) -> None:
        self.renderer = renderer
        self.scoring = as_scoring(scoring, renderer.backend)

    def set_inputs(self, arms) -> None:
        self.scoring.set_inputs(arms)

    def score(self, poses, sides) -> np.ndarray:
        """eq.(2) of arm ``sides[i]`` rendered in ``poses[i]`` against that arm's input (N,)."""
        p = as_pose_array(poses)
        sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(p),))
        return self.scoring.rendered(self.renderer, p, sides)


class BoneScorer:
    """eq.(2) of poses' drawn bones against the current inputs; the PoseScorer interface.

    ``scoring``: a :class:`~armpose_gpu.backend.Scoring` (on the GPU one dispatch per
    call), or None for a new one of ``backend`` (a Backend or its name); ``kernel``: a
    :class:`~armpose_gpu.gpu.score.ScoreKernel` to score on, the same as ``scoring``
    wrapping it.
    """

    def __init__(
        self,
        camera: Camera,
        body: BodyModel,
        radius: int,
        *,
        backend: str | Backend = "wgpu",
        kernel=None,
        scoring: Scoring | None = None,
        occlusion: bool = True,
        gpu=None,
    ) -> None:
        check_working_camera(camera)
        if scoring is None and kernel is None:
            scoring = make_backend(backend, gpu).scoring()
        self.scoring = as_scoring(scoring if scoring is not None else kernel, None)
        self.camera = camera
        self.body = body
        self.radius = int(radius)
        self.occlusion = bool(occlusion)
        self._held = None

    def set_inputs(self, arms) -> None:
        self.scoring.set_inputs(arms)

    # the refinement's iterations in one submit (gpu.refine_loop) where the scoring is a GPU kernel's;
    # False: every iteration from the host (refinement.refine), the loop's reference
    gpu_loop = True

    def refine_on_gpu(self, pose, found, config, limits, tracked=(False, False)):
        """``refinement.refine`` of the ``found`` arms of ``pose`` from scratch, every iteration on the
        GPU in one submit (:class:`~armpose_gpu.gpu.refine_loop.RefineLoop`); None where the scoring is
        not a GPU kernel's (then the host refines)."""
        loop = self.gpu_refine_loop() if self.gpu_loop else None
        if loop is None:
            return None
        return loop.run(pose, found, self.start_visibility(pose), config, limits, self.radius, tracked)

    def start_visibility(self, pose) -> np.ndarray | None:
        """(2, 3, 2) what hides each arm of ``pose`` (10,), as :meth:`hold_visibility` holds it; None
        without occlusion."""
        return self.start_visibilities(pose)[0]

    def start_visibilities(self, poses) -> list:
        """:meth:`start_visibility` of each of ``poses`` (P, 10), in one cast (the rays' NumPy calls,
        about 0.5 ms a cast of one pose on the 2-core VM, are its cost); a list of P (2, 3, 2) or Nones."""
        p = as_pose_array(poses)
        if not self.occlusion:
            return [None] * len(p)
        both = link_visibility(self.camera, self.body, np.repeat(p, 2, axis=0), np.tile([0, 1], len(p)))
        return list(both.reshape(len(p), 2, 3, 2))

    def gpu_refine_loop(self):
        """The :class:`~armpose_gpu.gpu.refine_loop.RefineLoop` of this scorer's kernel (made and warmed
        up on the first call), or None where the scoring is not a GPU kernel's."""
        kernel = getattr(self.scoring, "kernel", None)
        if not hasattr(kernel, "encode_bones_table"):
            return None
        if getattr(self, "_loop", None) is None:
            from ..gpu.refine_loop import RefineLoop

            self._loop = RefineLoop(kernel, self.camera, self.body)
        return self._loop

    def hold_visibility(self, pose) -> None:
        """Score every pose of an arm with the visible stretches of that arm in ``pose`` (10,),
        until ``hold_visibility(None)``. A refinement's perturbations move an arm by a few
        degrees: computing its occlusion once per frame instead of per pose saves ~1 ms a call."""
        if pose is None or not self.occlusion:
            self._held = None
            return
        self._held = self.start_visibility(pose)

    def score(self, poses, sides) -> np.ndarray:
        """eq.(2) (N,) of arm ``sides[i]``'s bone in ``poses[i]`` against that arm's input."""
        return self.scoring.bones(*self.bones(poses, sides))

    def bones(self, poses, sides) -> tuple:
        """The drawn bones of ``poses`` (host work): (segments, boxes, sides, radius) for
        ``Scoring.bones``, or for :meth:`~armpose_gpu.backend.Backend.bones_of_views`."""
        p = as_pose_array(poses)
        sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (len(p),))
        visible = None
        if self.occlusion and self._held is not None:
            visible = self._held[sides]
        seg = bone_segments(self.camera, self.body, p, sides, occlusion=self.occlusion, visible=visible)
        boxes = bone_boxes(seg, self.radius, self.camera.image_size)
        return seg, boxes, sides, self.radius


def gpu_loops(scorers: list) -> list | None:
    """The GPU refinement loops of ``scorers`` (one per view, :meth:`BoneScorer.gpu_refine_loop`), or
    None where one cannot refine on the GPU or they are on different devices (then the host refines)."""
    loops = [s.gpu_refine_loop() if getattr(s, "gpu_loop", False) else None for s in scorers]
    if not loops or any(loop is None for loop in loops) or len({id(loop.device) for loop in loops}) > 1:
        return None
    return loops
