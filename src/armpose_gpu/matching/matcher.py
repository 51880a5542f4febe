"""The public entry point: ``Matcher(camera, body).match_frame(frame) -> FrameResult`` (DESIGN.md).

Per frame: segmentation (host) and grading (GPU) of both arms; the eq.(3)-(7)
prefilter (host, vectorised over the library); eq.(2) for every candidate of
both arms in one dispatch; the best template's pose, or the previous frame's
refined pose when tracking finds it still good; refinement (paper 2.6), each
iteration one batched submit. ``backend="numpy"`` runs the same algorithm on
the NumPy reference kernels.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from .._checks import check_backend, check_image
from ..backend import make_backend
from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import ARM, JointLimits, arm_mask, forward_kinematics
from ..poses.poseset import PoseSet
from ..segmentation import BackgroundModel, SegmentationConfig, Segmenter
from ..templates.chain import fit_working_scale
from ..templates.library import TemplateLibrary
from ..templates.renderer import ModelImageRenderer
from .config import MatchConfig
from .refinement import Refiner
from .result import ArmResult, Estimate, FrameResult, frame_result
from .scorers import PoseScorer
from .search import search_templates
from .tracking import rescore_templates, score_previous

__all__ = ["Matcher", "FrameResult", "ArmResult", "match_frame", "set_background", "default_matcher"]


class Matcher:
    """Estimates both arms' joint angles from frames of one calibrated camera.

    Parameters
    ----------
    camera : Camera, world metres -> pixels of the full frame
    body : BodyModel of the subject
    backend : "wgpu" (default) or "numpy" (the same algorithm on the reference kernels)
    refine : run the section-2.6 refinement
    track : start from the previous frame's pose when it still scores well
    poses : PoseSet of the templates (default: the shipped CMU pose set)
    working_width : processing width in pixels (default 640, or the frame's width if smaller)
    config, segmentation : thresholds (MatchConfig, SegmentationConfig)
    prefilter : False scores every template (exhaustive search)
    cache_dir : where template libraries are cached
    """

    def __init__(
        self,
        camera: Camera,
        body: BodyModel | None = None,
        *,
        backend: str = "wgpu",
        refine: bool = True,
        track: bool = True,
        poses: PoseSet | None = None,
        working_width: int | None = 640,
        config: MatchConfig | None = None,
        segmentation: SegmentationConfig | None = None,
        prefilter: bool = True,
        cache_dir: str | Path | None = None,
        limits: JointLimits | None = None,
        progress=None,
        gpu=None,
    ) -> None:
        if not isinstance(camera, Camera):
            raise ValueError(f"camera must be an armpose_gpu.Camera, got {type(camera).__name__}")
        if body is not None and not isinstance(body, BodyModel):
            raise ValueError(f"body must be an armpose_gpu.BodyModel, got {type(body).__name__}")
        check_backend(backend)
        if working_width is not None and (int(working_width) != working_width or working_width < 64):
            raise ValueError(f"working_width must be an integer >= 64, got {working_width}")
        self.camera = camera
        self.body = body or BodyModel()
        self.backend = backend
        self.refine = bool(refine)
        self.track = bool(track)
        self.poses = poses or PoseSet.default()
        self.working_width = working_width
        self.config = config or MatchConfig()
        self.segmentation_config = segmentation
        self.use_prefilter = bool(prefilter)
        self.cache_dir = cache_dir
        self.limits = limits or JointLimits()
        self._progress = progress
        self._gpu = gpu
        self._ready = False
        self._previous: np.ndarray | None = None
        self._frame_index = 0
        self.library: TemplateLibrary | None = None
        self._last_segmentation = None
        self.library_path: Path | None = None
        self.library_built = False  # whether the library was rendered (not found in the cache)
        if camera.image_size is not None:
            self._setup(camera.image_size)

    # -- set-up ----------------------------------------------------------------------------------
    def _setup(self, frame_size: tuple[int, int]) -> None:
        full = (
            self.camera
            if self.camera.image_size == tuple(frame_size)
            else Camera(self.camera.C, image_size=frame_size, distortion=self.camera.distortion)
        )
        width = frame_size[0] if self.working_width is None else min(self.working_width, frame_size[0])
        self.frame_size = tuple(frame_size)
        self._frame_camera = full  # the frame as given (with the lens); the pipeline works in the ideal camera
        # a lens: each frame (and the background) is undistorted once by the camera's remap table, and
        # the templates, segmentation and refinement see the ideal pinhole C (the library's key is C alone)
        self._lens = full if full.has_distortion else None
        if self._lens is not None:
            self._lens.undistort_maps()  # made once, here
        self.scale, self.work_camera, params = fit_working_scale(
            full.undistorted(), self.body, self.poses, width / frame_size[0]
        )
        # one backend for every stage: on the GPU one device, one silhouette kernel and one chain
        backend = make_backend(self.backend, self._gpu)
        self.library, self.library_path, self.library_built = TemplateLibrary.load_or_build(
            self.work_camera,
            self.body,
            self.poses,
            params=params,
            cache_dir=self.cache_dir,
            backend=backend,
            progress=self._progress,
        )
        self.segmenter = Segmenter(
            self.work_camera, self.body, config=self.segmentation_config, params=params, backend=backend
        )
        # the inputs at the working resolution, shared by the template search, tracking and refinement
        self.scoring = backend.scoring(self.library)
        self.scorer = PoseScorer(ModelImageRenderer(self.work_camera, self.body, params, backend=backend), self.scoring)
        # section 2.6: the refinement's scorers and schedule (bones, or silhouettes coarse to fine)
        self.refiner = None
        if self.refine:
            self.refiner = Refiner(
                backend,
                self.work_camera,
                self.body,
                params,
                self.config,
                self.limits,
                scorer=self.scorer,
                segmenter=self.segmenter,
            )
        # the tracked pose is scored as the refinement will score it
        self.track_scorer = self.refiner.scorer if self.refiner is not None else self.scorer
        self._ready = True

    @property
    def frame_camera(self) -> Camera:
        """The camera of the frames as given (their size, with the lens); None before the first background.

        The pipeline itself works in the ideal (undistorted) camera at the working resolution."""
        return self._frame_camera if self._ready else None

    @property
    def last_segmentation(self):
        """The :class:`~armpose_gpu.segmentation.segmenter.Segmentation` of the last frame (None before one):
        the regions the arms were found in, in the ideal camera's working pixels (the overlay maps them)."""
        return self._last_segmentation

    def set_background(self, background) -> None:
        """The scene without the subject: (H, W, 3) uint8 BGR, a list of such frames (median), or a BackgroundModel."""
        bg = background if isinstance(background, BackgroundModel) else BackgroundModel(background)
        if not self._ready:
            self._setup(bg.size)
        elif bg.size != self.frame_size:
            raise ValueError(
                f"background is {bg.size[0]}x{bg.size[1]} but the camera is calibrated for "
                f"{self.frame_size[0]}x{self.frame_size[1]}; use frames of the calibrated size"
            )
        if self._lens is not None:
            bg = bg.undistorted(self._lens)
        self.segmenter.set_background(bg)
        self._previous = None

    def reset_tracking(self) -> None:
        """Forget the previous frame (call between unrelated videos)."""
        self._previous = None

    # -- per frame -----------------------------------------------------------------------------------
    def match_frame(self, frame) -> FrameResult:
        """Both arms' joint angles in ``frame`` ((H, W, 3) uint8 BGR, the background's size)."""
        t0 = time.perf_counter()
        if not self._ready or self.segmenter.background is None:
            raise ValueError("no background set: call matcher.set_background(frame_without_subject) first")
        check_image(frame, "frame", size=self.frame_size)
        if self._lens is not None:
            frame = self._lens.undistort_image(frame)  # the segmentation is in the ideal camera's pixels
        seg = self.segmenter.segment(frame)
        self._last_segmentation = seg  # for overlays: the extracted regions
        previous = self._previous if self.track else None
        split = False
        if previous is not None:
            # both arms in one region (hands together, arms crossed): split it by the previous pose
            split = self.segmenter.split_merged(seg, self._project(previous))
        first = None
        if not split and self.segmenter.split_merged_at_shoulders(seg):
            # no pose to split by: a first split at the shoulders, a first estimate from it, and
            # the split drawn again by that estimate's links for the estimate that is kept
            first = self._estimate(seg.arms, None)
            self.segmenter.split_merged(seg, self._project(first.pose))
            previous = first.pose
        t1 = time.perf_counter()
        est = self._estimate(seg.arms, previous)
        if first is not None:
            est.source = [f if s == "tracking" else s for s, f in zip(est.source, first.source)]
            est.timings = {k: v + first.timings[k] for k, v in est.timings.items()}
        result = frame_result(est, seg.arms, self.body, self._frame_camera)
        found = [a.usable for a in seg.arms]
        if any(found):
            prev = self._previous if self._previous is not None else est.pose
            self._previous = np.where(arm_mask(*found), est.pose, prev)
        t5 = time.perf_counter()
        result.timings = {
            "segment_ms": (t1 - t0) * 1e3 - (first.total_ms if first is not None else 0.0),
            **{k: v for k, v in seg.timings.items()},
            **est.timings,
            "total_ms": (t5 - t0) * 1e3,
        }
        result.frame_index = self._frame_index
        self._frame_index += 1
        return result

    def _project(self, pose: np.ndarray) -> np.ndarray:
        """(2, 4, 2) joints of ``pose`` in working pixels."""
        return self.work_camera.project(forward_kinematics(self.body, pose)[0])

    def _estimate(self, inputs, previous: np.ndarray | None) -> Estimate:
        """Tracking, the template search (eq.3-7, eq.2) and the refinement of the usable arms of ``inputs``.

        ``previous``: a pose to track from (the previous frame's), or None to search only.
        """
        t1 = time.perf_counter()
        self.scoring.set_inputs(inputs)  # the template search, tracking and refinement score through it
        found = [a.usable for a in inputs]  # found, or merged and separable
        pose = (
            previous.copy()
            if previous is not None
            else (self._previous.copy() if self._previous is not None else self.poses.poses[0].copy())
        )
        scores = np.ones(2)
        template_scores: list = [None, None]
        source: list = [None, None]
        search = [s for s in (0, 1) if found[s]]
        # tracking: the previous refined pose, scored against this frame
        if previous is not None and search:
            for s, sc in score_previous(self.track_scorer, previous, search).items():
                scores[s] = sc
                if sc <= self.config.track_score:
                    search.remove(s)
                    source[s] = "tracking"
                    template_scores[s] = float(sc)
        t2 = time.perf_counter()
        best, counts = search_templates(
            self.library, self.scoring, search, inputs, self.config, use_prefilter=self.use_prefilter
        )
        t3 = time.perf_counter()
        tracked = [s for s in search if best[s] is not None and source[s] is None and previous is not None]
        compare = {}
        if self.refiner is not None and self.refiner.with_bones and tracked:
            # the tracked pose was scored with bones: so is the best template before they compete
            rows = [self.library.poses[self.library.pose_index[best[s][0]]] for s in tracked]
            compare = rescore_templates(self.track_scorer, previous, tracked, rows)
        for s in search:
            if best[s] is None:
                continue
            t, sc = best[s]
            template_scores[s] = sc
            if source[s] is None and (previous is None or compare.get(s, sc) <= scores[s]):
                pose[ARM[s]] = self.library.poses[self.library.pose_index[t], ARM[s]]
                scores[s] = sc
                source[s] = "template"
            elif source[s] is None:
                source[s] = "tracking"
        iterations = np.zeros(2, dtype=int)
        if self.refiner is not None and any(found):
            pose, scores, iterations = self.refiner.refine(pose, scores, found, inputs)
        t4 = time.perf_counter()
        timings = {"tracking_ms": (t2 - t1) * 1e3, "match_ms": (t3 - t2) * 1e3, "refine_ms": (t4 - t3) * 1e3}
        return Estimate(pose, scores, template_scores, source, counts, iterations, timings, (t4 - t1) * 1e3)


# -- the module-level call on a default matcher -------------------------------------------------------
_DEFAULT: Matcher | None = None


def default_matcher() -> Matcher:
    """The matcher behind :func:`match_frame`: the scene's front camera for the frame size, default body."""
    return _DEFAULT


def set_background(background, *, camera: Camera | None = None, body: BodyModel | None = None, **options) -> Matcher:
    """Make the default matcher for frames of the background's size and set its background.

    Without ``camera`` the default front camera of :mod:`armpose_gpu.eval.scene`
    (2.2 m in front of the subject) is assumed; pass your calibrated camera.
    """
    global _DEFAULT
    from ..camera import default_camera

    bg = background if isinstance(background, BackgroundModel) else BackgroundModel(background)
    cam = camera or default_camera(bg.size)
    _DEFAULT = Matcher(cam, body, **options)
    _DEFAULT.set_background(bg)
    return _DEFAULT


def match_frame(frame) -> FrameResult:
    """``Matcher.match_frame`` on the default matcher (see :func:`set_background`)."""
    if _DEFAULT is None:
        raise ValueError(
            "no default matcher: call armpose_gpu.set_background(frame_without_subject[, camera=...]) first"
        )
    return _DEFAULT.match_frame(frame)
