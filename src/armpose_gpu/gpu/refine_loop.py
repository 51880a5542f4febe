"""Wrapper of shaders/refine_loop.wgsl: the whole refinement with drawn bones in one submit.

:func:`armpose_gpu.matching.refinement.refine` with a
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

import numpy as np
import wgpu

from .kernel import STORAGE_RO, STORAGE_RW, UNIFORM, GrowBuffer, Kernel, Readback, submit

__all__ = ["RefineLoop", "PER_ARM"]

PER_ARM = 17  # candidates per arm and iteration: the current pose, 8 shoulder and 8 elbow perturbations

LOOP_PARAMS = np.dtype([(name, "<f4", 4) for name in (
    "cam0", "cam1", "cam2", "shoulder0", "shoulder1", "lengths", "bone", "steps", "limits"
)] + [("image", "<i4", 4)])  # fmt: skip
ARM_STATE = np.dtype([("q", "<f4", 4), ("e", "<f4", 4), ("flags", "<i4", 4), ("vis", "<f4", (3, 4))])


class RefineLoop(Kernel):
    """The refinement loop of one view's :class:`~armpose_gpu.gpu.score.ScoreKernel` (its inputs, its
    bone table and its ``bones_main``), for ``camera`` (the working camera) and ``body``."""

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
        self.state = GrowBuffer(d, usage, label="refine_loop.state", min_size=2 * ARM_STATE.itemsize)
        self.poses = GrowBuffer(d, wgpu.BufferUsage.STORAGE, label="refine_loop.poses", min_size=2 * PER_ARM * 32)
        self.readback = Readback(d, label="refine_loop.readback")
        p = np.zeros((), LOOP_PARAMS)
        C = np.asarray(camera.C, dtype=np.float64)
        p["cam0"], p["cam1"], p["cam2"] = C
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
        from types import SimpleNamespace

        from ..model.pose import JointLimits, Pose

        cfg = SimpleNamespace(step_shrink=0.5, min_step_fraction=0.2, shoulder_step=0.1, elbow_step=0.05)
        self.run(Pose.rest().to_array(), [False, False], None, SimpleNamespace(**vars(cfg), refine_iterations=1),
                 JointLimits(), 1)  # fmt: skip

    def run(self, pose: np.ndarray, found, visible: np.ndarray | None, config, limits, radius: int):
        """Refine the ``found`` arms of ``pose`` (10,) from scratch (their scores taken in the first
        iteration), ``visible`` (2, 3, 2) each arm's visible stretches (None: all of every link).
        Returns (pose, scores (2,) with inf for an arm not refined, iterations per arm), as ``refine``."""
        from ..model.pose import ELBOW, SHOULDER

        p = self._base.copy()
        p["steps"][:2] = (config.step_shrink, config.min_step_fraction * config.shoulder_step)
        p["limits"][:2] = (limits.elbow_min, limits.elbow_max)
        p["image"][:3] = (*self.camera.image_size, int(radius))
        self.device.queue.write_buffer(self.params, 0, p.tobytes())
        state = np.zeros(2, ARM_STATE)
        for s in (0, 1):
            state["q"][s] = pose[SHOULDER[s]]
            state["e"][s] = (pose[ELBOW[s]], config.shoulder_step, config.elbow_step, np.inf)
            state["flags"][s] = (int(bool(found[s])), 0, 1, 0)
            vis = np.array([[0.0, 1.0]] * 3) if visible is None else np.asarray(visible[s], dtype=np.float64)
            hidden = np.isnan(vis[:, 0])
            state["vis"][s, :, :2] = np.where(hidden[:, None], 0.0, vis)
            state["vis"][s, :, 2] = hidden
        self.state.write(state)
        n = 2 * PER_ARM
        self.score.bone_table.ensure(5 * 16 * n)
        self.poses.ensure(2 * 16 * n)
        enc = self.device.create_command_encoder()
        self.score.prepare_bones(n)  # the score kernel's uniform and its scores' room, before any pass
        group = self._bind("loop", [self.params, self.state, self.score.bone_table, self.poses, self.score.scores])
        for _ in range(config.refine_iterations):
            self._dispatch(enc, group, 1, entry="perturb_main")
            self.score.encode_bones_table(enc, n)
            self._dispatch(enc, group, 1, entry="choose_main")
        self.readback.prepare(self.state.size)
        self.readback.copy(enc, self.state.buffer, 2 * ARM_STATE.itemsize)
        submit(self.device, [enc.finish()])
        out = np.frombuffer(self.readback.read(2 * ARM_STATE.itemsize), ARM_STATE)
        result = np.array(pose, dtype=np.float64)
        for s in (0, 1):
            if found[s] and out["flags"][s, 3]:  # an arm that took no step keeps its pose exactly
                result[SHOULDER[s]] = out["q"][s]
                result[ELBOW[s]] = out["e"][s, 0]
        return result, out["e"][:, 3].astype(np.float64), out["flags"][:, 1].astype(int)
