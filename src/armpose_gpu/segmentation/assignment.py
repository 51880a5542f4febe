"""Which region is the face, the left arm and the right arm (paper 2.4: by centre of gravity and area).

The camera and the body model say where the head and the shoulders project
(:class:`~.projection.ProjectedBody`). The face is the region at the head; an
arm is the region whose skin comes closest to its shoulder within the reach
of the sleeve's end, regions competing by that distance less
``size_weight`` x the square root of their area (a speck of noise at the
shoulder does not beat the arm a little farther away). A region that is the
best for both shoulders is both arms MERGED, unless another region (or the
face, holding one arm) can take one side; a face region holding more than a
face, reaching toward a shoulder, is that arm MERGED with the face (how near
it reaches is measured on its skin outside the expected face: seen from the
side, the face itself lies near the far shoulder), but where that skin comes
nearest to a shoulder whose arm has a region of its own and the other arm has
none, it is the other arm's (a hand on the other shoulder); no region near a
shoulder is MISSING.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .config import SegmentationConfig, Status
from .projection import ProjectedBody
from .regions import Region

__all__ = ["Assignment", "assign_regions", "face_holds_arm", "find_face", "take_face_away"]


class Assignment(NamedTuple):
    """The face region, and per arm (left, right) its status and region."""

    face: Region | None
    status: list[Status]
    regions: list[Region | None]


def assign_regions(regions: list[Region], view: ProjectedBody, config: SegmentationConfig) -> Assignment:
    """The face among ``regions``, and the region and status of each arm."""
    face = find_face(regions, view)
    arms = _Candidates([r for r in regions if r is not face], view, config.size_weight)
    holds_arm = face is not None and face_holds_arm(face, view, config)
    # how near the face region's arm comes to each shoulder: its skin outside the expected face (the
    # face and neck of the far side lie near the far shoulder in a view from the side)
    face_arm = _face_arm_distances(face, view) if holds_arm else None
    # an arm merged with the face: the face region holds more than a face
    # and has skin near a shoulder that no other region is nearer to
    face_merged = _sides_in_face(face_arm, arms, view) if holds_arm else [False, False]
    best = [arms.best(s) for s in range(2)]
    if best[0] >= 0 and best[0] == best[1]:
        # one region is the nearest to both shoulders: both arms in one region, unless
        # another region can take one side
        k = best[0]
        shared = _share_out(k, face if holds_arm else None, face_arm, arms, view, config)
        if shared is None:
            return Assignment(face, [Status.MERGED, Status.MERGED], [arms.regions[k], arms.regions[k]])
        if "face" in shared:
            s = shared.index("face")
            status, arm_regions = [Status.MISSING, Status.MISSING], [None, None]
            status[s], arm_regions[s] = Status.MERGED, face
            status[1 - s], arm_regions[1 - s] = Status.FOUND, arms.regions[k]
            return Assignment(face, status, arm_regions)
        best = shared
    if holds_arm:
        face_merged, forced = _face_arm_across(face_merged, face_arm, best, arms, view, config)
    else:
        forced = [False, False]
    return _by_side(face, face_merged, face_arm, best, arms, forced)


WHOLE_ARM = 0.5  # a region this share of the model's arm area is taken for a whole arm (_face_arm_across)


def _face_arm_across(
    face_merged: list, face_arm: list, best: list, arms: _Candidates, view: ProjectedBody, config: SegmentationConfig
) -> tuple[list, list]:
    """The face region's arm is the other arm's where its skin comes nearest to a shoulder whose own arm
    has a region of a whole arm (:data:`WHOLE_ARM`) and the other shoulder's has none but a speck: a hand
    laid on the other shoulder, touching the neck. The arm with the region takes it, and the face holds
    the other (``forced``: even where a speck lies nearer to that shoulder). Given the face, the arm
    under the hand was lost, its region unused, and matched on the face region's part (the wrist 88-211
    px off, on the other arm). Returns (face_merged, forced) per arm."""
    merged, forced = list(face_merged), [False, False]

    def area(s) -> float:
        return arms.regions[int(best[s])].area / view.arm_area_px if int(best[s]) >= 0 else 0.0

    for s in range(2):
        o = 1 - s
        # a whole arm's region of its own (not a piece of it split off, such as its upper arm's skin below
        # the sleeve while its hand is on the face), and nothing but a speck for the other arm
        whole, speck = area(s) >= WHOLE_ARM, area(o) < config.split_area_fraction
        if merged[s] and whole and speck and face_arm[o] <= view.reach_px[o]:
            merged[s], merged[o], forced[o] = False, True, True
            break
    return merged, forced


def _face_arm_distances(face: Region, view: ProjectedBody) -> list[float]:
    """Distance from each shoulder to the face region's skin outside the expected face (the arm it
    holds); to the whole region where too little is outside."""
    part = view.without_face(face)
    return [(part if part is not None else face).distance_to(view.shoulder_px[s]) for s in range(2)]


def take_face_away(assignment: Assignment, view: ProjectedBody) -> tuple[list[Region | None], list[bool]]:
    """An arm MERGED with the face alone (the other arm not merged) gets, as a best effort, the face region's
    part outside the expected face, if large enough. Returns each arm's region and whether it is a best effort."""
    face, status = assignment.face, assignment.status
    arm_regions, best_effort = list(assignment.regions), [False, False]
    for side in range(2):
        if (
            status[side] == Status.MERGED
            and face is not None
            and arm_regions[side] is face
            and status[1 - side] != Status.MERGED
        ):
            part = view.without_face(face)
            if part is not None:
                arm_regions[side] = part
                best_effort[side] = True
    return arm_regions, best_effort


def find_face(regions: list[Region], view: ProjectedBody) -> Region | None:
    """The region nearest to the head's centre, if within half the head's radius of it."""
    if not regions:
        return None
    d_head = [r.distance_to(view.head_px) for r in regions]
    k = int(np.argmin(d_head))
    return regions[k] if d_head[k] <= 0.5 * view.head_radius_px else None


def face_holds_arm(face: Region, view: ProjectedBody, config: SegmentationConfig) -> bool:
    """Is the face region more than a face: far larger than the model's, or with a quarter
    of an arm's skin outside where the model's face is seen (a smaller head than the model's)?"""
    if face.area > config.face_area_factor * view.face_area_px:
        return True
    return np.count_nonzero(view.outside_face(face)) >= 0.25 * view.arm_area_px


class _Candidates:
    """The regions other than the face, as arms of each shoulder (s = 0 left, 1 right)."""

    def __init__(self, regions: list[Region], view: ProjectedBody, size_weight: float) -> None:
        self.regions = regions
        # (n, 2): each region's skin's distance to each shoulder, whether that is within reach,
        # and what the regions compete by
        self.dist = np.array([[r.distance_to(view.shoulder_px[s]) for s in range(2)] for r in regions]).reshape(-1, 2)
        self.within = self.dist <= view.reach_px[None, :]
        self.score = self.dist - size_weight * np.sqrt([[r.area] for r in regions]).reshape(-1, 1)

    def best(self, s: int) -> int:
        """The index of the best region within reach of shoulder ``s``, or -1."""
        if not self.within[:, s].any():
            return -1
        return int(np.argmin(np.where(self.within[:, s], self.score[:, s], np.inf)))


def _sides_in_face(face_arm: list[float], arms: _Candidates, view: ProjectedBody) -> list[bool]:
    """Per shoulder: does the face region's arm (``face_arm``: its distances to the shoulders) come
    within reach of it, and no other region nearer?"""
    merged = [False, False]
    for s in range(2):
        df = face_arm[s]
        if df <= view.reach_px[s] and not np.any(arms.dist[:, s] < df):
            merged[s] = True
    return merged


def _others_for_one_side(
    k: int, arms: _Candidates, view: ProjectedBody, config: SegmentationConfig
) -> list[int | None]:
    """Per shoulder, the best region other than ``k`` that could be an arm (not a speck of noise), or None."""
    alt: list[int | None] = [None, None]
    big = np.array([r.area >= config.split_area_fraction * view.arm_area_px for r in arms.regions], dtype=bool)
    for s in range(2):
        c = np.flatnonzero(arms.within[:, s] & big)
        c = c[c != k]
        if len(c):
            alt[s] = int(c[np.argmin(arms.score[c, s])])
    return alt


def _share_out(
    k: int,
    arm_face: Region | None,
    face_arm: list[float] | None,
    arms: _Candidates,
    view: ProjectedBody,
    config: SegmentationConfig,
) -> list | None:
    """Region ``k`` is the best for both shoulders: the cheapest way to give one side to another region.

    Either another region takes one side, or the face region (``arm_face``,
    given when it holds an arm, its arm ``face_arm`` distances from the
    shoulders) holds one arm, raised across the face, while
    the other arm's hand is near that arm's shoulder. Returns (left, right) as
    indices into ``arms.regions`` or ``"face"``; None if neither can: both
    arms are in region ``k``.
    """
    d = arms.score
    alt = _others_for_one_side(k, arms, view, config)
    costs = []
    if alt[1] is not None:
        costs.append((d[k, 0] + d[alt[1], 1], (k, alt[1])))
    if alt[0] is not None:
        costs.append((d[alt[0], 0] + d[k, 1], (alt[0], k)))
    if arm_face is not None:
        extra = np.sqrt(max(arm_face.area - view.face_area_px, 0.0))
        for s in range(2):
            df = face_arm[s]
            if df <= view.reach_px[s]:
                costs.append((df - config.size_weight * extra + d[k, 1 - s], ("face", k) if s == 0 else (k, "face")))
    if not costs:
        return None
    return list(min(costs, key=lambda c: c[0])[1])


def _by_side(
    face: Region | None,
    face_merged: list[bool],
    face_arm: list | None,
    best: list[int],
    arms: _Candidates,
    forced: list[bool] = (False, False),
) -> Assignment:
    """Each arm its best region, or the face region if that holds it and its arm (``face_arm``: distances
    to the shoulders) is nearer to the arm's shoulder, or is the arm's by :func:`_face_arm_across`
    (``forced``)."""
    status = [Status.MISSING, Status.MISSING]
    arm_regions: list[Region | None] = [None, None]
    for s in range(2):
        if face_merged[s] and (forced[s] or best[s] < 0 or arms.dist[best[s], s] > face_arm[s]):
            status[s] = Status.MERGED
            arm_regions[s] = face
        elif best[s] >= 0:
            status[s] = Status.FOUND
            arm_regions[s] = arms.regions[best[s]]
    return Assignment(face, status, arm_regions)
