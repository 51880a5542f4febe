"""Extracting the face and both arms from the camera image (paper 2.3-2.4): the stage's steps in order.

The skin (face, forearms, hands, the lower upper arms) is what differs from
the background and looks like skin rather than like the clothes. Per frame,
at the working resolution, :class:`Segmenter` runs:

1. skin (:mod:`.skin`, :mod:`.colour`): the foreground is where a channel
   lies more than ``diff_threshold`` outside the background's local range
   (default: from the background's noise statistics), after a gain and
   offset fitted to the frame; what lies apart from the torso and face is
   dropped. The skin is the foreground whose colour the subject's skin model
   (learnt from the face) explains better than the clothes model (learnt
   from the torso), or, with ``SegmentationConfig.paper()``, the paper's:
   the foreground brighter than Otsu's threshold, for a black shirt. A 3x3
   median against salt noise, a closing against holes. When skin and
   clothes cannot be told apart, both arms are LOW_CONTRAST and nothing
   further runs;
2. regions (:mod:`.regions`): the paper's expansion by ``dilate_radius`` (5 px
   at 640) joins fragments that noise split; connected components (OpenCV)
   give each region's bounding box, centre of gravity and area; small ones
   are dropped;
3. assignment (:mod:`.assignment`): the camera and the body model say where
   the head and the shoulders project (:mod:`.projection`). The face is the
   region at the head; an arm is the region whose skin comes closest to its
   shoulder within the reach of the sleeve's end. A region that is the best
   for both shoulders is both arms MERGED; a face region holding more than a
   face, reaching toward a shoulder, is that arm MERGED with the face; no
   region near a shoulder is MISSING;
4. MERGED arms are split for a best effort (:mod:`.split`): by the face's
   expected pixels, by a pose's projected links (``split_merged``), or, with
   no pose yet, grown from the shoulders inside the region
   (``split_merged_at_shoulders``);
5. graded input (:mod:`.grading`): each arm's mask goes through the same
   dilate -> thin -> grade chain as the templates (GPU kernels, or their
   NumPy references), all arms in one batch.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from .._checks import check_backend, check_image, check_working_camera
from ..backend import make_backend
from ..camera.camera import Camera
from ..model.body import BodyModel
from ..templates.chain import ChainParams
from . import split
from .assignment import Assignment, assign_regions, take_face_away
from .background import BackgroundModel, estimate_noise_sigma
from .config import SegmentationConfig, Status
from .grading import crop_windows, pack_windows
from .projection import ProjectedBody
from .regions import ArmInput, Region, Segmentation, chain_disk, half_resolution, label_regions
from .skin import SkinModel

# Segmenter, and the names this module held before the stage was split into modules (still importable here)
__all__ = [
    "BackgroundModel",
    "SegmentationConfig",
    "Status",
    "Region",
    "ArmInput",
    "Segmentation",
    "Segmenter",
    "PendingSegmentation",
    "GradePlan",
    "grade_views",
    "estimate_noise_sigma",
]


def _projected(name: str) -> property:
    """A read-only attribute of :class:`~.projection.ProjectedBody`, on the segmenter."""
    return property(lambda self: getattr(self.projected, name), doc=f"``ProjectedBody.{name}`` of the working camera.")


def _arm_input(
    side: int, status: Status, region: Region | None, best_effort: bool, graded: tuple[np.ndarray, tuple] | None
) -> ArmInput:
    """One arm of a segmented frame; a FOUND arm whose region grades to nothing is MISSING."""
    a = ArmInput(side=side, status=status, region=region, best_effort=best_effort)
    if graded is not None:
        a.set_graded(graded)
    elif a.status == Status.FOUND:
        a.status = Status.MISSING
    else:
        a.best_effort = False
    return a


@dataclass
class PendingSegmentation:
    """A frame prepared by :meth:`Segmenter.prepare`, its arms not graded yet (``done``: the whole
    segmentation already, when nothing is left to grade)."""

    done: Segmentation | None = None
    assignment: Assignment | None = None
    arm_regions: list = field(default_factory=lambda: [None, None])
    best_effort: list = field(default_factory=lambda: [False, False])
    skin: np.ndarray | None = None
    regions: list = field(default_factory=list)
    thresholds: dict = field(default_factory=dict)
    timings: dict = field(default_factory=dict)


@dataclass
class GradePlan:
    """The masks :meth:`Segmenter.grade` sends through the chain: ``n`` regions, those at ``todo``
    packed into ``windows`` (k, 4) and ``masks`` (k, h, w), graded with ``params`` (``dilated``: the
    masks are dilated already)."""

    n: int
    todo: list
    windows: np.ndarray
    masks: np.ndarray
    params: ChainParams
    dilated: bool


def grade_views(segmenters: list, pendings: list) -> list:
    """The graded crops of each prepared frame's arms (``pendings[v]`` of ``segmenters[v]``), the
    masks of all cameras that share a backend, a chain and an image size sent through it in one
    batch (on the GPU one submit). Returns, per camera, (crops as :meth:`Segmenter.grade` gives
    them, or None for a frame already done; the milliseconds of its share of the grading)."""
    out: list = [(None, 0.0)] * len(segmenters)
    groups: dict = {}
    for v, (seg, pend) in enumerate(zip(segmenters, pendings)):
        if pend.done is not None:
            continue
        plan = seg.grade_plan(pend.arm_regions)
        if plan is None:
            out[v] = ([None, None], 0.0)
            continue
        key = (id(seg.backend), plan.params, plan.dilated, seg.camera.image_size)
        groups.setdefault(key, []).append((v, seg, plan))
    for members in groups.values():
        t0 = time.perf_counter()
        _, lead, plan0 = members[0]
        masks = plan0.masks
        if len(members) > 1:  # the cameras' windows padded to the largest, one batch
            h = max(p.masks.shape[1] for _, _, p in members)
            w = max(p.masks.shape[2] for _, _, p in members)
            masks = np.zeros((sum(len(p.masks) for _, _, p in members), h, w), bool)
            start = 0
            for _, _, p in members:
                masks[start : start + len(p.masks), : p.masks.shape[1], : p.masks.shape[2]] = p.masks
                start += len(p.masks)
        graded = lead._graded_chain(masks, plan0.params, dilated=plan0.dilated)
        ms = (time.perf_counter() - t0) * 1e3 / len(members)
        start = 0
        for v, seg, p in members:
            out[v] = (seg.grade_finish(p, graded[start : start + len(p.masks)]), ms)
            start += len(p.masks)
    return out


class Segmenter:
    """Segments frames of one calibrated camera.

    ``camera`` is the working-resolution camera (with ``image_size``); frames
    of the background's size are resized to it.
    """

    def __init__(
        self,
        camera: Camera,
        body: BodyModel,
        *,
        config: SegmentationConfig | None = None,
        params: ChainParams | None = None,
        backend: str = "wgpu",
        gpu=None,
    ) -> None:
        check_working_camera(camera)
        check_backend(backend)
        self.camera = camera
        self.body = body
        self.config = config or SegmentationConfig()
        self.params = params or ChainParams.for_width(camera.image_size[0])
        self.background: BackgroundModel | None = None
        self._bg_work: BackgroundModel | None = None
        self.backend = make_backend(backend, gpu)  # the graded chain: the GPU kernels or their NumPy references
        self._geometry()

    # -- where the body projects ------------------------------------------------------
    def _geometry(self) -> None:
        self.projected = ProjectedBody(self.camera, self.body, self.config, self.params)
        self.skin_model = SkinModel(self.config, self.projected)
        self._disk = chain_disk(self.params.dilate_radius)  # labeling's expansion: the chain's dilation

    head_px = _projected("head_px")
    head_radius_px = _projected("head_radius_px")
    shoulder_px = _projected("shoulder_px")
    reach_px = _projected("reach_px")
    face_area_px = _projected("face_area_px")
    arm_area_px = _projected("arm_area_px")
    min_area = _projected("min_area")
    roi = _projected("roi")

    # -- background ------------------------------------------------------------------------
    def set_background(self, background) -> None:
        """One frame (H, W, 3) uint8 BGR without the subject, a list of them, or a BackgroundModel."""
        bg = background if isinstance(background, BackgroundModel) else BackgroundModel(background)
        self.background = bg
        work = bg.resized(self.camera.image_size)
        # an adaptive model learns the light of this camera's frames: its own copy, so that the caller's
        # model is left as given and cameras given one model do not blend each other's frames into it
        self._bg_work = work.copy() if work is bg and bg.adapt_rate > 0 else work
        self.skin_model.reset()

    def reset_scene(self) -> None:
        """Forget the colours learnt from the frames (a new subject, or unrelated video)."""
        self.skin_model.reset()

    @property
    def scene_memory(self) -> int:
        """How many frames (the current one included) the segmentation of a frame depends on."""
        return self.skin_model.colour.memory if self.config.skin_model == "colour" else 1

    def observe(self, frame: np.ndarray) -> None:
        """Learn from ``frame`` what :meth:`segment` would (the colours), without segmenting it further."""
        self.skin_mask(self._working_frame(frame))

    def _adapt_background(self, work: np.ndarray, skin: np.ndarray, diff_threshold: float) -> None:
        """Let an adaptive background follow the lighting, away from the skin and the foreground."""
        if self._bg_work is not None and self._bg_work.adapt_rate > 0:
            self._bg_work.update(
                work, (skin > 0) | (cv2.absdiff(work, self._bg_work.image).max(axis=2) > diff_threshold)
            )

    def _working_frame(self, frame: np.ndarray) -> np.ndarray:
        if self.background is None:
            raise ValueError("no background set: call set_background(frame_without_subject) first")
        check_image(frame, "frame", size=self.background.size)
        if self.background.size != self.camera.image_size:
            return cv2.resize(frame, self.camera.image_size, interpolation=cv2.INTER_AREA)
        return frame

    # -- the steps -------------------------------------------------------------------------------
    def skin_mask(self, frame: np.ndarray) -> tuple[np.ndarray, dict]:
        """Skin mask (uint8 0/1) of a working-resolution frame and what was measured
        (:meth:`~.skin.SkinModel.mask`; the colour models learn from it).

        Only the box the body can reach (:attr:`roi`) is examined; the rest is 0.
        """
        return self.skin_model.mask(frame, self._bg_work)

    def regions(self, skin: np.ndarray) -> list[Region]:
        """Connected regions after the paper's expansion (:func:`~.regions.label_regions`)."""
        return label_regions(skin, self._disk, self.min_area)

    def assign(self, regions: list[Region]) -> Assignment:
        """Face region, and per arm (left, right) its status and region (:func:`~.assignment.assign_regions`)."""
        return assign_regions(regions, self.projected, self.config)

    def grade(
        self,
        regions: list[Region | None],
        *,
        params: ChainParams | None = None,
        image_size: tuple[int, int] | None = None,
    ) -> list[tuple[np.ndarray, tuple] | None]:
        """Graded crops of regions (one GPU submit for all), same chain as the templates.

        ``params`` and ``image_size`` override the working ones (the coarse refinement stage).
        """
        plan = self.grade_plan(regions, params=params, image_size=image_size)
        if plan is None:
            return [None] * len(regions)
        return self.grade_finish(plan, self._graded_chain(plan.masks, plan.params, dilated=plan.dilated))

    def region_input(self, region: Region, side: int = 0) -> ArmInput | None:
        """``region`` (one that holds more than one arm alone: both arms, or an arm and the face) graded as
        the input is, as a MERGED best effort of arm ``side``; None where it grades to nothing."""
        graded = self.grade([region])[0]
        if graded is None:
            return None
        out = ArmInput(side=side, status=Status.MERGED, region=region, best_effort=True)
        out.set_graded(graded)
        return out

    def grade_plan(
        self,
        regions: list[Region | None],
        *,
        params: ChainParams | None = None,
        image_size: tuple[int, int] | None = None,
    ) -> GradePlan | None:
        """The windows and masks :meth:`grade` sends through the chain (None with no region): the
        part that :func:`grade_views` batches over several cameras' segmenters."""
        params = params or self.params
        todo = [i for i, r in enumerate(regions) if r is not None]
        if not todo:
            return None
        # labeling dilated the regions already (at the working resolution, with the same disk):
        # then the GPU only thins and grades, and as the skeleton lies inside the dilated box
        # the window needs only the grade's reach around it
        pre = params == self.params and all(regions[i].dilated is not None for i in todo)
        m = params.grade_radius + 1 if pre else params.margin
        windows, masks = pack_windows([regions[i] for i in todo], m, image_size or self.camera.image_size, dilated=pre)
        return GradePlan(len(regions), todo, windows, masks, params, pre)

    @staticmethod
    def grade_finish(plan: GradePlan, graded: np.ndarray) -> list[tuple[np.ndarray, tuple] | None]:
        """:meth:`grade`'s crops from the chain's output ``graded`` (n, h, w) for ``plan``'s masks."""
        out: list = [None] * plan.n
        for i, crop in zip(plan.todo, crop_windows(graded, plan.windows)):
            out[i] = crop
        return out

    def _graded_chain(
        self, masks: np.ndarray, params: ChainParams | None = None, *, dilated: bool = False
    ) -> np.ndarray:
        pr = params or self.params
        dr = 0 if dilated else pr.dilate_radius
        return self.backend.graded_chain(masks, dilate_radius=dr, grade_radius=pr.grade_radius)

    def split_merged(self, seg: Segmentation, joints2d: np.ndarray) -> bool:
        """Best effort for both arms in one region: split it by an estimate of the pose.

        ``joints2d`` (2, 4, 2): the pose's joints in working pixels (the previous
        frame's, or a first estimate of this one). Returns True if both halves
        are usable (:func:`~.split.split_merged`).
        """
        return split.split_merged(seg, joints2d, self.projected, self.grade)

    def split_merged_at_shoulders(self, seg: Segmentation) -> bool:
        """Best effort for both arms in one region with no estimate: grown from the shoulders
        (:func:`~.split.split_merged_at_shoulders`)."""
        return split.split_merged_at_shoulders(seg, self.projected, self.grade, self.params.dilate_radius)

    half_resolution = staticmethod(half_resolution)

    def segment(self, frame: np.ndarray) -> Segmentation:
        """Face and arms of one frame (H, W, 3) uint8 BGR of the background's size."""
        pending = self.prepare(frame)
        t2 = time.perf_counter()
        graded = self.grade(pending.arm_regions)
        return self.finish(pending, graded, (time.perf_counter() - t2) * 1e3)

    def prepare(self, frame: np.ndarray) -> PendingSegmentation:
        """Everything of :meth:`segment` before the grading: the skin, the regions, the assignment,
        and what the frame teaches the colour and background models (so the next frame may be
        prepared before this one is graded, and several cameras' frames graded in one batch)."""
        t0 = time.perf_counter()
        work = self._working_frame(frame)
        skin, thresholds = self.skin_mask(work)
        t1 = time.perf_counter()
        if thresholds["low_contrast"]:
            # skin and clothes look alike: whatever regions there are, they are not the arms
            arms = [ArmInput(side=s, status=Status.LOW_CONTRAST) for s in range(2)]
            self._adapt_background(work, skin, thresholds["diff"])
            timings = {"skin_ms": (t1 - t0) * 1e3, "regions_ms": 0.0, "grade_ms": 0.0}
            return PendingSegmentation(done=Segmentation(arms[0], arms[1], None, skin > 0, [], thresholds, timings))
        regions = self.regions(skin)
        assignment = self.assign(regions)
        arm_regions, best_effort = take_face_away(assignment, self.projected)
        t2 = time.perf_counter()
        self._adapt_background(work, skin, thresholds["diff"])
        timings = {"skin_ms": (t1 - t0) * 1e3, "regions_ms": (t2 - t1) * 1e3}
        return PendingSegmentation(
            assignment=assignment,
            arm_regions=arm_regions,
            best_effort=best_effort,
            skin=skin,
            regions=regions,
            thresholds=thresholds,
            timings=timings,
        )

    @staticmethod
    def finish(pending: PendingSegmentation, graded: list, grade_ms: float = 0.0) -> Segmentation:
        """The :class:`Segmentation` of a prepared frame from its arms' graded crops (``graded``, as
        :meth:`grade` returns them for ``pending.arm_regions``)."""
        if pending.done is not None:
            return pending.done
        a = pending.assignment
        arms = [_arm_input(s, a.status[s], pending.arm_regions[s], pending.best_effort[s], graded[s]) for s in range(2)]
        timings = {**pending.timings, "grade_ms": grade_ms}
        return Segmentation(arms[0], arms[1], a.face, pending.skin > 0, pending.regions, pending.thresholds, timings)
