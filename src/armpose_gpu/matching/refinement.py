"""Refinement (paper 2.6): perturb one joint at a time around the current estimate.

Per arm and iteration, 8 perturbations of the shoulder (the sign combinations
of a small rotation about its three local axes) and 8 of the elbow (flexion
steps of -4..-1, +1..+4 times the elbow step): 16 per arm, 32 for both arms,
all rendered, graded and scored in one batched GPU submit. An arm takes its
best perturbation when it beats the current score; when none does, its steps
shrink; it stops after ``refine_iterations`` iterations or when its step
falls below ``min_step_fraction`` of the first.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..model import quaternion as quat
from ..model.pose import ARM, ELBOW, SHOULDER, JointLimits
from .config import MatchConfig

__all__ = ["perturbations", "refine", "SHOULDER_SIGNS", "ELBOW_STEPS"]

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
):
    """Refine both arms of ``start`` (10,) from their current ``scores`` (2,).

    ``active[s]`` says which arms to refine. ``scores`` None: the current pose
    is scored in the first batch (the scorer changed resolution). ``steps``
    (2, 2) continues a schedule (shoulder, elbow step per arm). Returns (pose,
    scores, iterations per arm, evaluations, steps, still active).
    """
    limits = limits or JointLimits()
    pose = np.array(start, dtype=np.float64)
    best = np.full(2, np.inf) if scores is None else np.array(scores, dtype=np.float64)
    active = np.array(active, dtype=bool)
    steps = (
        np.array([[config.shoulder_step, config.elbow_step]] * 2)
        if steps is None
        else np.array(steps, dtype=np.float64)
    )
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
                if steps[s, 0] < config.min_step_fraction * config.shoulder_step:
                    active[s] = False
        rescore = False
    return pose, best, done, evaluations, steps, active
