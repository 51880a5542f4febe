"""Fitting the subject's body to frames: :func:`fit_body` and :class:`BodyFitter` (DESIGN.md).

1. **Poses with the initial body.** A :class:`~armpose_gpu.matching.Matcher`
   of the initial body (its template library cached as always) matches every
   ``stride``-th frame, with refinement and tracking. An arm counts where it
   is found alone in its region and (one view) lies flat to the camera.
2. **Enough motion?** Otherwise a refusal saying what is missing (:mod:`.motion`).
3. **Shoulders** where the straight arms' lines meet (:func:`.measure.shoulder_points`),
   back-projected onto the shoulders' plane; the **reach** from how far the straight arms'
   silhouettes end from them (:func:`.measure.reach_from_lines`) and the **upper arm** from
   where the bent arms' two lines cross (:func:`.measure.upper_arm_from_bends`); each by the
   score below where the frames do not show it.
4. **Frames by diversity**: ``frames`` of them (:func:`.motion.diverse_frames`).
5. **Widths**: the radii, the head and the wrist's place from the regions' widths (:mod:`.measure`).
6. **Lengths by the score**: coordinate descent along the sleeve (and what step 3 could not
   measure: the shoulders, the elbow with the hand's end kept, the reach); every trial body
   re-poses every frame (the best of its pose and its best templates, then the matcher's
   refinement) and is judged by the frames' total eq.(2) of the drawn bones, all in one submit
   a step (:class:`.scoring.FrameSet`); then the same from 1 cm steps judged by the rendered
   chain, the exact model of the input's skeleton.
7. **Uncertainty** of each parameter (:meth:`BodyFitter._uncertainty`, :func:`_shoulder_uncertainty`).

docs/body-fit.md says why each step is there. The templates are rendered only for the returned
body, when a Matcher is made with it (the library's cache key is the body).
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import ARM, SIDES, JointLimits, forward_kinematics
from ..segmentation.config import Status
from .measure import (
    measure_shape,
    reach_from_lines,
    shoulder_points,
    shoulders_from_points,
    upper_arm_from_bends,
    wrist_fraction,
)
from .motion import check_motion, diverse_frames
from .scoring import FitFrame, FrameSet

__all__ = ["fit_body", "BodyFitter", "FitReport", "FitParameter", "SCORED_PARAMETERS"]

# the parameters the bone score fits
SCORED_PARAMETERS = (
    "shoulder_width",
    "shoulder_height",
    "upper_arm_length",
    "forearm_length",
    "hand_length",
    "sleeve_length",
)


# the coordinate descent's directions (the change of each field per metre along it) and first steps:
# the shoulders; the elbow moved along the arm with the hand's end kept; the whole arm's reach (all
# links in proportion); the sleeve's end. Moving the elbow and the reach apart keeps a step from
# trading the upper arm against the forearm, which the score barely tells. Where the wrist lies
# between the elbow and the hand's end the drawn bone cannot show at all (the model's hand continues
# its forearm): the arm regions' widths tell it (measure.wrist_fraction).
def _directions(body: BodyModel, shoulders: bool = True, reach: bool = True, elbow: bool = True) -> tuple:
    lower = body.forearm_length + body.hand_length
    f, h = body.forearm_length / lower, body.hand_length / lower
    total = body.upper_arm_length + lower
    moves = (
        ("shoulder width", {"shoulder_width": 1.0}, 0.03),
        ("shoulder height", {"shoulder_height": 1.0}, 0.03),
        ("elbow", {"upper_arm_length": 1.0, "forearm_length": -f, "hand_length": -h}, 0.025),
        ("reach", {n: getattr(body, n) / total for n in ("upper_arm_length", "forearm_length", "hand_length")}, 0.04),
        ("sleeve", {"sleeve_length": 1.0}, 0.025),
    )
    scored = {"shoulder width": shoulders, "shoulder height": shoulders, "reach": reach, "elbow": elbow}
    return tuple(m for m in moves if scored.get(m[0], True))


# rounds of re-searching the poses among the templates, then descending
OUTER_ROUNDS = 2
ALTERNATIVES = 24  # the best templates per frame and arm kept for the re-search
# the polish by the rendered chain: its first step (metres) and at most this many rounds
CHAIN_STEP = 0.01
CHAIN_ROUNDS = 3
# each trial body's poses: the best of the current and the alternatives, refined this many steps
SETTLE_STEPS = 4
# how far a fitted length may leave the initial body's (a fraction of it); a subject further off
# needs a closer initial body
MAX_CHANGE = 0.4


@dataclass
class FitParameter:
    """One fitted body parameter (metres)."""

    name: str
    initial: float
    fitted: float
    uncertainty: float  # a standard error (metres); NaN where it could not be estimated
    how: str  # "score" (the bone score's coordinate descent) or "measured" (from the regions' widths)

    @property
    def change(self) -> float:
        return self.fitted - self.initial

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "initial": self.initial,
            "fitted": self.fitted,
            "change": self.change,
            "uncertainty": None if not np.isfinite(self.uncertainty) else self.uncertainty,
            "how": self.how,
        }


@dataclass
class FitReport:
    """What :meth:`BodyFitter.fit` found: the body, each parameter, the frames it used and its time."""

    body: BodyModel
    initial: BodyModel
    parameters: list[FitParameter]
    frames_used: list[int]  # indices into the frames given
    frames_given: int
    score_before: float  # mean eq.(2) per arm of the frames used, with the initial body (poses refined)
    score_after: float  # the same with the fitted body
    rounds: int
    seconds: dict = field(default_factory=dict)  # matching, fitting, total

    def to_dict(self) -> dict:
        return {
            "body": self.body.to_dict(),
            "initial": self.initial.to_dict(),
            "parameters": [p.to_dict() for p in self.parameters],
            "frames_used": list(self.frames_used),
            "frames_given": self.frames_given,
            "score_before": self.score_before,
            "score_after": self.score_after,
            "rounds": self.rounds,
            "seconds": dict(self.seconds),
        }

    def table(self) -> str:
        """The parameters as a text table (centimetres)."""
        lines = [f"{'parameter':<18} {'initial':>8} {'fitted':>8} {'change':>8} {'+-':>6}  how (cm)"]
        for p in self.parameters:
            unc = f"{100 * p.uncertainty:6.2f}" if np.isfinite(p.uncertainty) else "     -"
            lines.append(
                f"{p.name:<18} {100 * p.initial:8.2f} {100 * p.fitted:8.2f} {100 * p.change:+8.2f} {unc}  {p.how}"
            )
        return "\n".join(lines)


def fit_body(cameras, frames, backgrounds, initial: BodyModel | None = None, **options) -> BodyModel:
    """A :class:`BodyModel` fitted to ``frames`` of the subject (DESIGN.md).

    ``cameras``, ``backgrounds``: as for :class:`~armpose_gpu.Matcher` (one Camera and one background,
    or a list of each, one per view); ``frames``: a sequence of frames (or of per-view lists), ideally
    the guided sequence of docs/body-fit.md; ``initial``: where the fit starts (default: the adult
    defaults). ``options`` go to :class:`BodyFitter`. Raises ValueError, saying what motion is
    missing, when the frames do not show enough of it.
    """
    return BodyFitter(cameras, backgrounds, initial, **options).fit(frames).body


class BodyFitter:
    """Fits a body to a sequence of frames; :meth:`fit` returns a :class:`FitReport`.

    Parameters
    ----------
    cameras, backgrounds : as for the Matcher (one, or one per view)
    initial : the body to start from (default: ``BodyModel()``)
    frames : how many frames of the sequence the fit uses, chosen by diversity
    stride : match every ``stride``-th frame of the sequence (the candidates)
    tolerance : the fit stops when every parameter's step is below this (metres)
    max_rounds : at most this many rounds over the parameters
    progress : called with (stage, done, total), stage "matching" or "fitting"
    backend, segmentation, cache_dir, poses, config, working_width, gpu : as for the Matcher
    """

    def __init__(
        self,
        cameras: Camera | Sequence[Camera],
        backgrounds,
        initial: BodyModel | None = None,
        *,
        frames: int = 16,
        stride: int = 2,
        tolerance: float = 0.004,
        max_rounds: int = 8,
        progress=None,
        backend: str = "wgpu",
        segmentation=None,
        cache_dir=None,
        poses=None,
        config=None,
        working_width: int | None = 640,
        gpu=None,
    ) -> None:
        from ..matching.matcher import Matcher

        if initial is not None and not isinstance(initial, BodyModel):
            raise ValueError(f"initial must be an armpose_gpu.BodyModel, got {type(initial).__name__}")
        if int(frames) != frames or frames < 4:
            raise ValueError(f"frames must be an integer >= 4 (the frames the fit uses), got {frames!r}")
        if int(stride) != stride or stride < 1:
            raise ValueError(f"stride must be an integer >= 1, got {stride!r}")
        if not (np.isfinite(tolerance) and 0 < tolerance < 0.05):
            raise ValueError(f"tolerance must be in metres, between 0 and 0.05, got {tolerance!r}")
        self.initial = initial or BodyModel()
        self.n_frames = int(frames)
        self.stride = int(stride)
        self.tolerance = float(tolerance)
        self.max_rounds = int(max_rounds)
        self._progress = progress
        self.limits = JointLimits()
        self.matcher = Matcher(
            cameras,
            self.initial,
            backend=backend,
            segmentation=segmentation,
            cache_dir=cache_dir,
            poses=poses,
            config=config,
            working_width=working_width,
            gpu=gpu,
        )
        self.matcher.set_background(backgrounds)

    def _tell(self, stage: str, done: int, total: int) -> None:
        if self._progress is not None:
            self._progress(stage, done, total)

    # -- 1. poses with the initial body ----------------------------------------------------------
    def _match(self, frames) -> tuple[list[FitFrame], int]:
        """Every ``stride``-th of ``frames`` (any iterable: a video is read as it goes) matched with the
        initial body; returns the frames where an arm is found alone in its region, and how many
        frames there were."""
        m = self.matcher
        m.reset_tracking()
        # how many frames there are: a list's length, a video's count (armpose_gpu.app.video), else unknown
        total = len(frames) if hasattr(frames, "__len__") else getattr(frames, "count", None)
        picked = None if not total else len(range(0, total, self.stride))
        found = []
        seen = done = 0
        for i, frame in enumerate(frames):
            seen += 1
            if i % self.stride:
                continue
            m.match_frame(frame)
            done += 1
            if picked and done < picked:
                self._tell("matching", done, picked)
            # an arm counts in a view where it is found alone in its region and lies flat to the camera:
            # only there does its image show its links' lengths (an arm toward the camera hides them in
            # a depth the silhouette cannot show, and its pose would bend the body to fit a wrong guess)
            sees = np.array(
                [
                    [
                        a.status == Status.FOUND and a.usable and _flat(v.work_camera, self.initial, m._previous, s)
                        for s, a in enumerate(v.last_segmentation.arms)
                    ]
                    for v in m.views
                ]
            )
            if not sees.any():
                continue
            segs = [v.last_segmentation for v in m.views]
            found.append(
                FitFrame(
                    index=i,
                    pose=m._previous.copy(),
                    arms=[list(s.arms) for s in segs],
                    faces=[s.face for s in segs],
                    sees=sees,
                )
            )
        self._tell("matching", done, done)  # done (a video may hold fewer frames than it said)
        return found, seen

    def fit(self, frames) -> FitReport:
        """Fit the body to ``frames`` (an iterable of frames, or of per-view lists: a list, or a video's
        frames as they are read; every ``stride``-th is matched and none is kept)."""
        t0 = time.perf_counter()
        candidates, given = self._match(frames)
        if not given:
            raise ValueError("no frames to fit the body to: give the frames of the guided sequence (docs/body-fit.md)")
        check_motion(candidates, given)
        # the shoulders where the straight arms' lines meet (in every candidate frame), else by the score
        points, line_rms = shoulder_points(candidates)
        camera = self.matcher.views[0].work_camera
        shoulders = shoulders_from_points(camera, points) if len(points) == 2 else {}
        self._scored_shoulders = len(shoulders) < 2
        # the reach where the straight arms end, from those shoulders, else by the score
        reach = None
        if shoulders:
            at = _shoulder_joints(_apply(self.initial, shoulders) or self.initial)
            reach = reach_from_lines([v.work_camera for v in self.matcher.views], candidates, at)
            if reach is not None and not abs(reach[0] / self.initial.arm_length - 1) < MAX_CHANGE:
                reach = None  # not this subject's arms (a blob, a sleeve taken for skin)
        self._scored_reach = reach is None
        self._scored_elbow = True
        chosen = diverse_frames(candidates, self.n_frames)
        t1 = time.perf_counter()
        views = self.matcher.views
        fs = FrameSet(
            chosen,
            [v.work_camera for v in views],
            self.matcher._backend,
            views[0].scoring,
            views[0].segmenter.params,
            self.limits,
        )
        alternatives = self._alternatives(fs)
        self._rounds_done, self._rounds_total = 0, OUTER_ROUNDS * self.max_rounds + CHAIN_ROUNDS
        body = self.initial
        poses, scores = fs.refine([body], fs.poses[None], 3, 0.05, 0.025)
        before = float(np.nanmean(scores))
        poses = poses[0]
        upper = None
        if shoulders:
            values = dict(shoulders)
            if reach is not None:
                for n in ("upper_arm_length", "forearm_length", "hand_length"):
                    values[n] = getattr(body, n) * reach[0] / body.arm_length
            body = _apply(body, values) or _apply(body, shoulders) or body
            got, _ = self._settle(fs, [body], poses, alternatives)
            poses = got[0]
            if reach is not None:
                # the elbow where the bent arms' two lines cross, from the poses under the measured reach
                upper = upper_arm_from_bends(camera, candidates, body, _shoulder_joints(body))
                if upper is not None and 0.3 * reach[0] < upper[0] < 0.55 * reach[0]:
                    lower = reach[0] - upper[0]
                    frac = body.forearm_length / (body.forearm_length + body.hand_length)
                    moved = _apply(
                        body,
                        {
                            "upper_arm_length": upper[0],
                            "forearm_length": frac * lower,
                            "hand_length": (1 - frac) * lower,
                        },
                    )
                    if moved is not None:
                        body = moved
                        self._scored_elbow = False
                        got, _ = self._settle(fs, [body], poses, alternatives)
                        poses = got[0]
                else:
                    upper = None
        # radii, head and wrist from the regions' widths, the lengths by the score, the widths again
        body, shape, wrist = self._measure(fs, body, poses)
        rounds = 0
        for _ in range(OUTER_ROUNDS):
            body, poses, r = self._descend(fs, body, poses, alternatives)
            rounds += r
            body, shape, wrist = self._measure(fs, body, poses)
        body, poses, polish = self._descend(fs, body, poses, alternatives, chain=True)
        rounds += polish
        body, shape, wrist = self._measure(fs, body, poses)
        got, scores = fs.refine([body], poses[None], 2, 0.03, 0.015)
        poses = got[0]
        after = float(np.nanmean(scores))
        unc = self._uncertainty(
            fs, body, poses, wrist, None if reach is None else reach[1], None if upper is None else upper[1]
        )
        if shoulders:
            unc.update(_shoulder_uncertainty(camera, body, points, line_rms))
        params = []
        for name in SCORED_PARAMETERS:
            how = "score"
            if name in ("forearm_length", "hand_length"):
                how = "score + wrist" if wrist[0] is not None else "score, initial proportion"
            if name in ("upper_arm_length", "forearm_length", "hand_length") and reach is not None:
                how = "reach of the straight arms; " + ("elbow of the bent arms" if upper is not None else how)
                if name != "upper_arm_length" and upper is not None:
                    how += "; wrist" if wrist[0] is not None else "; initial proportion"
            elif name.startswith("shoulder") and shoulders:
                how = "lines of the straight arms"
            params.append(FitParameter(name, getattr(self.initial, name), getattr(body, name), unc[name], how))
        for name in shape.values:
            params.append(
                FitParameter(
                    name, getattr(self.initial, name), getattr(body, name), shape.uncertainty[name], "measured"
                )
            )
        body = dataclasses.replace(body, name=f"fitted to {len(chosen)} frames from {self.initial.name}")
        t2 = time.perf_counter()
        self._tell("fitting", self._rounds_total, self._rounds_total)
        return FitReport(
            body=body,
            initial=self.initial,
            parameters=params,
            frames_used=[f.index for f in chosen],
            frames_given=given,
            score_before=before,
            score_after=after,
            rounds=rounds,
            seconds={"matching": t1 - t0, "fitting": t2 - t1, "total": t2 - t0},
        )

    def _alternatives(self, fs: FrameSet) -> list:
        """Per frame and arm, the pose rows (n, 10) of the templates (the initial body's library) that score
        best on its input in any view: where a frame's pose may lie when the body has changed."""
        from ..matching.prefilter import prefilter

        out = []
        for k, frame in enumerate(fs.frames):
            per_arm = []
            for s in (0, 1):
                rows = []
                for v, view in enumerate(self.matcher.views):
                    if not fs.sees[k, v, s]:
                        continue
                    lib = view.library
                    cands, _ = prefilter(lib, s, frame.arms[v][s].bbox, self.matcher.config)
                    if not len(cands):
                        continue
                    sc = fs.scorings[k][v].templates([cands], [s])
                    best = cands[np.argsort(sc)[:ALTERNATIVES]]
                    rows.append(lib.poses[lib.pose_index[best]])
                per_arm.append(np.concatenate(rows) if rows else np.zeros((0, 10)))
            out.append(per_arm)
        return out

    def _settle(self, fs: FrameSet, bodies: list, poses: np.ndarray, alternatives: list):
        """Every frame's pose for each of ``bodies``: each arm moved to the best (drawn bones, under that
        body) of its current pose in ``poses`` (K, 10) and its ``alternatives``, then refined as the
        matcher refines. The poses a changed body calls for lie beyond the reach of small steps (a
        shorter upper arm tilts the arm toward the camera), so every trial body gets them anew.
        Returns (poses (T, K, 10), scores (T, K, 2))."""
        rows, sides, owner = [], [], []
        for t in range(len(bodies)):
            for k in range(len(fs)):
                for s in (0, 1):
                    if not fs.active[k, s]:
                        continue
                    cand = np.tile(poses[k], (1 + len(alternatives[k][s]), 1))
                    cand[1:, ARM[s]] = alternatives[k][s][:, ARM[s]]
                    rows.append(cand)
                    sides.append(np.full(len(cand), s))
                    owner.append(np.repeat([[t, k, s]], len(cand), axis=0))
        out = np.repeat(poses[None], len(bodies), axis=0)
        if rows:
            rows, sides, owner = np.concatenate(rows), np.concatenate(sides), np.concatenate(owner)
            sc = fs._score_rows(bodies, rows, sides, owner, out)
            key = owner[:, 0] * 2 * len(fs) + owner[:, 1] * 2 + owner[:, 2]
            order = np.lexsort((sc, key))
            first = order[np.r_[True, key[order][1:] != key[order][:-1]]]  # the best row of each (t, k, s)
            for j in first:
                t, k, s = owner[j]
                out[t, k, ARM[s]] = rows[j, ARM[s]]
        cfg = self.matcher.config
        return fs.refine(bodies, out, SETTLE_STEPS, cfg.shoulder_step, cfg.elbow_step)

    def _measure(self, fs: FrameSet, body: BodyModel, poses: np.ndarray):
        """``body`` with its radii, head and wrist measured in the frames at ``poses``."""
        shape = measure_shape(fs, body, poses)
        body = _apply(body, shape.values) or body
        wrist = wrist_fraction(fs, body, poses)
        if wrist[0] is not None:
            lower = body.forearm_length + body.hand_length
            split = _apply(body, {"forearm_length": wrist[0] * lower, "hand_length": (1 - wrist[0]) * lower})
            body = split or body
        return body, shape, wrist

    # -- 5. lengths by the bone score ------------------------------------------------------------
    def _descend(self, fs: FrameSet, body: BodyModel, poses: np.ndarray, alternatives: list, *, chain: bool = False):
        """Coordinate descent of the body along ``_directions``: each trial body re-refines every frame's
        pose (drawn bones, two steps) and is judged by the frames' total eq.(2): the drawn bones' (fast),
        or with ``chain`` the rendered chain's at those poses (the exact model of the input's skeleton;
        from steps of 1 cm). Returns (body, poses, rounds)."""
        steps = [
            CHAIN_STEP if chain else step
            for _, _, step in _directions(body, self._scored_shoulders, self._scored_reach, self._scored_elbow)
        ]
        rounds = 0
        for _ in range(CHAIN_ROUNDS if chain else self.max_rounds):
            rounds += 1
            self._rounds_done += 1
            self._tell("fitting", min(self._rounds_done, self._rounds_total - 1), self._rounds_total)
            for d in range(len(steps)):
                direction = _directions(body, self._scored_shoulders, self._scored_reach, self._scored_elbow)[d][1]
                h = steps[d]
                if h < self.tolerance:
                    continue
                trials = [body]
                for sign in (-1.0, 1.0):
                    b = self._moved(body, direction, sign * h)
                    if b is not None:
                        trials.append(b)
                if len(trials) == 1:
                    steps[d] = h / 2
                    continue
                got, sc = self._settle(fs, trials, poses, alternatives)
                if chain:
                    sc = fs.chain_score(trials, got)
                totals = np.nansum(sc, axis=(1, 2))
                best = int(np.argmin(totals))
                poses = got[best]
                if best == 0:
                    steps[d] = h / 2
                else:
                    body = trials[best]
            if all(h < self.tolerance for h in steps):
                break
        return body, poses, rounds

    def _moved(self, body: BodyModel, direction: dict, amount: float) -> BodyModel | None:
        """``body`` moved by ``amount`` along ``direction``, or None where a field leaves its allowed range
        or no valid body results (the shirt's torso narrows with the shoulders)."""
        values = {}
        for name, weight in direction.items():
            value = getattr(body, name) + weight * amount
            start = getattr(self.initial, name)
            lo, hi = start * (1 - MAX_CHANGE), start * (1 + MAX_CHANGE)
            if name == "sleeve_length":
                lo, hi = 0.0, 0.8 * body.upper_arm_length
            if not (lo <= value <= hi):
                return None
            values[name] = value
        return _apply(body, values)

    # -- 6. uncertainty ---------------------------------------------------------------------------
    def _uncertainty(
        self, fs: FrameSet, body: BodyModel, poses: np.ndarray, wrist, reach_se=None, upper_se=None
    ) -> dict:
        """Standard errors (metres) of the scored fields: along each direction of the descent, each
        frame's own best move (a parabola through its scores at -h, 0, +h), their robust spread over
        the frames; the forearm's and hand's add the wrist's; ``reach_se``, ``upper_se``: the measured
        reach's and upper arm's, where they were measured."""
        h = 2 * self.tolerance
        along = {}
        for label, direction, _ in _directions(body):
            trials = [self._moved(body, direction, -h), body, self._moved(body, direction, h)]
            if any(t is None for t in trials):
                along[label] = float("nan")
                continue
            _, sc = fs.refine(trials, np.repeat(poses[None], 3, axis=0), 2, 0.03, 0.015)
            f = np.nansum(sc, axis=2)  # (3, K): each frame's score at -h, 0, +h
            curv = f[0] + f[2] - 2 * f[1]
            ok = curv > 1e-9
            if ok.sum() < 3:
                along[label] = float("nan")
                continue
            vertex = np.clip(h * (f[0, ok] - f[2, ok]) / (2 * curv[ok]), -3 * h, 3 * h)
            mad = np.median(np.abs(vertex - np.median(vertex)))
            along[label] = float(max(1.4826 * mad / np.sqrt(ok.sum()), 1e-4))
        if reach_se is not None:
            along["reach"] = reach_se
        if upper_se is not None:
            along["elbow"] = upper_se
        lower = body.forearm_length + body.hand_length
        frac = body.forearm_length / lower
        reach = along["reach"] * lower / (lower + body.upper_arm_length)
        frac_se = wrist[1] if wrist[0] is not None else float("nan")
        return {
            "shoulder_width": along["shoulder width"],
            "shoulder_height": along["shoulder height"],
            "upper_arm_length": float(
                np.hypot(along["elbow"], along["reach"] * body.upper_arm_length / (lower + body.upper_arm_length))
            ),
            "forearm_length": float(
                np.sqrt((frac * along["elbow"]) ** 2 + (frac * reach) ** 2 + (lower * frac_se) ** 2)
            ),
            "hand_length": float(
                np.sqrt(((1 - frac) * along["elbow"]) ** 2 + ((1 - frac) * reach) ** 2 + (lower * frac_se) ** 2)
            ),
            "sleeve_length": along["sleeve"],
        }


def _shoulder_uncertainty(camera: Camera, body: BodyModel, points: dict, rms: float) -> dict:
    """Standard errors (metres) of the shoulders from their lines: the lines' rms distance from their
    meeting points over the square root of their count, in metres at the shoulder."""
    lines = min(n for _, n in points.values())
    scale = (
        float(
            np.linalg.norm(
                np.diff(
                    camera.project(np.array([[0, body.shoulder_height, 0], [0.1, body.shoulder_height, 0]])), axis=0
                )
            )
        )
        / 0.1
    )
    se = rms / np.sqrt(lines) / max(scale, 1e-9)
    return {"shoulder_width": float(np.sqrt(2) * 2 * se / 2), "shoulder_height": float(se)}


# an arm whose upper arm and forearm lie within this angle of the image plane shows their lengths
FLAT_DEG = 30.0


def _flat(camera: Camera, body: BodyModel, pose: np.ndarray, side: int) -> bool:
    """The upper arm and forearm of arm ``side`` in ``pose`` lie within FLAT_DEG of ``camera``'s image
    plane (the angle between each link and the ray to its middle is at least 90 - FLAT_DEG degrees)."""
    j = forward_kinematics(body, pose)[0, side]
    for a, b in ((j[0], j[1]), (j[1], j[2])):
        d = (b - a) / np.linalg.norm(b - a)
        ray = (a + b) / 2 - camera.center
        if abs(d @ ray) / np.linalg.norm(ray) > np.sin(np.radians(FLAT_DEG)):
            return False
    return True


def _shoulder_joints(body: BodyModel) -> dict:
    """{side: (3,)} the shoulder joints' world points."""
    return {s: np.array(body.shoulder_position(side)) for s, side in enumerate(SIDES)}


def _apply(body: BodyModel, values: dict) -> BodyModel | None:
    """``body`` with ``values`` replaced; the torso's width follows the shoulders' (kept the same
    fraction of it), the sleeve stays shorter than the upper arm; None where no valid body results."""
    new = dict(values)
    if "shoulder_width" in new:
        new["torso_width"] = body.torso_width * new["shoulder_width"] / body.shoulder_width
    try:
        return dataclasses.replace(body, **new)
    except ValueError:
        return None
