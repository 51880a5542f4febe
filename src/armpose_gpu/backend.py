"""Where the kernels run: one backend object with one set of methods, handed to the stages.

A stage (the template library, the segmenter, the renderer, the scorers, the
template search) never asks which backend it has; it calls these methods:

``graded_chain(masks, *, dilate_radius, grade_radius)``
    section 2.4 on bool masks (n, h, w): dilate, thin, grade -> (n, h, w) uint8
    (the segmenter's input regions).
``render_graded(camera, body, poses, labels, offsets, size, params)``
    CG model images in windows: pose i's pixels of label ``labels[i]`` in the
    window of ``size`` at ``offsets[i]``, graded -> (n, h, w) uint8 (the renderer).
``scoring(library=None)``
    a :class:`Scoring`: the graded inputs of both arms, kept where this backend
    scores them, and eq.(2) against them of library templates, rendered poses
    and drawn bones. A Matcher has two, one at the working resolution (shared
    by the template search, tracking and refinement) and one for the coarse stage.

:class:`WgpuBackend` runs the WGSL kernels on one device and holds the kernel
wrappers the stages share (the silhouette kernel and the graded chain);
:class:`NumpyBackend` runs their NumPy references (the oracle; no GPU needed).
:func:`make_backend` makes one from its name, the public
``backend="wgpu" | "numpy"``.

This module sits beside ``gpu/`` and ``reference/`` rather than in either: it is
the one seam over both families of kernels.
"""

from __future__ import annotations

import numpy as np

from ._checks import check_backend
from .model.solids import Label
from .reference.bone import score_bone
from .reference.morphology import graded_chain as reference_graded_chain
from .reference.score import cross_term, eq2, score_library, sum_sq

__all__ = ["Backend", "WgpuBackend", "NumpyBackend", "Scoring", "WgpuScoring", "NumpyScoring", "make_backend"]


class Backend:
    """The methods every backend has (see the module docstring)."""

    name: str = ""
    gpu = None  # the Gpu the kernels run on (None: NumPy)

    def graded_chain(self, masks: np.ndarray, *, dilate_radius: int, grade_radius: int) -> np.ndarray:
        raise NotImplementedError

    def render_graded(self, camera, body, poses, labels, offsets, size, params) -> np.ndarray:
        raise NotImplementedError

    def start_graded(self, camera, body, poses, labels, offsets, size, params):
        """:meth:`render_graded` begun: returns a function that gives its result. On the GPU the batch
        runs while the host prepares the next one (at most two begun and not yet finished); here the
        work is done at once."""
        out = self.render_graded(camera, body, poses, labels, offsets, size, params)
        return lambda: out

    def label_masks(self, camera, body, poses, labels, offsets, size) -> np.ndarray:
        """(n, h, w) bool: pose i's pixels of label ``labels[i]`` in the window of ``size`` at ``offsets[i]``."""
        raise NotImplementedError

    def scoring(self, library=None, *, share=None) -> Scoring:
        """A new :class:`Scoring` of ``library``'s templates; ``share``: a Scoring of the same library whose
        copy of it this one uses (on the GPU the atlas, uploaded once), with inputs of its own."""
        raise NotImplementedError

    def bones_of_views(self, jobs: list) -> list:
        """eq.(2) of drawn bones in several views at once: ``jobs`` a list of (scoring, segments,
        boxes, sides, radius), one per view; returns one float64 array per job (on the GPU one submit)."""
        return [scoring.bones(seg, boxes, sides, radius) for scoring, seg, boxes, sides, radius in jobs]

    def templates_of_views(self, jobs: list) -> list:
        """:meth:`Scoring.templates` in several views at once: ``jobs`` a list of (scoring, candidates,
        arms), one per view; returns one float64 array per job (on the GPU one submit)."""
        return [scoring.templates(cands, arms) for scoring, cands, arms in jobs]

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"


class Scoring:
    """eq.(2) against the graded inputs of both arms, as one backend computes it.

    ``set_inputs(arms)`` takes two :class:`~armpose_gpu.segmentation.segmenter.ArmInput`-like
    objects (``graded``, ``bbox``, ``sum_p2``; ``graded`` None for none); the
    scores are float64 arrays.
    """

    library = None

    def set_inputs(self, arms) -> None:
        raise NotImplementedError

    def templates(self, candidates: list, arms: list) -> np.ndarray:
        """eq.(2) of the library templates ``candidates[k]`` against arm ``arms[k]``'s input, concatenated."""
        raise NotImplementedError

    def rendered(self, renderer, poses: np.ndarray, sides: np.ndarray) -> np.ndarray:
        """eq.(2) of arm ``sides[i]`` rendered by ``renderer`` (a ModelImageRenderer of the same backend) in
        ``poses[i]``.
        """
        raise NotImplementedError

    def bones(self, segments: np.ndarray, boxes: np.ndarray, sides: np.ndarray, radius: int) -> np.ndarray:
        """eq.(2) of drawn bones (``segments`` (N, 3, 2, 2) pixels, graded in ``boxes`` (N, 4)) against arm
        ``sides[i]``'s input.
        """
        raise NotImplementedError


# -- NumPy ------------------------------------------------------------------------------------------
class NumpyBackend(Backend):
    """The NumPy references of every kernel (:mod:`armpose_gpu.reference`)."""

    name = "numpy"

    def __init__(self, gpu=None) -> None:  # ``gpu`` is accepted and ignored: make_backend's one signature
        pass

    def graded_chain(self, masks, *, dilate_radius, grade_radius):
        return reference_graded_chain(masks, dilate_radius, grade_radius)

    def render_graded(self, camera, body, poses, labels, offsets, size, params):
        from .reference.silhouette import render_labels

        lab = render_labels(camera, body, poses, size=size, offsets=offsets)
        masks = lab == labels[:, None, None]
        return reference_graded_chain(masks, params.dilate_radius, params.grade_radius)

    def label_masks(self, camera, body, poses, labels, offsets, size):
        from .reference.silhouette import render_labels

        lab = render_labels(camera, body, poses, size=size, offsets=offsets)
        return lab == np.asarray(labels)[:, None, None]

    def scoring(self, library=None, *, share=None) -> NumpyScoring:
        return NumpyScoring(library)


class NumpyScoring(Scoring):
    """eq.(2) by :mod:`armpose_gpu.reference.score` and :mod:`armpose_gpu.reference.bone`."""

    def __init__(self, library=None) -> None:
        self.library = library
        self._inputs = None

    def set_inputs(self, arms) -> None:
        self._inputs = arms

    def templates(self, candidates, arms):
        inputs = self._inputs
        return np.concatenate(
            [
                score_library(inputs[s].graded, inputs[s].bbox, inputs[s].sum_p2, self.library, c)
                for s, c in zip(arms, candidates)
            ]
        )

    def rendered(self, renderer, poses, sides):
        crops = renderer.render(poses, sides)
        out = np.empty(len(poses))
        for i, c in enumerate(crops):
            a = self._inputs[sides[i]]
            m2 = sum_sq(c.image)
            cross = cross_term(a.graded, a.bbox, c.image, c.bbox) if c.image.size and a.graded is not None else 0.0
            out[i] = eq2(cross, a.sum_p2 if a.graded is not None else 0.0, m2)
        return out

    def bones(self, segments, boxes, sides, radius):
        out = np.empty(len(segments))
        for i in range(len(segments)):
            a = self._inputs[sides[i]]
            out[i] = score_bone(
                a.graded, a.bbox, a.sum_p2 if a.graded is not None else 0.0, segments[i], boxes[i], radius
            )
        return out


# -- wgpu -------------------------------------------------------------------------------------------
class WgpuBackend(Backend):
    """The WGSL kernels on ``gpu`` (default: the process-wide device).

    ``silhouette`` (:class:`~armpose_gpu.gpu.silhouette.SilhouetteKernel`) and ``chain``
    (:class:`~armpose_gpu.gpu.morphology.GradedChain`) are the kernel wrappers the
    stages share, made (and warmed up) here; each call of a stage ends in one
    blocking readback, so sharing their buffers is safe (and :meth:`start_graded`'s
    batch in flight is safe too: queue writes are ordered after its submit, and its
    result is in a staging buffer of its own).
    """

    name = "wgpu"

    def __init__(self, gpu=None) -> None:
        from .gpu import get_gpu
        from .gpu.morphology import GradedChain
        from .gpu.silhouette import SilhouetteKernel

        self.gpu = gpu or get_gpu()
        self.silhouette = SilhouetteKernel(self.gpu)
        self.chain = GradedChain(self.gpu)
        self._staging = None  # start_graded's two staging buffers, made on its first call
        self._in_flight: list = []  # those of batches begun and not finished

    def graded_chain(self, masks, *, dilate_radius, grade_radius):
        from .gpu.bitmask import words_for
        from .gpu.morphology import MAX_WINDOW_WORDS

        n, h, w = masks.shape
        if words_for(w) * h > MAX_WINDOW_WORDS:
            # windows beyond the GPU thinning kernel's workgroup memory (a region of both
            # arms and the face at a high working resolution) use the reference chain
            return reference_graded_chain(masks, dilate_radius, grade_radius)
        return self.chain.run(masks, dilate_radius=dilate_radius, grade_radius=grade_radius)

    def encode_graded(self, encoder, camera, body, poses, labels, offsets, size, params):
        """Record silhouette masks -> thin -> grade into ``encoder``; returns (n, buffer, nbytes, row stride in u32)."""
        w, h = size
        n, _ = self.silhouette.encode(encoder, camera, body, poses, size=(w, h), offsets=offsets, mask_labels=labels)
        buf, nbytes, stride = self.chain.encode(
            encoder,
            self.silhouette.labels,
            width=w,
            height=h,
            n=n,
            dilate_radius=params.dilate_radius,
            grade_radius=params.grade_radius,
            near=self.silhouette.last_tiles[:, :3],  # the arm's pixels lie in these tiles, the rest is 0
        )
        return n, buf, nbytes, stride

    def render_graded(self, camera, body, poses, labels, offsets, size, params):
        w, h = size
        enc = self.gpu.device.create_command_encoder()
        n, buf, nbytes, stride = self.encode_graded(enc, camera, body, poses, labels, offsets, size, params)
        data = self.chain.readback.submit_and_read(enc, buf, nbytes)
        return np.frombuffer(data, np.uint8).reshape(n, h, stride * 4)[:, :, :w]

    def start_graded(self, camera, body, poses, labels, offsets, size, params):
        """:meth:`render_graded` submitted, read back by the function returned. The next batch's
        encoding (queue writes, ordered after this submit) and submit may come before that read: the
        GPU then runs them back to back while the host crops one and encodes the other (the template
        build: host work about 1 s of a 640x480 library's 19 s). Two staging buffers alternate, so at
        most two may be begun and not yet finished."""
        from .gpu.kernel import GrowBuffer, Readback, submit

        if self._staging is None:
            self._staging = [Readback(self.gpu.device, label="graded.staging") for _ in range(2)]
        if len(self._in_flight) == len(self._staging):
            raise RuntimeError("start_graded: two batches are begun and not finished; finish one first")
        readback = next(r for r in self._staging if r not in self._in_flight)
        w, h = size
        enc = self.gpu.device.create_command_encoder()
        n, buf, nbytes, stride = self.encode_graded(enc, camera, body, poses, labels, offsets, size, params)
        readback.prepare(nbytes)
        readback.copy(enc, buf.buffer if isinstance(buf, GrowBuffer) else buf, nbytes)
        submit(self.gpu.device, [enc.finish()])
        self._in_flight.append(readback)

        def finish() -> np.ndarray:
            if readback not in self._in_flight:
                raise RuntimeError("start_graded: this batch was finished already")
            try:
                data = readback.read(nbytes)
            finally:
                self._in_flight.remove(readback)
            return np.frombuffer(data, np.uint8).reshape(n, h, stride * 4)[:, :, :w]

        return finish

    def label_masks(self, camera, body, poses, labels, offsets, size):
        from .gpu.bitmask import unpack

        bits = self.silhouette.render_masks(camera, body, poses, labels, size=size, offsets=offsets)
        return unpack(bits, int(size[0]))

    def scoring(self, library=None, *, share=None) -> WgpuScoring:
        from .gpu.score import ScoreKernel

        if share is not None:
            return WgpuScoring(ScoreKernel(None, self.gpu, share=share.kernel), library)
        return WgpuScoring(ScoreKernel(library, self.gpu), library)

    def bones_of_views(self, jobs: list) -> list:
        # every view's dispatch in one encoder, their scores copied side by side into one staging
        # buffer: one submit and one wait for all views (a refinement step of several views)
        enc = self.gpu.device.create_command_encoder()
        sizes = []
        for scoring, seg, boxes, sides, radius in jobs:
            sizes.append(scoring.kernel.encode_bones(enc, seg, boxes, sides, radius) if len(seg) else 0)
        return self._read_views(enc, [j[0] for j in jobs], sizes)

    def templates_of_views(self, jobs: list) -> list:
        # as bones_of_views: the template search of every view in one submit
        enc = self.gpu.device.create_command_encoder()
        sizes = []
        for scoring, cands, _ in jobs:
            c = np.concatenate(cands) if len(cands) else np.zeros(0, np.uint32)
            sizes.append(scoring.kernel.encode_templates(enc, c) if len(c) else 0)
        return self._read_views(enc, [j[0] for j in jobs], sizes)

    def _read_views(self, enc, scorings: list, sizes: list) -> list:
        """Submit ``enc`` (each scoring's kernel's dispatch recorded, ``sizes[i]`` bytes of scores), their
        scores copied side by side into one staging buffer and read in one wait: one float64 array each."""
        from .gpu.kernel import submit

        if not scorings:
            return []
        readback = scorings[0].kernel.readback
        readback.prepare(sum(sizes))
        offset = 0
        for scoring, nbytes in zip(scorings, sizes):
            if nbytes:
                readback.copy(enc, scoring.kernel.scores.buffer, nbytes, dst_offset=offset)
            offset += nbytes
        submit(self.gpu.device, [enc.finish()])
        data = np.frombuffer(readback.read(offset), np.float32) if offset else np.zeros(0, np.float32)
        out, start = [], 0
        for nbytes in sizes:
            out.append(data[start // 4 : (start + nbytes) // 4].astype(np.float64))
            start += nbytes
        return out


class WgpuScoring(Scoring):
    """eq.(2) by one :class:`~armpose_gpu.gpu.score.ScoreKernel` (the library's atlas and the inputs on the GPU)."""

    def __init__(self, kernel, library=None) -> None:
        self.kernel = kernel
        self.library = library

    def set_inputs(self, arms) -> None:
        self.kernel.set_inputs(arms)

    def templates(self, candidates, arms):
        # one dispatch for both arms: each template is scored against its own arm's input
        return self.kernel.score(np.concatenate(candidates)).astype(np.float64)

    def rendered(self, renderer, poses, sides):
        win = np.empty((len(poses), 4), dtype=np.int64)
        for s in (0, 1):
            sel = sides == s
            if sel.any():
                win[sel] = renderer.windows(poses[sel], s)
        # a batch renders at its largest window: when the two arms' windows differ much,
        # one submit per arm is cheaper (1.6x less work measured at 640x480); when they are
        # alike or small, one submit saves the per-submit overhead
        wh = np.maximum(win[:, 2:] - win[:, :2], 1)
        padded = len(poses) * np.prod(wh.max(axis=0))
        split = sum((sides == s).sum() * np.prod(wh[sides == s].max(axis=0)) for s in (0, 1) if (sides == s).any())
        if padded <= 1.25 * split + 20000:
            return self._rendered_batch(renderer, poses, sides, win)
        out = np.empty(len(poses))
        for s in (0, 1):
            sel = np.flatnonzero(sides == s)
            if len(sel):
                out[sel] = self._rendered_batch(renderer, poses[sel], sides[sel], win[sel])
        return out

    def _rendered_batch(self, renderer, p: np.ndarray, sides: np.ndarray, win: np.ndarray) -> np.ndarray:
        """One submit: silhouette -> thin -> grade -> score, reading back only the scores."""
        backend = renderer.backend
        size = np.maximum(win[:, 2:] - win[:, :2], 1).max(axis=0)
        w, h = int(size[0]), int(size[1])
        labels = np.where(sides == 0, int(Label.LEFT), int(Label.RIGHT))
        enc = backend.gpu.device.create_command_encoder()
        _, buf, _, qwords = backend.encode_graded(
            enc, renderer.camera, renderer.body, p, labels, win[:, :2], (w, h), renderer.params
        )
        # the window's pixels beyond its own (smaller) extent are still inside the image
        # and hold only this arm's bone, so scoring the padded window is exact
        nbytes = self.kernel.encode_windows(enc, buf, win[:, :2], sides, width=w, height=h, qwords=qwords)
        data = self.kernel.readback.submit_and_read(enc, self.kernel.scores, nbytes)
        return np.frombuffer(data, np.float32).astype(np.float64)

    def bones(self, segments, boxes, sides, radius):
        return self.kernel.score_bones(segments, boxes, sides, radius).astype(np.float64)


_BACKENDS = {"wgpu": WgpuBackend, "numpy": NumpyBackend}


def make_backend(backend: str | Backend = "wgpu", gpu=None) -> Backend:
    """The backend of that name ("wgpu" on ``gpu``, default the process-wide device, or "numpy");
    a Backend object is returned as it is."""
    if isinstance(backend, Backend):
        return backend
    return _BACKENDS[check_backend(backend)](gpu)


def as_scoring(scoring, backend: Backend) -> Scoring:
    """A :class:`Scoring` from a Scoring, a :class:`~armpose_gpu.gpu.score.ScoreKernel`
    (wrapped: eq.(2) on the GPU) or None (a new one of ``backend``)."""
    if scoring is None:
        return backend.scoring()
    if isinstance(scoring, Scoring):
        return scoring
    return WgpuScoring(scoring)
