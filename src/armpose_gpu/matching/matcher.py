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
from collections.abc import Iterable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor, wait
from pathlib import Path

import numpy as np

from .._checks import check_backend, check_image
from ..backend import make_backend
from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import ARM, JointLimits, arm_mask
from ..poses.poseset import PoseSet
from ..segmentation import BackgroundModel, SegmentationConfig
from .config import MatchConfig
from .joint_views import improve_views
from .multiview import CombinedScorer, prefer_hidden, refine_from_starts, search_views, view_scores
from .result import ArmResult, Estimate, FrameResult, frame_result, views_result
from .search import best_of, search_templates
from .tracking import rescore_templates, score_previous, track_and_search, track_threshold
from .view import View, segment_views

__all__ = ["Matcher", "FrameResult", "ArmResult", "match_frame", "set_background", "default_matcher"]


class Matcher:
    """Estimates both arms' joint angles from frames of one or several calibrated cameras.

    Parameters
    ----------
    camera : Camera (world metres -> pixels of the full frame), or a sequence of Cameras
        calibrated in one world frame: synchronised frames, one per camera, view 0 first
    body : BodyModel of the subject
    backend : "wgpu" (default) or "numpy" (the same algorithm on the reference kernels)
    refine : run the section-2.6 refinement
    track : start from the previous frame's pose when it still scores well
    poses : PoseSet of the templates (default: the shipped CMU pose set)
    working_width : processing width in pixels (default 640, or the frame's width if smaller)
    config, segmentation : thresholds (MatchConfig, SegmentationConfig)
    prefilter : False scores every template (exhaustive search)
    cache_dir : where template libraries are cached (one per camera)
    """

    def __init__(
        self,
        camera: Camera | Sequence[Camera],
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
        cameras = _check_cameras(camera)
        if body is not None and not isinstance(body, BodyModel):
            raise ValueError(f"body must be an armpose_gpu.BodyModel, got {type(body).__name__}")
        check_backend(backend)
        if working_width is not None and (int(working_width) != working_width or working_width < 64):
            raise ValueError(f"working_width must be an integer >= 64, got {working_width}")
        self.cameras = cameras
        self.camera = cameras[0]
        self.multiview = not isinstance(camera, Camera)  # frames and backgrounds come as one per camera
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
        self._tracking_held = True  # every arm was tracked in the last frame that tracked (a guess, no result)
        self._frame_index = 0
        self._view_pool: ThreadPoolExecutor | None = None  # several cameras: the views after the first prepared there
        self.views: list[View] = []
        if all(c.image_size is not None for c in cameras):
            self._setup([c.image_size for c in cameras])

    # -- set-up ----------------------------------------------------------------------------------
    def _setup(self, frame_sizes: list) -> None:
        # one backend for every stage and view: on the GPU one device, one silhouette kernel and one chain
        backend = make_backend(self.backend, self._gpu)
        self._backend = backend
        self.views = [
            View(
                camera,
                size,
                self.body,
                self.poses,
                backend,
                working_width=self.working_width,
                config=self.config,
                segmentation=self.segmentation_config,
                refine=self.refine,
                limits=self.limits,
                cache_dir=self.cache_dir,
                progress=self._progress,
            )
            for camera, size in zip(self.cameras, frame_sizes)
        ]
        self._ready = True

    # view 0's stages, as a one-camera matcher has always shown them
    library = property(lambda self: self.views[0].library if self.views else None)
    library_path = property(lambda self: self.views[0].library_path if self.views else None)
    library_built = property(lambda self: any(v.library_built for v in self.views))
    segmenter = property(lambda self: self.views[0].segmenter)
    scoring = property(lambda self: self.views[0].scoring)
    scorer = property(lambda self: self.views[0].scorer)
    refiner = property(lambda self: self.views[0].refiner)
    track_scorer = property(lambda self: self.views[0].track_scorer)
    work_camera = property(lambda self: self.views[0].work_camera)
    scale = property(lambda self: self.views[0].scale)
    frame_size = property(lambda self: self.views[0].frame_size)

    @property
    def frame_camera(self) -> Camera:
        """The camera of view 0's frames as given (their size, with the lens); None before the first background.

        The pipeline itself works in the ideal (undistorted) camera at the working resolution."""
        return self.views[0].frame_camera if self._ready else None

    @property
    def frame_cameras(self) -> list:
        """:attr:`frame_camera` of every view (empty before the first background)."""
        return [v.frame_camera for v in self.views]

    @property
    def last_segmentation(self):
        """The :class:`~armpose_gpu.segmentation.Segmentation` of view 0's last frame (None before one):
        the regions the arms were found in, in the ideal camera's working pixels (the overlay maps them)."""
        return self.views[0].last_segmentation if self.views else None

    def set_background(self, background) -> None:
        """The scene without the subject: (H, W, 3) uint8 BGR, a list of such frames (median), or a
        BackgroundModel; with several cameras a list of those, one per camera in the cameras' order."""
        if self.multiview:
            if not isinstance(background, (list, tuple)) or len(background) != len(self.cameras):
                n = len(background) if isinstance(background, (list, tuple)) else 1
                raise ValueError(
                    f"{len(self.cameras)} cameras need {len(self.cameras)} backgrounds, one per camera "
                    f"in the cameras' order; got {n}"
                )
            bgs = [b if isinstance(b, BackgroundModel) else BackgroundModel(b) for b in background]
        else:
            bgs = [background if isinstance(background, BackgroundModel) else BackgroundModel(background)]
        if not self._ready:
            self._setup([b.size for b in bgs])
        for view, bg in zip(self.views, bgs):
            view.set_background(bg)
        self._previous = None

    def reset_tracking(self) -> None:
        """Forget the previous frame and the colours learnt from the frames (call between unrelated videos)."""
        self._previous = None
        for view in self.views:
            view.segmenter.reset_scene()

    def _tracking_state(self):
        """What this matcher carries from one frame to the next besides what the last
        :attr:`scene_memory` frames set (the colours learnt): the previous pose (10,), or None.

        With it and the frame index, :meth:`_resume` puts a matcher where another one was, once it has
        seen (:meth:`_observe`) the frames before, so that ``armpose-gpu batch`` can match a video in
        chunks with exactly the results of one run."""
        return None if self._previous is None else self._previous.copy()

    def _resume(self, state, frame_index: int) -> None:
        """Continue as a matcher whose :meth:`_tracking_state` was ``state``, at frame ``frame_index``,
        with no colours learnt yet (a run's start; :meth:`_observe` the frames before to learn them)."""
        self._previous = None if state is None else np.array(state, dtype=np.float64)
        self._frame_index = int(frame_index)
        for view in self.views:
            view.segmenter.reset_scene()

    @property
    def scene_memory(self) -> int:
        """How many frames (the current one included) a frame's segmentation depends on: the colour
        models learn from the last ones, and after this many frames depend on nothing older."""
        return max((v.segmenter.scene_memory for v in self.views), default=1)

    def _observe(self, frame) -> None:
        """Learn from ``frame`` (one per camera) what matching it would teach the segmentation (the
        colours), without matching it or changing the tracking state."""
        self._check_ready()
        for view, (f, name) in zip(self.views, self._frames(frame)):
            view.observe(f, name)

    # -- per frame -----------------------------------------------------------------------------------
    def match_frame(self, frame) -> FrameResult:
        """Both arms' joint angles in ``frame`` ((H, W, 3) uint8 BGR, the background's size); with
        several cameras a list of synchronised frames, one per camera in the cameras' order."""
        t0 = time.perf_counter()
        self._check_ready()
        return self._match_prepared(self._prepare(frame), t0)

    def match_frames(self, frames: Iterable) -> Iterator[FrameResult]:
        """:meth:`match_frame` of each frame of ``frames`` (an iterable of what match_frame takes), in
        order, with the same results: while one frame is matched, the next is read and prepared (its
        segmentation up to the grading: skin, regions, assignment) on a second thread.

        The next frame is read before a frame's result is given, so where frames arrive live a result
        comes a frame later. Leaving the loop early leaves the matcher one frame further on than the
        results given (its colour and background models have seen the frame read ahead).
        """
        self._check_ready()
        it = iter(frames)

        def prepare_next():
            try:
                frame = next(it)
            except StopIteration:
                return None
            t0 = time.perf_counter()
            pending = self._prepare(frame)
            return pending, time.perf_counter() - t0

        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="armpose-prepare") as pool:
            ahead = pool.submit(prepare_next)
            while True:
                got = ahead.result()  # a bad frame's error is raised here, in its turn
                if got is None:
                    return
                ahead = pool.submit(prepare_next)
                pending, prepare_s = got
                # the frame's timings count its preparation, as match_frame's do
                yield self._match_prepared(pending, time.perf_counter() - prepare_s)

    def _prepare(self, frame) -> list:
        """Each view's frame prepared (:meth:`View.prepare`: its segmentation up to the grading). With
        several cameras every frame is checked first, then the views after the first are prepared on
        worker threads beside the first (OpenCV and NumPy release the GIL there; each view's segmenter,
        its colour models and its working background are its own). The results are those of one view
        after another; the stage timings of the views (``skin_ms``, ``regions_ms``) add up each one's
        own time, which may exceed the wall time the frame spent in them."""
        frames = self._frames(frame)
        if len(frames) == 1:
            return [self.views[0].prepare(*frames[0])]
        for view, (f, name) in zip(self.views, frames):
            check_image(f, name, size=view.frame_size)  # a bad frame changes no view's models
        if self._view_pool is None:
            self._view_pool = ThreadPoolExecutor(max_workers=len(frames) - 1, thread_name_prefix="armpose-view")
        ahead = [self._view_pool.submit(v.prepare, f, name) for v, (f, name) in zip(self.views[1:], frames[1:])]
        try:
            first = self.views[0].prepare(*frames[0])
        finally:
            wait(ahead)  # every view done before the frame ends, even where one fails (the first's error first)
        return [first, *(a.result() for a in ahead)]

    def _check_ready(self) -> None:
        if not self._ready or any(v.segmenter.background is None for v in self.views):
            raise ValueError("no background set: call matcher.set_background(frame_without_subject) first")

    def _match_prepared(self, pending: list, t0: float) -> FrameResult:
        """The rest of :meth:`match_frame` once every view's frame is prepared (``pending``, one per view);
        ``t0``: when the frame's work began (its timings run from it)."""
        segs = segment_views(self.views, None, pending)  # every view's arms graded in one submit
        previous = self._previous if self.track else None
        # both arms in one region (hands together, arms crossed): split it by the previous pose, or, with
        # no pose to split by, first at the shoulders, then again by a first estimate's links
        split = [
            previous is not None and view.segmenter.split_merged(seg, view.project(previous))
            for view, seg in zip(self.views, segs)
        ]
        at_shoulders = [
            not done and view.segmenter.split_merged_at_shoulders(seg)
            for view, seg, done in zip(self.views, segs, split)
        ]
        first = None
        if any(at_shoulders):
            first = self._estimate([seg.arms for seg in segs], None)
            for view, seg, again in zip(self.views, segs, at_shoulders):
                if again:
                    view.segmenter.split_merged(seg, view.project(first.pose))
            previous = first.pose
        t1 = time.perf_counter()
        inputs = [seg.arms for seg in segs]
        est = self._estimate(inputs, previous)
        if first is not None:
            est.source = [f if s == "tracking" else s for s, f in zip(est.source, first.source)]
            est.timings = {k: v + first.timings[k] for k, v in est.timings.items()}
        self._match_jointly(est, segs, inputs, previous)
        self._match_face(est, segs, inputs, previous)
        visible = np.max([v.visible_fraction(est.pose) for v in self.views], axis=0)
        if len(self.views) == 1:
            result = frame_result(est, inputs[0], self.body, self.views[0].frame_camera, visible)
        else:
            scores = view_scores(self.views, est.pose, inputs, backend=self._backend)
            for v, sc in est.shared_scores.items():  # both arms matched together on that view's region
                scores[v] = [sc, sc]
            result = views_result(est, inputs, self.body, self.frame_cameras, scores, visible)
        found = [any(inp[s].usable for inp in inputs) for s in (0, 1)]
        if any(found):
            prev = self._previous if self._previous is not None else est.pose
            self._previous = np.where(arm_mask(*found), est.pose, prev)
        t5 = time.perf_counter()
        seg_timings = {}
        for seg in segs:  # with several views, the sum over the views
            for k, v in seg.timings.items():
                seg_timings[k] = seg_timings.get(k, 0.0) + v
        result.timings = {
            "segment_ms": (t1 - t0) * 1e3 - (first.total_ms if first is not None else 0.0),
            **seg_timings,
            **est.timings,
            "total_ms": (t5 - t0) * 1e3,
        }
        result.frame_index = self._frame_index
        self._frame_index += 1
        return result

    def _match_jointly(self, est, segs, inputs, previous) -> None:
        """Both arms in one region: the two arms matched together on it (matching.joint), with several
        views over every view (matching.joint_views), in place of the per-arm estimate (whose joint
        score the result never exceeds)."""
        view = self.views[0]
        if len(self.views) > 1:
            if view.joint is None:
                return
            sees = np.array([[a.usable for a in inp] for inp in inputs])
            got = improve_views(
                self.views,
                segs,
                inputs,
                sees,
                est.pose,
                previous,
                self.config,
                self.limits,
                self._backend,
                use_prefilter=self.use_prefilter,
            )
        elif view.joint is None or not view.joint.applies(segs[0], inputs[0]):
            return
        else:
            got = view.joint.improve(est.pose, previous, segs[0], inputs[0], use_prefilter=self.use_prefilter)
        if got is None:
            return
        pose, score, iterations, ms = got[:4]
        if len(got) > 4:
            est.shared_scores = got[4]
        est.pose = pose
        est.scores = np.array([score, score])
        est.iterations = est.iterations + iterations
        est.timings["joint_ms"] = ms

    def _match_face(self, est, segs, inputs, previous) -> None:
        """One camera, an arm on the face: that arm matched again with the face in the model
        (matching.face), in place of its per-arm estimate (a finalist: the arm kept scores by that model
        at most the tie band above the best finalist's)."""
        view = self.views[0]
        if len(self.views) > 1 or view.face is None or not view.face.applies(segs[0], inputs[0]):
            return
        got = view.face.improve(est.pose, previous, segs[0], inputs[0], use_prefilter=self.use_prefilter)
        if got is None:
            return
        pose, s, score, iterations, ms = got
        est.pose = pose
        est.scores = np.array(est.scores, dtype=np.float64)
        est.scores[s] = score
        est.iterations = est.iterations + iterations
        est.timings["face_ms"] = ms

    def _frames(self, frame) -> list:
        """(frame, name for errors) per view, the count checked against the cameras."""
        if not self.multiview:
            return [(frame, "frame")]
        if not isinstance(frame, (list, tuple)) or len(frame) != len(self.views):
            n = len(frame) if isinstance(frame, (list, tuple)) else 1
            raise ValueError(
                f"{len(self.views)} cameras need {len(self.views)} synchronised frames, one per camera in the "
                f"cameras' order; got {n}"
            )
        return [(f, f"frame of camera {v}") for v, f in enumerate(frame)]

    def _project(self, pose: np.ndarray) -> np.ndarray:
        """(2, 4, 2) joints of ``pose`` in view 0's working pixels."""
        return self.views[0].project(pose)

    def _estimate(self, inputs: list, previous: np.ndarray | None) -> Estimate:
        """Tracking, the template search (eq.3-7, eq.2) and the refinement of the usable arms of
        ``inputs`` (one list of arm inputs per view).

        ``previous``: a pose to track from (the previous frame's), or None to search only.
        """
        t1 = time.perf_counter()
        for view, inp in zip(self.views, inputs):
            view.scoring.set_inputs(inp)  # the template search, tracking and refinement score through it
        # (V, 2): the views whose input of an arm counts, found or merged and separable (leaving out a
        # merged view when another found the arm measured worse: 4.9 against 4.7 degrees median, p90
        # 15.6 against 13.7, on 90 two-view frames)
        sees = np.array([[a.usable for a in inp] for inp in inputs])
        found = list(sees.any(axis=0))
        one = len(self.views) == 1
        view = self.views[0]
        track_scorer = (
            view.track_scorer if one else CombinedScorer([v.track_scorer for v in self.views], sees, self._backend)
        )
        pose = (
            previous.copy()
            if previous is not None
            else (self._previous.copy() if self._previous is not None else self.poses.poses[0].copy())
        )
        scores = np.ones(2)
        template_scores: list = [None, None]
        source: list = [None, None]
        search = [s for s in (0, 1) if found[s]]
        # tracking: the previous refined pose, scored against this frame. On the GPU with drawn bones in
        # one submit with the template search (of the arms tracking does not keep) and the refinement
        # of the previous pose (the frame's refinement where every arm is tracked)
        fused = None
        if previous is not None and search and self.refine and self.config.refine_model == "bone":
            fused = track_and_search(
                self.views,
                [v.track_scorer for v in self.views],
                previous,
                sees,
                search,
                inputs,
                self.config,
                self.limits,
                use_prefilter=self.use_prefilter,
                # the refinement in the same submit where tracking held last time, else the search: each
                # left out where it would do no work
                expect_tracked=self._tracking_held,
            )
        if fused is not None:
            tracking = {s: (fused.start[s], fused.tracked[s]) for s in search}
            self._tracking_held = bool(all(fused.tracked[s] for s in search))
        elif previous is not None and search:
            tracking = {
                s: (sc, sc <= track_threshold(self.config, sees[:, s].sum()))
                for s, sc in score_previous(track_scorer, previous, search).items()
            }
        else:
            tracking = {}
        for s, (sc, kept) in tracking.items():
            scores[s] = sc
            # several views: the mean over the views must pass track_score / views, i.e. their sum
            # track_score (measured on 75 frames of two views: elbow 3.4 against 3.9 degrees median)
            if kept:
                search.remove(s)
                source[s] = "tracking"
                template_scores[s] = float(sc)
        t2 = time.perf_counter()
        first = None if fused is None or fused.jobs is None else (fused.jobs, fused.scores)
        if one:
            if first is not None:
                jobs, job_scores = first
                best, counts = (
                    best_of(jobs[0][1], jobs[0][2], job_scores[0], keep=search) if jobs else ([None, None], [0, 0])
                )
            else:
                best, counts = search_templates(
                    view.library, view.scoring, search, inputs[0], self.config, use_prefilter=self.use_prefilter
                )
            best_pose = [None if b is None else (int(view.library.pose_index[b[0]]), b[1]) for b in best]
        else:
            best_pose, counts, starts = search_views(
                self.views,
                sees,
                search,
                inputs,
                self.config,
                use_prefilter=self.use_prefilter,
                backend=self._backend,
                first=first,
            )
        t3 = time.perf_counter()
        tracked = [s for s in search if best_pose[s] is not None and source[s] is None and previous is not None]
        compare = {}
        if self.refine and self.config.refine_model == "bone" and tracked:
            # the tracked pose was scored with bones: so is the best template before they compete
            rows = [view.library.poses[best_pose[s][0]] for s in tracked]
            compare = rescore_templates(track_scorer, previous, tracked, rows)
        for s in search:
            if best_pose[s] is None:
                continue
            k, sc = best_pose[s]
            template_scores[s] = sc
            if source[s] is None and (previous is None or compare.get(s, sc) <= scores[s]):
                pose[ARM[s]] = view.library.poses[k, ARM[s]]
                scores[s] = sc
                source[s] = "template"
            elif source[s] is None:
                source[s] = "tracking"
        iterations = np.zeros(2, dtype=int)
        refined, refined_views = None, None
        if fused is not None and "template" not in source and np.all(fused.refined[2][found] > 0):
            # no arm took a template, so the start is the previous pose, and the shared submit refined it
            # (it does where it kept every arm and the refinement was recorded; else every arm stopped
            # there with 0 iterations and is refined below, from the same start)
            refined = tuple(np.array(x) for x in fused.refined)
            refined_views = fused.refined_views
        if self.refine and any(found):
            if one:
                if refined is not None:
                    pose, scores, iterations = refined
                else:
                    tracked = [src == "tracking" for src in source]
                    pose, scores, iterations = view.refiner.refine(pose, scores, found, inputs[0], tracked)
            else:
                pose, scores, iterations = refine_from_starts(
                    self.views,
                    sees,
                    pose,
                    scores,
                    inputs,
                    self.config,
                    self._backend,
                    starts,
                    source,
                    refined=refined,
                    refined_views=refined_views,
                )
                if self.config.refine_model == "bone":
                    pose, scores, extra = prefer_hidden(
                        self.views, sees, pose, scores, inputs, self.config, self._backend
                    )
                    iterations = iterations + extra
        t4 = time.perf_counter()
        timings = {"tracking_ms": (t2 - t1) * 1e3, "match_ms": (t3 - t2) * 1e3, "refine_ms": (t4 - t3) * 1e3}
        return Estimate(pose, scores, template_scores, source, counts, iterations, timings, (t4 - t1) * 1e3)


def _check_cameras(camera) -> list:
    """The cameras of a matcher as a list: one Camera, or a non-empty sequence of them."""
    if isinstance(camera, Camera):
        return [camera]
    if isinstance(camera, (list, tuple)) and camera and all(isinstance(c, Camera) for c in camera):
        return list(camera)
    if isinstance(camera, (list, tuple)):
        bad = [type(c).__name__ for c in camera if not isinstance(c, Camera)]
        what = "an empty list" if not camera else f"a list holding {', '.join(sorted(set(bad)))}"
        raise ValueError(f"camera must be an armpose_gpu.Camera or a list of Cameras (one per view), got {what}")
    raise ValueError(f"camera must be an armpose_gpu.Camera or a list of Cameras, got {type(camera).__name__}")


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
