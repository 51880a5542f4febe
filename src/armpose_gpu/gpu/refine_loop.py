"""Wrapper of shaders/refine_loop.wgsl: the whole refinement with drawn bones in one submit.

:func:`armpose_gpu.matching.refinement.refine_bones` with a
:class:`~armpose_gpu.matching.scorers.BoneScorer` is the reference: per iteration
the host makes 2 x 16 perturbations, draws their bones, submits one dispatch
of ``bones_main`` and reads the scores back to choose. Here all of it stays on
the GPU: per iteration ``perturb_main`` (the poses, their bones and boxes in
``bones_main``'s table), ``bones_main`` and ``choose_main`` (the next iterate),
every iteration recorded into one command encoder, the arms' state read back
once. What hides each arm is found on the host once, for the start (as
``BoneScorer.hold_visibility``), and held for every iteration.

The state and the poses are f32 here and f64 on the host: the same steps, and
near-ties may go the other way (tests/matching/test_refine_loop.py holds the
two to each other).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import wgpu

from .kernel import STORAGE_RO, STORAGE_RW, UNIFORM, GrowBuffer, Kernel, Readback, open_pass, submit

__all__ = [
    "RefineLoop",
    "LoopRun",
    "run_views",
    "run_and_search",
    "run_starts",
    "PER_ARM",
    "VIEW_STRIDE",
    "MAX_VIEW_SCORES",
    "MAX_STARTS",
]

PER_ARM = 17  # candidates per arm and iteration: the current pose, 8 shoulder and 8 elbow perturbations
# each view's f32 scores in the lead's scores buffer start at a multiple of this: 256 bytes, the largest
# storage-buffer offset alignment WebGPU allows, so that each view's bones_main writes there itself
VIEW_STRIDE = 64
MAX_STARTS = 8  # the poses one run refines side by side (run_starts; LoopParams.vis has room for their arms)

LOOP_PARAMS = np.dtype([(name, "<f4", 4) for name in (
    "cam0", "cam1", "cam2", "shoulder0", "shoulder1", "lengths", "bone", "steps", "limits"
)] + [("image", "<i4", 4), ("views", "<i4", 4), ("vis", "<f4", (6 * MAX_STARTS, 4))])  # fmt: skip
MAX_VIEW_SCORES = 4  # the views whose eq.(2) an arm's state keeps
# per arm: shoulder quaternion; elbow, steps, best score; active, iterations, rescore, moved; the start's
# score (the first iteration's) and the gate of a search recorded after the loop (score.wgsl main); the
# best score's terms, eq.(2) in each of the first MAX_VIEW_SCORES views
ARM_STATE = np.dtype(
    [("q", "<f4", 4), ("e", "<f4", 4), ("flags", "<i4", 4), ("start", "<f4", 4), ("views", "<f4", MAX_VIEW_SCORES)]
)
CANDIDATES = 2 * PER_ARM  # per start


def view_stride(starts: int) -> int:
    """Scores between one view's and the next's in the lead's buffer for a run of ``starts`` poses."""
    return -(-CANDIDATES * starts // VIEW_STRIDE) * VIEW_STRIDE


class RefineLoop(Kernel):
    """The refinement loop of one view: its :class:`~armpose_gpu.gpu.score.ScoreKernel` (its inputs,
    its bone table and its ``bones_main``), ``camera`` (the working camera) and ``body``. Several views
    refine together with :func:`run_views`."""

    shader = "refine_loop"
    bindings = (UNIFORM, STORAGE_RW, STORAGE_RW, STORAGE_RW, STORAGE_RO)
    entry_points = ("perturb_main", "choose_main")

    def __init__(self, score_kernel, camera, body) -> None:
        super().__init__(score_kernel.gpu)
        from ..matching.bone import END_RADII, START_RADII

        self.score = score_kernel
        self.camera = camera
        d = self.device
        self.params = d.create_buffer(
            label="refine_loop.params",
            size=LOOP_PARAMS.itemsize,
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
        )
        usage = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST | wgpu.BufferUsage.COPY_SRC
        # the state, the poses and every view's scores: this view's when it leads a run of several
        self.state = GrowBuffer(d, usage, label="refine_loop.state", min_size=2 * ARM_STATE.itemsize)
        self.poses = GrowBuffer(d, wgpu.BufferUsage.STORAGE, label="refine_loop.poses", min_size=32 * CANDIDATES)
        self.scores = GrowBuffer(d, usage, label="refine_loop.scores", min_size=4 * CANDIDATES)
        self.readback = Readback(d, label="refine_loop.readback")
        p = np.zeros((), LOOP_PARAMS)
        p["cam0"], p["cam1"], p["cam2"] = np.asarray(camera.C, dtype=np.float64)
        p["shoulder0"][:3] = body.shoulder_position("left")
        p["shoulder1"][:3] = body.shoulder_position("right")
        p["lengths"][:3] = (body.upper_arm_length, body.forearm_length, body.hand_length)
        p["bone"][:2] = (
            min(body.sleeve_length + START_RADII * body.upper_arm_radius, 0.9 * body.upper_arm_length),
            min(END_RADII * body.hand_radius, 0.9 * body.hand_length),
        )
        self._base = p
        self.warm_up()

    def warm_up(self) -> None:
        """Dispatch every entry point once (lavapipe compiles a pipeline on its first dispatch): the
        rest pose with no arm to refine, for one iteration."""
        from ..matching.config import MatchConfig
        from ..model.pose import JointLimits, Pose

        self.run(Pose.rest().to_array(), [False, False], None, MatchConfig(refine_iterations=1), JointLimits(), 1)

    def run(
        self, pose: np.ndarray, found, visible: np.ndarray | None, config, limits, radius: int, tracked=(False, False)
    ):
        """Refine the ``found`` arms of ``pose`` (10,) from scratch (their scores taken in the first
        iteration), ``visible`` (2, 3, 2) each arm's visible stretches (None: all of every link);
        ``tracked``: the arms that start from the previous frame's pose (MatchConfig.first_steps).
        Returns (pose, scores (2,) with inf for an arm not refined, iterations per arm), as ``refine``."""
        sees = np.array([found], dtype=bool)
        return run_views([self], pose, sees, [visible], config, limits, [radius], tracked=tracked)

    def _write_params(self, sees: np.ndarray, visibles: list, config, limits, radius: int) -> None:
        """This view's uniform for a run of ``len(visibles)`` starts, ``visibles[p]`` start p's (2, 3, 2)
        visible stretches in this view (None: all of every link)."""
        p = self._base.copy()
        n = len(visibles)
        p["steps"][:2] = (config.step_shrink, 0.0)  # each arm's smallest step is in its state
        p["limits"][:2] = (limits.elbow_min, limits.elbow_max)
        p["image"] = (*self.camera.image_size, int(radius), n)
        bits = [int(sum(1 << u for u in range(len(sees)) if sees[u, s])) for s in (0, 1)]
        p["views"] = (len(sees), *bits, view_stride(n))
        for k, visible in enumerate(visibles):
            vis = np.tile([0.0, 1.0], (2, 3, 1)) if visible is None else np.asarray(visible, dtype=np.float64)
            hidden = np.isnan(vis[..., 0])
            p["vis"][6 * k : 6 * k + 6, :2] = np.where(hidden[..., None], 0.0, vis).reshape(6, 2)
            p["vis"][6 * k : 6 * k + 6, 2] = hidden.reshape(6)
        self.device.queue.write_buffer(self.params, 0, p.tobytes())


def run_views(loops: list, pose: np.ndarray, sees, visibles: list, config, limits, radii: list, tracked=(False, False)):
    """The refinement of ``pose`` over views (one :class:`RefineLoop` each, on one device), all its
    iterations in one submit: per iteration every view's perturbations and bones, then the choice by
    the mean over the views that see the arm (``sees`` (V, 2)); ``tracked``: the arms that start from
    the previous frame's pose. Returns (pose, scores, iterations)."""
    got = run_and_search(loops, pose, sees, visibles, config, limits, radii, tracked=tracked)
    return got.pose, got.scores, got.iterations


@dataclass
class LoopRun:
    """What :func:`run_and_search` found: the refined ``pose`` (10,), ``scores`` (2,) (inf for an arm not
    refined) and ``iterations`` (2,), as ``refine``; ``start`` (2,) the start pose's score per arm (its
    first iteration's, the mean over the views that see the arm; inf for an arm not refined);
    ``searched`` each search's eq.(2) per candidate (float64; SKIPPED for a gated arm's); ``views`` (V, 2)
    each view's eq.(2) of the refined arm, the terms of its score's mean (float64; meaningful where the view
    sees the arm and the arm was refined; None with more than MAX_VIEW_SCORES views)."""

    pose: np.ndarray
    scores: np.ndarray
    iterations: np.ndarray
    start: np.ndarray
    searched: list = field(default_factory=list)
    views: np.ndarray | None = None


def run_and_search(
    loops: list,
    pose: np.ndarray,
    sees,
    visibles: list,
    config,
    limits,
    radii: list,
    *,
    gates=None,
    searches=(),
    refine: bool = True,
    tracked=(False, False),
) -> LoopRun:
    """:func:`run_views`, and after the loop, in the same submit, the template search of ``searches``
    (one (ScoreKernel, candidates) per view whose templates are to be scored, each against its own
    inputs): tracking, the search and a refinement in one round trip.

    ``gates`` (2,): a first pass scores only the starts. An arm whose start scores at most its gate
    (tracked: the previous frame's pose still fits) has its candidates skipped on the GPU (scored
    SKIPPED) instead of scored. The refinement goes on only when every gated arm is tracked; else
    every arm keeps its start with 0 iterations (it is refined from the start the search gives, on
    which the other arm's occlusion depends). None, or negative gates: the ungated run.

    ``refine`` False (with gates): only the starts' pass is recorded (every arm 0 iterations): where
    tracking is expected to fail, the iterations would do no work and cost their passes.

    ``tracked[s]``: arm ``s`` starts from the previous frame's pose, with MatchConfig.first_steps's
    finer first steps; each arm stops once its shoulder step falls below min_step_fraction of its
    first."""
    runs = _run(
        loops,
        np.asarray(pose, dtype=np.float64)[None],
        sees,
        [[vis] for vis in visibles],
        config,
        limits,
        radii,
        gates=gates,
        searches=searches,
        refine=refine,
        tracked=tracked,
    )
    return runs[0]


def run_starts(loops: list, poses, sees, visibles: list, config, limits, radii: list) -> list:
    """The refinement of each of ``poses`` (P, 10) over the views, side by side in one submit (several
    submits past MAX_STARTS): the same steps as :func:`run_views` of each pose alone, from scratch (no
    arm tracked). ``visibles[v][p]``: pose p's (2, 3, 2) visible stretches in view v (None: all of every
    link). Returns one :class:`LoopRun` per pose, in order."""
    poses = np.atleast_2d(np.asarray(poses, dtype=np.float64))
    runs: list = []
    for at in range(0, len(poses), MAX_STARTS):
        part = slice(at, at + MAX_STARTS)
        runs += _run(loops, poses[part], sees, [list(vis[part]) for vis in visibles], config, limits, radii)
    return runs


def _run(
    loops: list,
    poses: np.ndarray,
    sees,
    visibles: list,
    config,
    limits,
    radii: list,
    *,
    gates=None,
    searches=(),
    refine: bool = True,
    tracked=(False, False),
) -> list:
    """The loop of :func:`run_and_search` over P = len(``poses``) <= MAX_STARTS starts, chain 2 p + s the
    state of start p's arm s (``tracked`` applies to every start; ``gates`` and ``searches`` only to a run
    of one start, whose arms score.wgsl's gate reads); one LoopRun per start."""
    from ..model.pose import ELBOW, SHOULDER

    n = len(poses)
    if not 1 <= n <= MAX_STARTS:
        raise ValueError(f"a run refines 1 to {MAX_STARTS} starts, got {n}")
    if n > 1 and (gates is not None or len(searches)):
        raise ValueError("gates and searches go with one start: score.wgsl's gate reads start 0's arms")
    lead = loops[0]
    sees = np.asarray(sees, dtype=bool)
    found = sees.any(axis=0)
    state = np.zeros(2 * n, ARM_STATE)
    first, stop = config.first_steps(tracked), config.stop_steps(tracked)
    for p, pose in enumerate(poses):
        for s in (0, 1):
            a = 2 * p + s
            state["q"][a] = pose[SHOULDER[s]]
            state["e"][a] = (pose[ELBOW[s]], first[s, 0], first[s, 1], np.inf)
            state["flags"][a] = (int(found[s]), 0, 1, 0)
            # the arm stops when its shoulder step is below stop[s, 0]
            state["start"][a] = (np.inf, -1.0 if gates is None else gates[s], stop[s, 0], 0.0)
    lead.state.write(state)
    candidates, stride = CANDIDATES * n, view_stride(n)
    lead.poses.ensure(32 * candidates)
    lead.scores.ensure(4 * stride * len(loops))
    searches = [(kernel, np.ascontiguousarray(c, dtype=np.uint32)) for kernel, c in searches]
    for kernel, c in searches:  # every buffer the search writes made before any pass is recorded
        kernel.prepare_templates(max(len(c), candidates))
    groups = []
    for v, loop in enumerate(loops):
        loop._write_params(sees, visibles[v], config, limits, radii[v])
        loop.score.bone_table.ensure(5 * 16 * candidates)
        loop.score.prepare_bones(candidates)  # its uniform and its scores' room, before any pass
        groups.append(
            loop._bind(("run", id(lead)), [loop.params, lead.state, loop.score.bone_table, lead.poses, lead.scores])
        )
    enc = lead.device.create_command_encoder()
    gated = gates is not None and max(gates) >= 0
    passes = config.refine_iterations
    if gated:  # a first pass that scores the starts; without refine the only one
        passes = 1 + (config.refine_iterations if refine else 0)
    # every iteration of every view in one compute pass, each view's bones_main writing its scores
    # into the lead's buffer (view v's from stride x v), which choose_main reads
    bones = [
        loop.score.bones_group((lead.scores, 4 * stride * v, 4 * candidates), ("loop", id(lead), v, n))
        for v, loop in enumerate(loops)
    ]
    lanes = -(-candidates // 64)  # perturb_main's workgroups of 64 lanes
    pass_ = open_pass(enc, "refine_loop")
    for _ in range(passes):
        for v, loop in enumerate(loops):
            loop._dispatch(enc, groups[v], lanes, entry="perturb_main", into=pass_)
            loop.score.encode_bones_table(enc, candidates, group=bones[v], into=pass_)
        lead._dispatch(enc, groups[0], 1, entry="choose_main", into=pass_)
    if pass_ is not None:
        pass_.end()
    nbytes = 2 * n * ARM_STATE.itemsize
    sizes = []
    for kernel, c in searches:
        sizes.append(kernel.encode_templates(enc, c, gate=lead.state) if len(c) else 0)
    lead.readback.prepare(nbytes + sum(sizes))
    lead.readback.copy(enc, lead.state.buffer, nbytes)
    offset = nbytes
    for (kernel, _), size in zip(searches, sizes):
        if size:
            lead.readback.copy(enc, kernel.scores.buffer, size, dst_offset=offset)
        offset += size
    submit(lead.device, [enc.finish()])
    data = lead.readback.read(offset)
    states = np.frombuffer(data[:nbytes], ARM_STATE).reshape(n, 2)
    searched, at = [], nbytes
    for size in sizes:
        searched.append(np.frombuffer(data[at : at + size], np.float32).astype(np.float64))
        at += size
    n_views = len(loops)
    runs = []
    for pose, out in zip(poses, states):
        result = np.array(pose, dtype=np.float64)
        for s in (0, 1):
            if found[s] and out["flags"][s, 3]:  # an arm that took no step keeps its pose exactly
                result[SHOULDER[s]] = out["q"][s]
                result[ELBOW[s]] = out["e"][s, 0]
        runs.append(
            LoopRun(
                result,
                out["e"][:, 3].astype(np.float64),
                out["flags"][:, 1].astype(int),
                out["start"][:, 0].astype(np.float64),
                searched,
                out["views"][:, :n_views].T.astype(np.float64) if n_views <= MAX_VIEW_SCORES else None,
            )
        )
    return runs
