"""Wrapper of shaders/score.wgsl: eq.(2) for every candidate of both arms in one dispatch.

The library's crops live on the GPU as an rgba32uint texture atlas (2D array,
shelf-packed rows of templates at x multiples of 16 pixels, made once per
library): one textureLoad brings 16 template pixels, 4 per u32, and
``dot4U8Packed`` multiplies them with the input's 4 at a time. Texture loads
were measured several times faster on lavapipe than loads from a storage
buffer at per-lane addresses for this access pattern, 4 pixels per load
another ~3x over one (r8uint), and 16 per load (this layout) about 2x over 4.
Each frame uploads the two graded input crops as an r8uint texture, as 4
rgba8uint copies shifted by 0..3 pixels (the refinement's drawn bones read 4
pixels a load) and, when the template search first scores against them, as
16 rgba32uint copies shifted by 0..15 pixels, so that whatever a template's x
offset from the input, one copy's texels line up with the template's.
"""

from __future__ import annotations

import numpy as np
import wgpu

from .kernel import STORAGE_RO, STORAGE_RW, TEXTURE_U32, TEXTURE_U32_ARRAY, UNIFORM, GrowBuffer, Kernel, Readback

__all__ = [
    "ScoreKernel",
    "PARAMS_DTYPE",
    "PAIR_SEGMENTS",
    "PAIR_STRIDE",
    "MAIN_PER_GROUP",
    "MAIN_LANES",
    "BONES_PER_GROUP",
    "BONES_LANES",
    "GATE_STRIDE",
    "GATE_AT",
    "SKIPPED",
    "pack_atlas",
]

PARAMS_DTYPE = np.dtype(
    [
        ("ibox0", "<i4", 4),
        ("ibox1", "<i4", 4),
        ("org", "<i4", 4),
        ("sums", "<f4", 4),
        ("dims", "<u4", 4),
        ("org4", "<i4", (2, 4)),
        ("org16", "<i4", (2, 16)),
    ]
)  # per arm, the texel column where each shifted copy starts (of inputs4, of inputs16)
ATLAS_PIXELS = 16  # template pixels per atlas texel (rgba32uint, 4 u8 per channel)
MAIN_PER_GROUP = 16  # candidates per workgroup of the template search's entry point (score.wgsl main)
MAIN_LANES = 64 // MAIN_PER_GROUP
BONES_PER_GROUP = 4  # poses per workgroup of bones_main (the refinement's drawn bones)
BONES_LANES = 64 // BONES_PER_GROUP
# the shifted input copies' texture, by pixels a texel: the drawn bones read 4 (rgba8uint), the template
# search 16 (rgba32uint, as the atlas)
SHIFTED_FORMATS = {4: wgpu.TextureFormat.rgba8uint, ATLAS_PIXELS: wgpu.TextureFormat.rgba32uint}
MAX_GROUPS_X = 65535
GATE_STRIDE = 5  # the gate of `main`: vec4s per arm, entry GATE_AT holding (the start's score, the gate)
GATE_AT = 3
SKIPPED = 2.0  # the score `main` gives a candidate whose arm the gate skipped


def pack_atlas(sizes: np.ndarray, layer_size: int) -> tuple[np.ndarray, int]:
    """Shelf-pack (w, h) rectangles into square layers; returns (x, y, layer) per rectangle and the layer count."""
    pos = np.zeros((len(sizes), 3), dtype=np.int64)
    order = np.argsort(-sizes[:, 1], kind="stable")  # tallest first: tight shelves
    x = y = shelf = layer = 0
    for i in order:
        w, h = int(sizes[i, 0]), int(sizes[i, 1])
        if w == 0 or h == 0:
            continue
        if w > layer_size or h > layer_size:
            raise ValueError(f"a template of {w}x{h} does not fit an atlas layer of {layer_size}")
        if x + w > layer_size:
            x, y, shelf = 0, y + shelf, 0
        if y + h > layer_size:
            x, y, shelf, layer = 0, 0, 0, layer + 1
        pos[i] = (x, y, layer)
        x += w
        shelf = max(shelf, h)
    return pos, layer + 1


class ScoreKernel(Kernel):
    """eq.(2) against a :class:`~armpose_gpu.templates.library.TemplateLibrary` (entry ``main``),
    against graded windows still on the GPU (entry ``windows_main``, for refinement) or
    against drawn bones (entry ``bones_main``, refinement's fast model, :mod:`armpose_gpu.matching.bone`)."""

    shader = "score"
    bindings = (
        UNIFORM,
        TEXTURE_U32,
        TEXTURE_U32_ARRAY,
        STORAGE_RO,
        STORAGE_RO,
        STORAGE_RO,
        STORAGE_RW,
        STORAGE_RO,
        TEXTURE_U32,
        TEXTURE_U32,
        STORAGE_RO,
    )
    entry_points = ("main", "windows_main", "bones_main", "pairs_main")

    def __init__(self, library=None, gpu=None, *, share: ScoreKernel | None = None) -> None:
        """``library`` None: only the ``windows_main`` entry point is of use (refinement). ``share``: a kernel
        whose library atlas this one scores against (inputs of its own, the atlas uploaded once)."""
        super().__init__(gpu)
        d = self.device
        usage_s = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST
        self.params = d.create_buffer(
            label="score.params", size=PARAMS_DTYPE.itemsize, usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST
        )
        # the template search's own uniform: it can share a submit with bones dispatches (the refinement
        # loop's), and a uniform written before a submit holds one value for all of it
        self.params_main = d.create_buffer(
            label="score.params_main",
            size=PARAMS_DTYPE.itemsize,
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
        )
        self.table = GrowBuffer(d, usage_s, label="score.table")
        self.window_table = GrowBuffer(d, usage_s, label="score.window_table")
        self.bone_table = GrowBuffer(d, usage_s, label="score.bone_table")
        self.cand = GrowBuffer(d, usage_s, label="score.candidates")
        self.sum_m2 = GrowBuffer(d, usage_s, label="score.sum_m2")
        self.scores = GrowBuffer(d, wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC, label="score.scores")
        self.dummy = GrowBuffer(d, usage_s, label="score.dummy")
        # the gate of a search on its own: no arm is ever skipped
        self.no_gate = GrowBuffer(d, usage_s, label="score.no_gate", min_size=16 * GATE_STRIDE * 2)
        open_gate = np.zeros((2, GATE_STRIDE, 4), np.float32)
        open_gate[:, GATE_AT, 1] = -1.0
        self.no_gate.write(open_gate)
        self.readback = Readback(d, label="score.readback")
        self._input_tex = None
        self._input_size = (0, 0)
        self._shifted: dict = {}  # texture format -> (texture, view, size) of the shifted input copies
        self._crops16 = None
        if share is not None:
            self.atlas, self.atlas_view = share.atlas, share.atlas_view
            self.table, self.sum_m2 = share.table, share.sum_m2
            self.atlas_bytes, self.n_templates = 0, share.n_templates
        else:
            self._upload_library(library)
        self.warm_up()

    def warm_up(self) -> None:
        """Dispatch the library and bone entry points once (lavapipe compiles a pipeline on its
        first dispatch; ``windows_main`` needs graded windows and warms up with the first
        silhouette refinement step)."""
        self.set_inputs([None, None])
        self.score(np.zeros(1, np.uint32))
        self.score_bones(np.zeros((1, 3, 2, 2)), np.array([[0, 0, 1, 1]]), np.zeros(1, np.int64), 1)
        self.score_bones(np.zeros((1, 6, 2, 2)), np.array([[0, 0, 1, 1]]), np.zeros(1, np.int64), 1)

    @staticmethod
    def _empty_library():
        from types import SimpleNamespace

        return SimpleNamespace(
            size=np.ones((1, 2), np.int64),
            valid=np.zeros(1, bool),
            arm=np.zeros(1, np.uint8),
            bbox=np.zeros((1, 4), np.int32),
            sum_m2=np.zeros(1),
            template=None,
        )

    # -- the library on the GPU ------------------------------------------------------------
    def _upload_library(self, library) -> None:
        d = self.device
        library = library if library is not None else self._empty_library()
        layer_size = int(min(4096, d.limits["max-texture-dimension-2d"]))
        sizes = library.size.astype(np.int64)
        padded = sizes.copy()
        k = ATLAS_PIXELS
        padded[:, 0] = -(-padded[:, 0] // k) * k  # x positions stay multiples of 16: whole texels
        pos, layers = pack_atlas(padded, layer_size)
        if layers > d.limits["max-texture-array-layers"]:
            raise ValueError(
                f"the template library needs {layers} atlas layers, "
                f"the adapter allows {d.limits['max-texture-array-layers']}"
            )
        used_h = layer_size if layers > 1 else int(max(1, (pos[:, 1] + sizes[:, 1]).max()))
        self.atlas = d.create_texture(
            label="score.atlas",
            size=(layer_size // k, used_h, layers),
            format=wgpu.TextureFormat.rgba32uint,
            usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
        )
        host = np.zeros((layers, used_h, layer_size), np.uint8)
        for i in np.flatnonzero(library.valid):
            x, y, layer = pos[i]
            w, h = sizes[i]
            host[layer, y : y + h, x : x + w] = library.template(i)
        for layer in range(layers):
            d.queue.write_texture(
                {"texture": self.atlas, "origin": (0, 0, layer)},
                host[layer],
                {"bytes_per_row": layer_size, "rows_per_image": used_h},
                (layer_size // k, used_h, 1),
            )
        self.atlas_view = self.atlas.create_view(dimension=wgpu.TextureViewDimension.d2_array)
        table = np.zeros((len(sizes), 2, 4), np.int32)
        table[:, 0, :3] = pos
        table[:, 0, 3] = library.arm
        table[:, 1] = library.bbox
        self.table.write(table)
        self.sum_m2.write(library.sum_m2.astype(np.float32))
        self.atlas_bytes = host.nbytes
        self.n_templates = len(sizes)

    # -- per frame: the two graded input crops ------------------------------------------------
    def set_inputs(self, arms) -> None:
        """Upload the graded crops of ``arms`` (two :class:`~armpose_gpu.segmentation.segmenter.ArmInput`-like
        objects with ``graded``, ``bbox``, ``sum_p2``; ``graded`` None for none)."""
        crops = [a.graded if a is not None and a.graded is not None else np.zeros((1, 1), np.uint8) for a in arms]
        w = max(c.shape[1] for c in crops)
        h = crops[0].shape[0] + crops[1].shape[0]
        if self._input_tex is None or w > self._input_size[0] or h > self._input_size[1]:
            size = (max(w, self._input_size[0], 64), max(h, self._input_size[1], 64))
            self._input_tex = self.device.create_texture(
                label="score.inputs",
                size=(size[0], size[1], 1),
                format=wgpu.TextureFormat.r8uint,
                usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
            )
            self._input_view = self._input_tex.create_view()
            self._input_size = size
        host = np.zeros((h, w), np.uint8)
        host[: crops[0].shape[0], : crops[0].shape[1]] = crops[0]
        host[crops[0].shape[0] :, : crops[1].shape[1]] = crops[1]
        self.device.queue.write_texture(
            {"texture": self._input_tex},
            np.ascontiguousarray(host),
            {"bytes_per_row": w, "rows_per_image": h},
            (w, h, 1),
        )
        p = np.zeros((), PARAMS_DTYPE)
        for k, a in enumerate(arms):
            box = a.bbox if a is not None and a.graded is not None else (0, 0, 0, 0)
            p[f"ibox{k}"] = box
            p["sums"][k] = a.sum_p2 if a is not None and a.graded is not None else 0.0
        p["org"] = (0, 0, 0, crops[0].shape[0])
        # the packed copies (4 pixels a texel) for the drawn bones' entry points
        p["org4"] = self._upload_shifted(crops, 4)
        self._params = p
        # the template search's copies are made when it first scores against these inputs (a tracked
        # frame never does)
        self._crops16 = crops
        if SHIFTED_FORMATS[ATLAS_PIXELS] not in self._shifted:
            self._upload_inputs16()

    def _upload_inputs16(self) -> None:
        """The inputs as 16 rgba32uint copies with 16 pixels a texel, for ``main`` against the atlas."""
        if self._crops16 is not None:
            self._params["org16"] = self._upload_shifted(self._crops16, ATLAS_PIXELS)
            self._crops16 = None

    def _upload_shifted(self, crops: list, k: int) -> np.ndarray:
        """The two crops as ``k`` copies each, shifted by 0..k-1 pixels, side by side in one texture of
        ``k`` pixels a texel (:data:`SHIFTED_FORMATS`), as tall as the r8uint inputs: copy s of arm a
        starts at texel column org[a][s] and holds input column k u - s + b in its texel u, byte b (0
        outside the crop). Returns org (2, k)."""
        fmt = SHIFTED_FORMATS[k]
        w = max(c.shape[1] for c in crops)
        h = crops[0].shape[0] + crops[1].shape[0]
        wk = -(-(w + k - 1) // k) + 1  # texels a copy: the crop, its shifts and a texel to spare
        tex, view, size = self._shifted.get(fmt, (None, None, (0, 0)))
        if tex is None or k * wk > size[0] or h > size[1]:
            size = (max(k * wk, size[0], 64), max(h, size[1], 64))
            tex = self.device.create_texture(
                label=f"score.inputs{k}",
                size=(size[0], size[1], 1),
                format=fmt,
                usage=wgpu.TextureUsage.TEXTURE_BINDING | wgpu.TextureUsage.COPY_DST,
            )
            view = tex.create_view()
            self._shifted[fmt] = (tex, view, size)
        host = np.zeros((h, k * k * wk), np.uint8)
        org = np.zeros((2, k), np.int32)
        row = 0
        for a, c in enumerate(crops):
            ch, cw = c.shape
            for shift in range(k):
                x = k * wk * shift + shift
                host[row : row + ch, x : x + cw] = c
                org[a, shift] = wk * shift
            row += ch
        self.device.queue.write_texture(
            {"texture": tex}, host, {"bytes_per_row": k * k * wk, "rows_per_image": h}, (k * wk, h, 1)
        )
        return org

    _input4_view = property(lambda self: self._shifted[SHIFTED_FORMATS[4]][1])
    _input16_view = property(lambda self: self._shifted[SHIFTED_FORMATS[ATLAS_PIXELS]][1])

    def _groups(self, n: int) -> tuple[int, int]:
        return min(n, MAX_GROUPS_X), -(-n // MAX_GROUPS_X)

    def score(self, candidates: np.ndarray) -> np.ndarray:
        """eq.(2) (float32) of each library template index in ``candidates`` against its arm's input."""
        n = len(candidates)
        if n == 0:
            return np.zeros(0, np.float32)
        enc = self.device.create_command_encoder()
        nbytes = self.encode_templates(enc, candidates)
        return np.frombuffer(self.readback.submit_and_read(enc, self.scores, nbytes), np.float32).copy()

    def prepare_templates(self, n: int) -> None:
        """What a template search of ``n`` candidates writes, made before a submit's first pass is
        recorded (a search recorded after other dispatches of this kernel must not regrow their buffers):
        the input's 16-pixel copies and the room for the scores."""
        self._upload_inputs16()
        self.scores.ensure(4 * n)

    def encode_templates(self, encoder, candidates: np.ndarray, gate=None) -> int:
        """Record :meth:`score`'s dispatch into ``encoder`` (its scores in :attr:`scores`); returns their
        byte count. Several kernels (the views of a matcher) share one submit so. ``gate``: a buffer in
        the gate's layout (:data:`GATE_STRIDE`, :data:`GATE_AT`; the refinement loop's state) as it will
        be when the dispatch runs; an arm whose start scored at most its gate is skipped (its candidates
        scored :data:`SKIPPED`). None: none is."""
        cand = np.ascontiguousarray(candidates, dtype=np.uint32)
        n = len(cand)
        self._upload_inputs16()  # (its texel origins go into the uniform)
        p = self._params.copy()
        p["dims"] = (n, 0, 0, 0)
        self.device.queue.write_buffer(self.params_main, 0, p.tobytes())
        self.cand.write(cand)
        self.scores.ensure(4 * n)
        gate = self.no_gate if gate is None else gate
        group = self._bind(
            ("main", id(gate)),
            [
                self.params_main,
                self._input_view,
                self.atlas_view,
                self.table,
                self.cand,
                self.sum_m2,
                self.scores,
                self.dummy,
                self._input4_view,
                self._input16_view,
                gate,
            ],
        )
        self._dispatch(encoder, group, *self._groups(-(-n // MAIN_PER_GROUP)), entry="main")
        return 4 * n

    def encode_windows(
        self,
        encoder,
        windows: GrowBuffer,
        offsets: np.ndarray,
        arms: np.ndarray,
        *,
        width: int,
        height: int,
        qwords: int,
    ) -> int:
        """Record eq.(2) of graded windows (grade kernel output, window i at ``offsets[i]``,
        arm ``arms[i]``) against the inputs; returns the byte count of the scores."""
        n = len(offsets)
        table = np.zeros((n, 2, 4), np.int32)
        table[:, 0, :2] = offsets
        table[:, 0, 2] = arms
        self.window_table.write(table)
        p = self._params.copy()
        p["dims"] = (n, width, height, qwords)
        self.device.queue.write_buffer(self.params, 0, p.tobytes())
        self.scores.ensure(4 * n)
        group = self._bind(
            "windows",
            [
                self.params,
                self._input_view,
                self.atlas_view,
                self.window_table,
                self.dummy,
                self.dummy,
                self.scores,
                windows,
                self._input4_view,
                self._input16_view,
                self.dummy,
            ],
        )
        self._dispatch(encoder, group, *self._groups(n), entry="windows_main")
        return 4 * n

    def score_bones(self, segments: np.ndarray, boxes: np.ndarray, arms: np.ndarray, radius: int) -> np.ndarray:
        """eq.(2) (float32) of bones, ``segments`` (N, 3, 2, 2) pixels (start, end of each link;
        ``reference.bone.EMPTY`` for a hidden one) graded in ``boxes`` (N, 4), against arm ``arms[i]``'s input;
        (N, 6, 2, 2): both arms' bones together (entry ``pairs_main``), against input ``arms[i]``."""
        n = len(segments)
        if n == 0:
            return np.zeros(0, np.float32)
        enc = self.device.create_command_encoder()
        nbytes = self.encode_bones(enc, segments, boxes, arms, radius)
        return np.frombuffer(self.readback.submit_and_read(enc, self.scores, nbytes), np.float32).copy()

    def encode_bones(self, encoder, segments: np.ndarray, boxes: np.ndarray, arms: np.ndarray, radius: int) -> int:
        """Record :meth:`score_bones`'s dispatch into ``encoder`` (its scores in :attr:`scores`);
        returns their byte count. Several kernels (the views of a matcher) share one submit so."""
        n, k = len(segments), segments.shape[1]
        if k not in _ENTRY_OF_SEGMENTS:
            raise ValueError(f"bones have 3 segments (one arm) or 6 (both arms), got {k}")
        table = np.zeros((n, 2 + k, 4), np.int32)
        table[:, 0] = boxes
        table[:, 1, 0] = arms
        table[:, 1, 1] = int(radius)
        table[:, 2:] = np.ascontiguousarray(segments, dtype=np.float32).reshape(n, k, 4).view(np.int32)
        self.bone_table.write(table)
        self.prepare_bones(n)
        self.encode_bones_table(encoder, n, entry=_ENTRY_OF_SEGMENTS[k])
        return 4 * n

    def prepare_bones(self, n: int) -> None:
        """The uniform and the room for ``n`` scores of a bones dispatch (written before the submit)."""
        p = self._params.copy()
        p["dims"] = (n, 0, 0, 0)
        self.device.queue.write_buffer(self.params, 0, p.tobytes())
        self.scores.ensure(4 * n)

    def encode_bones_table(
        self, encoder, n: int, *, entry: str = "bones_main", scores=None, key="bones", into=None, group=None
    ) -> None:
        """Record ``entry`` over the first ``n`` bones of :attr:`bone_table` as it will be when the
        dispatch runs (written by the host, or on the GPU by :mod:`.refine_loop`); :meth:`prepare_bones`
        first. ``scores``: (buffer, offset, size) to write the scores to instead of :attr:`scores` (its
        bind group kept under ``key``), or ``group``, the :meth:`bones_group` made for them;
        ``into``: an open compute pass (:func:`~.kernel.open_pass`)."""
        group = group if group is not None else self.bones_group(scores, key)
        groups = -(-n // BONES_PER_GROUP) if entry == "bones_main" else n
        self._dispatch(encoder, group, *self._groups(groups), entry=entry, into=into)

    def bones_group(self, scores=None, key="bones"):
        """The bind group of a bones dispatch (:meth:`encode_bones_table`), its scores to :attr:`scores` or
        to ``scores`` ((buffer, offset, size)), kept under ``key``."""
        return self._bind(
            key,
            [
                self.params,
                self._input_view,
                self.atlas_view,
                self.bone_table,
                self.dummy,
                self.dummy,
                self.scores if scores is None else scores,
                self.dummy,
                self._input4_view,
                self._input16_view,
                self.dummy,
            ],
        )


PAIR_SEGMENTS = 6  # pairs_main: both arms' bones, 3 links each
PAIR_STRIDE = 2 + PAIR_SEGMENTS  # table rows per pair: box, info, the segments
_ENTRY_OF_SEGMENTS = {3: "bones_main", PAIR_SEGMENTS: "pairs_main"}  # one arm's bone, both arms' together
