"""One calibrated camera of a matcher: what a view owns between the frame and the scores.

A :class:`View` holds its camera (with the lens) sized to the frames, the
ideal camera at the working resolution, its template library (cached per
camera), its segmenter with the background, and the scorers whose
:class:`~armpose_gpu.backend.Scoring` holds this view's graded inputs. A matcher
has one view per camera; with one camera the view is the whole of today's
pipeline.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .._checks import check_image
from ..backend import Backend
from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import JointLimits, forward_kinematics
from ..poses.poseset import PoseSet
from ..segmentation import BackgroundModel, SegmentationConfig, Segmenter
from ..segmentation.segmenter import grade_views
from ..templates.chain import fit_working_scale
from ..templates.library import TemplateLibrary
from ..templates.renderer import ModelImageRenderer
from .config import MatchConfig
from .refinement import Refiner
from .scorers import PoseScorer

__all__ = ["View", "segment_views"]


class View:
    """The per-camera stages of a matcher, set up for frames of ``frame_size`` (w, h)."""

    def __init__(
        self,
        camera: Camera,
        frame_size: tuple[int, int],
        body: BodyModel,
        poses: PoseSet,
        backend: Backend,
        *,
        working_width: int | None,
        config: MatchConfig,
        segmentation: SegmentationConfig | None,
        refine: bool,
        limits: JointLimits,
        cache_dir: str | Path | None,
        progress=None,
    ) -> None:
        full = (
            camera
            if camera.image_size == tuple(frame_size)
            else Camera(camera.C, image_size=frame_size, distortion=camera.distortion)
        )
        width = frame_size[0] if working_width is None else min(working_width, frame_size[0])
        self.body = body
        self.frame_size = tuple(frame_size)
        self.frame_camera = full  # the frame as given (with the lens); the pipeline works in the ideal camera
        # a lens: each frame (and the background) is undistorted once by the camera's remap table, and
        # the templates, segmentation and refinement see the ideal pinhole C (the library's key is C alone)
        self.lens = full if full.has_distortion else None
        if self.lens is not None:
            self.lens.undistort_maps()  # made once, here
        self.scale, self.work_camera, params = fit_working_scale(full.undistorted(), body, poses, width / frame_size[0])
        self.library, self.library_path, self.library_built = TemplateLibrary.load_or_build(
            self.work_camera,
            body,
            poses,
            params=params,
            cache_dir=cache_dir,
            backend=backend,
            progress=progress,
        )
        self.segmenter = Segmenter(self.work_camera, body, config=segmentation, params=params, backend=backend)
        # the inputs at the working resolution, shared by the template search, tracking and refinement
        self.scoring = backend.scoring(self.library)
        self.scorer = PoseScorer(ModelImageRenderer(self.work_camera, body, params, backend=backend), self.scoring)
        # section 2.6: the refinement's scorers and schedule (bones, or silhouettes coarse to fine)
        self.refiner = None
        if refine:
            self.refiner = Refiner(
                backend, self.work_camera, body, params, config, limits, scorer=self.scorer, segmenter=self.segmenter
            )
        # the tracked pose is scored as the refinement will score it
        self.track_scorer = self.refiner.scorer if self.refiner is not None else self.scorer
        # both arms in one region: matched together on it (drawn bones, as the refinement's)
        self.joint = None
        if refine and config.joint and config.refine_model == "bone":
            from .joint import JointStage

            self.joint = JointStage(self, backend, config, limits)
        # an arm on the face: matched again with the face in the model (one camera)
        self.face = None
        if refine and config.face and config.refine_model == "bone":
            from .face import FaceStage

            self.face = FaceStage(self, backend, config, limits)
        self.last_segmentation = None

    def set_background(self, background) -> None:
        """This camera's scene without the subject (a frame, frames to take the median of, or a BackgroundModel)."""
        bg = background if isinstance(background, BackgroundModel) else BackgroundModel(background)
        if bg.size != self.frame_size:
            raise ValueError(
                f"background is {bg.size[0]}x{bg.size[1]} but the camera is calibrated for "
                f"{self.frame_size[0]}x{self.frame_size[1]}; use frames of the calibrated size"
            )
        if self.lens is not None:
            bg = bg.undistorted(self.lens)
        self.segmenter.set_background(bg)

    def segment(self, frame: np.ndarray, name: str = "frame"):
        """The segmentation of this camera's ``frame`` (checked, and undistorted through the lens)."""
        return segment_views([self], [(frame, name)])[0]

    def prepare(self, frame: np.ndarray, name: str = "frame"):
        """:meth:`Segmenter.prepare <armpose_gpu.segmentation.segmenter.Segmenter.prepare>` of this
        camera's ``frame`` (checked, and undistorted through the lens): all but the grading."""
        check_image(frame, name, size=self.frame_size)
        if self.lens is not None:
            frame = self.lens.undistort_image(frame)  # the segmentation is in the ideal camera's pixels
        return self.segmenter.prepare(frame)

    def observe(self, frame: np.ndarray, name: str = "frame") -> None:
        """Let the segmentation learn from ``frame`` (its colours) without matching it."""
        check_image(frame, name, size=self.frame_size)
        if self.lens is not None:
            frame = self.lens.undistort_image(frame)
        self.segmenter.observe(frame)

    def visible_fraction(self, pose: np.ndarray) -> np.ndarray:
        """(2,) per arm the fraction of its bone (upper arm's skin, forearm, hand; by their lengths in the
        world) that the model shows in this view, unhidden by the torso, the head or the other arm."""
        return self._fractions(np.repeat(np.asarray(pose, dtype=np.float64)[None], 2, axis=0), np.array([0, 1]))

    def visible_fractions(self, poses: np.ndarray, side: int) -> np.ndarray:
        """(N,) :meth:`visible_fraction` of arm ``side`` in each of ``poses`` (N, 10), in one cast."""
        poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
        return self._fractions(poses, np.full(len(poses), int(side)))

    def _fractions(self, rows: np.ndarray, sides: np.ndarray) -> np.ndarray:
        """(N,) the visible fraction of arm ``sides[i]``'s bone in ``rows[i]``."""
        from .bone import link_visibility, link_weights

        stretch = link_visibility(self.work_camera, self.body, rows, sides)  # (N, 3, 2)
        seen = np.nan_to_num(stretch[..., 1] - stretch[..., 0], nan=0.0)  # (N, 3)
        w = link_weights(self.body)
        return seen @ w / w.sum()

    def project(self, pose: np.ndarray) -> np.ndarray:
        """(2, 4, 2) joints of ``pose`` in this view's working pixels."""
        return self.work_camera.project(forward_kinematics(self.body, pose)[0])


def segment_views(views: list, frames: list, pending: list | None = None) -> list:
    """The segmentation of each view's frame (``frames[v]``: (frame, name for errors)), the arms of
    all views graded in one batch (:func:`~armpose_gpu.segmentation.segmenter.grade_views`, one
    submit on the GPU). ``pending``: the views' frames already prepared (:meth:`View.prepare`)."""
    pending = pending if pending is not None else [v.prepare(f, name) for v, (f, name) in zip(views, frames)]
    graded = grade_views([v.segmenter for v in views], pending)
    segs = []
    for view, pend, (crops, ms) in zip(views, pending, graded):
        seg = view.segmenter.finish(pend, crops, ms)
        view.last_segmentation = seg  # for overlays: the extracted regions
        segs.append(seg)
    return segs
