"""Refinement (paper 2.6): perturb one joint at a time around the current estimate.

Per arm and iteration, 8 perturbations of the shoulder (the sign combinations
of a small rotation about its three local axes) and 8 of the elbow (flexion
steps of -4..-1, +1..+4 times the elbow step): 16 per arm, 32 for both arms,
all rendered, graded and scored in one batched GPU submit. An arm takes its
best perturbation when it beats the current score; when none does, its steps
shrink; it stops after ``refine_iterations`` iterations or when its step
falls below ``min_step_fraction`` of the first.

:class:`Refiner` is the matcher's schedule: with drawn bones every iteration at
the working resolution; with silhouettes the first ``coarse_iterations`` at half
the working resolution (the inputs graded again at that size), the rest at full.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from ..backend import Backend
from ..camera.camera import Camera
from ..model import quaternion as quat
from ..model.body import BodyModel
from ..model.pose import ARM, ELBOW, SHOULDER, JointLimits
from ..reference.score import sum_sq
from ..segmentation.regions import half_resolution
from ..templates.chain import ChainParams
from ..templates.renderer import ModelImageRenderer
from .config import MatchConfig
from .scorers import BoneScorer, PoseScorer

__all__ = [
    "perturbations",
    "refine",
    "refine_bones",
    "run_schedule",
    "refine_views",
    "refine_views_from",
    "Refiner",
    "SHOULDER_SIGNS",
    "ELBOW_STEPS",
]

SHOULDER_SIGNS = np.array(list(itertools.product((-1.0, 1.0), repeat=3)))  # (8, 3)
ELBOW_STEPS = np.array([-4.0, -3.0, -2.0, -1.0, 1.0, 2.0, 3.0, 4.0])


def perturbations(
    pose: np.ndarray, side: int, shoulder_step: float, elbow_step: float, limits: JointLimits
) -> np.ndarray:
    """16 poses (16, 10): 8 shoulder then 8 elbow perturbations of arm ``side`` of ``pose``."""
    sh = SHOULDER[side]
    out = np.tile(pose, (16, 1))
    rot = quat.from_axis_angle(SHOULDER_SIGNS, np.full(8, shoulder_step * np.sqrt(3.0)))
    out[:8, sh] = quat.canonical(quat.multiply(pose[sh], rot))  # about the arm's own axes
    out[8:, ELBOW[side]] = np.clip(pose[ELBOW[side]] + elbow_step * ELBOW_STEPS, limits.elbow_min, limits.elbow_max)
    return out


def refine(
    scorer,
    start: np.ndarray,
    scores,
    active,
    config: MatchConfig,
    limits: JointLimits | None = None,
    *,
    iterations: int | None = None,
    steps: np.ndarray | None = None,
    tracked=(False, False),
):
    """Refine both arms of ``start`` (10,) from their current ``scores`` (2,).

    ``active[s]`` says which arms to refine. ``scores`` None: the current pose
    is scored in the first batch (the scorer changed resolution). ``tracked[s]``:
    arm ``s`` starts from the previous frame's pose, so its first steps are
    MatchConfig.first_steps's finer ones; an arm stops once its shoulder step
    falls below min_step_fraction of its first. ``steps`` (2, 2) continues a
    schedule (shoulder, elbow step per arm). Returns (pose, scores, iterations
    per arm, evaluations, steps, still active).
    """
    limits = limits or JointLimits()
    pose = np.array(start, dtype=np.float64)
    best = np.full(2, np.inf) if scores is None else np.array(scores, dtype=np.float64)
    active = np.array(active, dtype=bool)
    floor = config.stop_steps(tracked)[:, 0]
    steps = config.first_steps(tracked) if steps is None else np.array(steps, dtype=np.float64)
    done = np.zeros(2, dtype=int)
    evaluations = 0
    rescore = scores is None
    for _ in range(config.refine_iterations if iterations is None else iterations):
        arms = [s for s in (0, 1) if active[s]]
        if not arms:
            break
        blocks = []
        for s in arms:
            p = perturbations(pose, s, steps[s, 0], steps[s, 1], limits)
            blocks.append(np.concatenate([pose[None], p]) if rescore else p)
        per = 17 if rescore else 16
        cands = np.concatenate(blocks)
        sides = np.repeat(arms, per)
        sc = scorer.score(cands, sides)
        evaluations += len(cands)
        for j, s in enumerate(arms):
            block = sc[per * j : per * (j + 1)]
            if rescore:
                best[s] = block[0]
                block = block[1:]
            k = int(np.argmin(block))
            done[s] += 1
            if block[k] < best[s] - 1e-7:
                best[s] = block[k]
                row = cands[per * j + (1 if rescore else 0) + k]
                pose[ARM[s]] = row[ARM[s]]
            else:
                steps[s] *= config.step_shrink
                if steps[s, 0] < floor[s]:
                    active[s] = False
        rescore = False
    return pose, best, done, evaluations, steps, active


class Refiner:
    """Section 2.6 for a matcher: the refinement's scorers and its schedule.

    ``camera``, ``params``: the working resolution's ideal camera and chain;
    ``scorer``: the :class:`PoseScorer` of the working resolution, whose
    :class:`~armpose_gpu.backend.Scoring` holds the inputs the template search and
    tracking scored (bones score through it too); ``segmenter``: grades the coarse
    stage's inputs.
    """

    def __init__(
        self,
        backend: Backend,
        camera: Camera,
        body: BodyModel,
        params: ChainParams,
        config: MatchConfig,
        limits: JointLimits,
        *,
        scorer: PoseScorer,
        segmenter,
    ) -> None:
        self.config = config
        self.limits = limits
        self.segmenter = segmenter
        self.fine = scorer
        # the model image: drawn bones in one dispatch, or the rendered chain (PoseScorer)
        self.with_bones = config.refine_model == "bone"
        self.scorer = scorer  # what scores at the working resolution (the tracked pose is scored with it too)
        if self.with_bones:
            self.scorer = BoneScorer(camera, body, params.grade_radius, scoring=scorer.scoring)
            self.scorer.gpu_refine_loop()  # built and warmed up with the matcher, not on the first frame
        # the coarse stage: half the working resolution, inputs of its own
        self.coarse = None
        if not self.with_bones and config.coarse_iterations > 0 and camera.image_size[0] >= 256:
            self.coarse_camera = camera.scaled(0.5)
            self.coarse_params = ChainParams.for_width(self.coarse_camera.image_size[0])
            renderer = ModelImageRenderer(self.coarse_camera, body, self.coarse_params, backend=backend)
            self.coarse = PoseScorer(renderer, backend.scoring())

    def refine(self, pose: np.ndarray, scores: np.ndarray, found, inputs, tracked=(False, False)):
        """Refine the ``found`` arms of ``pose`` (10,) from their ``scores`` (2,) against ``inputs``
        (the working resolution's, already set in the scorer); ``tracked[s]``: arm ``s`` starts from
        the previous frame's pose (finer first steps). Returns (pose, scores, iterations per arm)."""

        def coarse_inputs():
            self.coarse.set_inputs(self._coarse_inputs(found, inputs))

        return run_schedule(
            self.config,
            self.limits,
            pose,
            scores,
            found,
            bones=self.scorer if self.with_bones else None,
            coarse=self.coarse,
            set_coarse_inputs=coarse_inputs,
            fine=self.fine,
            tracked=tracked,
        )

    def _coarse_inputs(self, found, inputs) -> list:
        """The ``found`` arms of ``inputs`` graded again at the coarse stage's resolution."""
        regions = [half_resolution(a.region) if found[s] else None for s, a in enumerate(inputs)]
        graded = self.segmenter.grade(regions, params=self.coarse_params, image_size=self.coarse_camera.image_size)
        return [_Input(*g, sum_sq(g[0])) if g is not None else _Input(None, None, 0.0) for g in graded]


def refine_bones(bones, pose, found, config, limits, tracked=(False, False)):
    """:func:`refine` with drawn bones from scratch: the start is rescored with bones, and what hides
    each arm is found once, for the start, and held. The host's loop, and the reference of the GPU's
    (:mod:`armpose_gpu.gpu.refine_loop`). Returns (pose, scores, iterations per arm)."""
    bones.hold_visibility(pose)
    try:
        pose, scores, iterations, _, _, _ = refine(bones, pose, None, found, config, limits, tracked=tracked)
    finally:
        bones.hold_visibility(None)
    return pose, scores, iterations


def run_schedule(
    config, limits, pose, scores, found, *, bones, coarse, set_coarse_inputs, fine, tracked=(False, False), out=None
):
    """Section 2.6's schedule: with ``bones`` (a scorer of drawn bones) every iteration at the working
    resolution; otherwise the first iterations on ``coarse`` (after ``set_coarse_inputs()``), the rest
    on ``fine``. ``tracked``: the arms that start from the previous frame's pose (see :func:`refine`).
    ``out``: a dict that the GPU's loop of several views fills (``CombinedScorer.refine_on_gpu``).
    Returns (pose, scores, iterations per arm)."""
    cfg = config
    if bones is not None:
        # bones: every iteration at the working resolution, on the GPU in one submit where the
        # scorer can (gpu.refine_loop, one view or several), else refine_bones from the host
        on_gpu = getattr(bones, "refine_on_gpu", None)
        extra = {} if out is None else {"out": out}
        got = on_gpu(pose, found, cfg, limits, tracked, **extra) if on_gpu is not None else None
        return got if got is not None else refine_bones(bones, pose, found, cfg, limits, tracked)
    n_coarse = min(cfg.coarse_iterations, cfg.refine_iterations) if coarse is not None else 0
    iterations = np.zeros(2, dtype=int)
    steps = None
    if n_coarse:
        set_coarse_inputs()
        pose, _, done, _, steps, _ = refine(
            coarse, pose, None, found, cfg, limits, iterations=n_coarse, tracked=tracked
        )
        iterations += done
        scores = None  # the fine stage scores the coarse result first
        steps = np.maximum(steps, cfg.stop_steps(tracked) * 2)
    n_fine = cfg.refine_iterations - n_coarse
    if n_fine > 0:
        pose, scores, done, _, _, _ = refine(
            fine, pose, scores, found, cfg, limits, iterations=n_fine, steps=steps, tracked=tracked
        )
        iterations += done
    elif scores is None:
        arms = [s for s in (0, 1) if found[s]]
        sc = fine.score(np.tile(pose, (len(arms), 1)), arms)
        scores = np.ones(2)
        scores[arms] = sc
    return pose, scores, iterations


def refine_views(
    views: list,
    sees: np.ndarray,
    pose: np.ndarray,
    scores: np.ndarray,
    inputs: list,
    config,
    backend=None,
    tracked=(False, False),
    out: dict | None = None,
):
    """The schedule over several views (each view's :class:`Refiner`): every step's poses are scored
    in each view that sees the arm, and the mean decides (matching.multiview). ``sees[v][s]``: view
    ``v`` found arm ``s``; ``inputs[v]``: its arm inputs, already set in its scoring; ``tracked``: the
    arms that start from the previous frame's pose (see :func:`refine`); ``out``: a dict that gets the
    GPU loop's per-view scores (:func:`~armpose_gpu.matching.multiview.loop_view_scores`)."""
    from .multiview import CombinedScorer

    refiners = [v.refiner for v in views]
    found = list(np.asarray(sees).any(axis=0))
    with_coarse = all(r.coarse is not None for r in refiners)

    def coarse_inputs():
        for r, seen, inp in zip(refiners, sees, inputs):
            r.coarse.set_inputs(r._coarse_inputs(list(seen), inp))

    return run_schedule(
        config,
        refiners[0].limits,
        pose,
        scores,
        found,
        bones=CombinedScorer([r.scorer for r in refiners], sees, backend) if refiners[0].with_bones else None,
        coarse=CombinedScorer([r.coarse for r in refiners], sees) if with_coarse else None,
        set_coarse_inputs=coarse_inputs,
        fine=CombinedScorer([r.fine for r in refiners], sees),
        tracked=tracked,
        out=out,
    )


def refine_views_from(views: list, sees: np.ndarray, starts, inputs: list, config, backend=None) -> list:
    """:func:`refine_views` of each of ``starts`` (P, 10) from scratch (no arm tracked), with the same
    results: on the GPU side by side in one submit where every view's bones can refine there
    (:meth:`~armpose_gpu.matching.multiview.CombinedScorer.refine_starts_on_gpu`), else one after
    another. Returns (pose, scores, iterations per arm) per start, in order."""
    from .multiview import CombinedScorer

    starts = np.atleast_2d(np.asarray(starts, dtype=np.float64))
    refiners = [v.refiner for v in views]
    if refiners[0].with_bones:
        combined = CombinedScorer([r.scorer for r in refiners], sees, backend)
        got = combined.refine_starts_on_gpu(starts, config, refiners[0].limits)
        if got is not None:
            return got
    return [refine_views(views, sees, start, np.ones(2), inputs, config, backend) for start in starts]


@dataclass
class _Input:
    """A graded arm input for a PoseScorer (the coarse stage's inputs)."""

    graded: np.ndarray | None
    bbox: tuple | None
    sum_p2: float
