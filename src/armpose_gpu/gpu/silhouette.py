"""Wrapper of shaders/silhouette.wgsl: label images of many posed bodies in one dispatch."""

from __future__ import annotations

import numpy as np
import wgpu

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.solids import N_CAPSULES, capsules, static_solids
from .bitmask import TILE_ROWS, WORD_BITS, words_for
from .kernel import STORAGE_RO, STORAGE_RW, UNIFORM, GrowBuffer, Kernel, Readback

__all__ = ["SilhouetteKernel", "PARAMS_DTYPE", "mask_tiles", "capsule_stadiums", "ALL_SOLIDS"]

POSE_VEC4 = 20

PARAMS_DTYPE = np.dtype(
    [
        ("minv0", "<f4", 4),
        ("minv1", "<f4", 4),
        ("minv2", "<f4", 4),
        ("origin", "<f4", 4),
        ("box_min", "<f4", 4),
        ("box_max", "<f4", 4),
        ("head_c", "<f4", 4),
        ("head_r", "<f4", 4),
        ("dims", "<u4", 4),
        ("image", "<u4", 4),
    ]
)


def _image_size(camera: Camera, size) -> tuple[int, int]:
    """The image bounds: the camera's image size, or (if it has none) unbounded."""
    if camera.image_size is None:
        return (1 << 30, 1 << 30)
    return camera.image_size


def capsule_stadiums(camera: Camera, caps: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """2D stadiums that hold each capsule's image: projected ends (N, 7, 4) a'.xy, b'.xy and radii
    (N, 7) in pixels (:meth:`Camera.capsule_radius_px`; inf for a capsule that reaches the camera)."""
    caps = np.asarray(caps, dtype=np.float64)
    n = len(caps)
    ends = camera.project(np.stack([caps[..., 0:3], caps[..., 4:7]], axis=-2)).reshape(n, N_CAPSULES, 4)
    return ends, camera.capsule_radius_px(caps[..., 0:3], caps[..., 4:7], caps[..., 3])


def _stadiums(camera: Camera, caps: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(N, 4, 4): the wanted arm's 3 capsule stadiums (rows a'.xy, b'.xy) and their radii (last row)."""
    n = len(caps)
    ends, radii = capsule_stadiums(camera, caps)
    first = np.where(labels == 2, 4, 1)
    idx = first[:, None] + np.arange(3)[None]
    out = np.zeros((n, 4, 4), np.float32)
    out[:, :3] = ends[np.arange(n)[:, None], idx]
    out[:, 3, :3] = np.minimum(radii[np.arange(n)[:, None], idx], 1e18)  # squared, still a float32
    return out


SOLID_HEAD, SOLID_BOX = 1 << 7, 1 << 8  # a tile's solids bits beside capsule c's bit 1 << c
ALL_SOLIDS = (1 << N_CAPSULES) - 1 | SOLID_HEAD | SOLID_BOX  # every solid: the label entry point's
MASK_TILES = 8  # tiles per workgroup of the mask entry point


def _near_segments(px, py, reach, ends: np.ndarray, radii: np.ndarray) -> np.ndarray:
    """(..., k): points (px, py) (...) within ``reach`` (...) of each of k 2D stadiums.

    ``ends`` (..., k, 4) holds each stadium's a.xy, b.xy and ``radii`` (..., k) its radius in
    pixels, both broadcast against the points' shape."""
    ax, ay = ends[..., 0], ends[..., 1]
    bx, by = ends[..., 2] - ax, ends[..., 3] - ay
    qx, qy = px[..., None] - ax, py[..., None] - ay
    t = np.clip((qx * bx + qy * by) / np.maximum(bx * bx + by * by, 1e-6), 0.0, 1.0)
    dx, dy = qx - t * bx, qy - t * by
    return dx * dx + dy * dy <= (radii + reach[..., None]) ** 2  # squared: no square roots


def mask_tiles(camera: Camera, body: BodyModel, rows: np.ndarray, size, image) -> np.ndarray:
    """(T, 4) uint32 (pose, word, row block, solids): the mask entry point's tiles that can hold a
    pixel of the wanted arm, and for each the solids whose image can reach it.

    A tile is listed when it lies within ``image`` and the 2D stadium of one of the wanted arm's
    capsules (:func:`capsule_stadiums`) reaches it; ``solids`` has bit c for each capsule whose
    stadium reaches it, SOLID_HEAD and SOLID_BOX for the head's and the torso's bounds. "Reaches" is
    conservative: the tile's centre within the bound's radius plus the tile's half-diagonal and half
    a pixel (float32), so a tile or solid left out is one that the kernel would test and find missed
    by every pixel, and the output is the same as testing every solid on every tile. The solids are
    found for the listed tiles only.
    """
    w, h = int(size[0]), int(size[1])
    n = len(rows)
    words, blocks = words_for(w), -(-h // TILE_ROWS)
    off = rows[:, 14, :2].astype(np.float64)  # (n, 2)
    x0 = off[:, 0, None] + WORD_BITS * np.arange(words)[None]  # (n, words) first pixel of each tile
    y0 = off[:, 1, None] + TILE_ROWS * np.arange(blocks)[None]
    x1 = np.minimum(x0 + WORD_BITS, off[:, 0, None] + w) - 1  # last pixel, the window's edge included
    y1 = np.minimum(y0 + TILE_ROWS, off[:, 1, None] + h) - 1
    # pixels outside the image are background: clip each tile to it (empty when it lies outside)
    x0, x1 = np.maximum(x0, 0), np.minimum(x1, image[0] - 1)
    y0, y1 = np.maximum(y0, 0), np.minimum(y1, image[1] - 1)
    hx, hy = np.maximum(x1 - x0, 0) / 2, np.maximum(y1 - y0, 0) / 2
    shape = (n, blocks, words)
    px = np.broadcast_to(((x0 + x1) / 2)[:, None, :], shape)
    py = np.broadcast_to(((y0 + y1) / 2)[:, :, None], shape)
    reach = np.sqrt(hx[:, None, :] ** 2 + hy[:, :, None] ** 2) + 0.5
    inside = ((x1 >= x0)[:, None, :]) & ((y1 >= y0)[:, :, None])
    caps = rows[:, : 2 * N_CAPSULES].astype(np.float64).reshape(n, N_CAPSULES, 8)
    ends, radii = capsule_stadiums(camera, caps)
    radii = np.minimum(radii, 1e18)
    # the listed tiles: those the wanted arm's three stadiums reach
    own = np.where(rows[:, 15, 0] == 2, 4, 1)[:, None] + np.arange(3)[None]  # (n, 3) its capsules
    sel = np.arange(n)[:, None]
    arm = _near_segments(px, py, reach, ends[sel, own][:, None, None], radii[sel, own][:, None, None])
    pose, block, word = np.nonzero(arm.any(axis=-1) & inside)
    # their solids: every capsule's stadium, the head's bounding sphere and the torso box's outline
    tx, ty, tr = px[pose, block, word], py[pose, block, word], reach[pose, block, word]
    near = _near_segments(tx, ty, tr, ends[pose], radii[pose])  # (T, 7)
    solids = (near.astype(np.uint32) << np.arange(N_CAPSULES, dtype=np.uint32)).sum(axis=-1, dtype=np.uint32)
    st = static_solids(body)
    head_c = np.asarray(st.head_centre, np.float64)[None]
    head_r = float(np.max(st.head_radii))
    hr = float(camera.capsule_radius_px(head_c, head_c, head_r)[0])  # its bounding sphere (inf: behind)
    if not np.isfinite(hr):
        solids |= SOLID_HEAD
    else:
        hp = camera.project(head_c)[0]
        solids |= np.where(np.hypot(tx - hp[0], ty - hp[1]) <= hr + tr, SOLID_HEAD, 0).astype(np.uint32)
    corners = np.array(np.meshgrid(*zip(st.box_min, st.box_max), indexing="ij")).reshape(3, -1).T
    if camera.depth(corners).min() <= 1e-2:
        solids |= SOLID_BOX
    else:
        c = camera.project(corners)
        bx0, by0 = c.min(axis=0) - 0.5
        bx1, by1 = c.max(axis=0) + 0.5
        over = (x1[pose, word] >= bx0) & (x0[pose, word] <= bx1)
        under = (y1[pose, block] >= by0) & (y0[pose, block] <= by1)
        solids |= np.where(over & under, SOLID_BOX, 0).astype(np.uint32)
    tiles = np.zeros((len(pose), 4), np.uint32)
    tiles[:, 0], tiles[:, 1], tiles[:, 2], tiles[:, 3] = pose, word, block, solids
    return tiles


class SilhouetteKernel(Kernel):
    """Ray-cast label images (see :mod:`armpose_gpu.reference.silhouette`) on the GPU.

    Buffers, bind groups and the pipeline are kept between calls; a call
    uploads the pose rows, records one dispatch and reads the packed labels back.
    The ``mask`` entry point runs only the tiles that :func:`mask_tiles` lists
    (``last_tiles`` after a call), which the graded chain's grade step reuses.
    """

    shader = "silhouette"
    bindings = (UNIFORM, STORAGE_RO, STORAGE_RW)
    entry_points = ("main", "mask")

    def __init__(self, gpu=None) -> None:
        super().__init__(gpu)
        d = self.device
        self.params = d.create_buffer(
            label="silhouette.params",
            size=PARAMS_DTYPE.itemsize,
            usage=wgpu.BufferUsage.UNIFORM | wgpu.BufferUsage.COPY_DST,
        )
        self.poses = GrowBuffer(d, wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_DST, label="silhouette.poses")
        usage = wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC | wgpu.BufferUsage.COPY_DST  # cleared
        self.labels = GrowBuffer(d, usage, label="silhouette.labels")
        self.readback = Readback(d, label="silhouette.readback")
        self.last_tiles = np.zeros((0, 4), np.uint32)  # the mask entry point's tiles of the last call
        self.warm_up()

    def warm_up(self) -> None:
        """One tiny dispatch: lavapipe compiles the shader on first use."""
        cam = Camera.look_at(eye=(0.0, 0.4, 2.5), image_size=(8, 8))
        self.render(cam, BodyModel(), np.array([[1.0, 0, 0, 0, 1, 0, 0, 0, 0, 0]]), size=(8, 8))

    # -- host-side packing, shared with tests -------------------------------------
    @staticmethod
    def pack_params(camera: Camera, body: BodyModel, size: tuple[int, int], n_poses: int, words: int) -> np.ndarray:
        solids = static_solids(body)
        p = np.zeros((), dtype=PARAMS_DTYPE)
        minv = np.linalg.inv(camera.C[:, :3])
        for i in range(3):
            p[f"minv{i}"][:3] = minv[i]
        p["origin"][:3] = camera.center
        p["box_min"][:3] = solids.box_min
        p["box_max"][:3] = solids.box_max
        p["head_c"][:3] = solids.head_centre
        p["head_r"][:3] = solids.head_radii
        w, h = size
        p["dims"] = (w, h, words, n_poses)
        p["image"][:2] = _image_size(camera, size)
        return p

    @staticmethod
    def pack_poses(body: BodyModel, poses, offsets=None, mask_labels=None, camera: Camera | None = None) -> np.ndarray:
        caps = capsules(body, poses)
        n = len(caps)
        rows = np.zeros((n, POSE_VEC4, 4), dtype=np.float32)
        rows[:, : 2 * N_CAPSULES] = caps.reshape(n, N_CAPSULES * 2, 4)
        if offsets is not None:
            rows[:, 14, :2] = np.asarray(offsets, dtype=np.float32).reshape(n, 2)
        if mask_labels is not None:
            labels = np.broadcast_to(np.asarray(mask_labels, dtype=np.int64), (n,))
            rows[:, 15, 0] = labels
            rows[:, 16:20] = _stadiums(camera, caps, labels)
        return rows

    # -- the call ------------------------------------------------------------------------
    def encode(
        self, encoder, camera: Camera, body: BodyModel, poses, *, size, offsets=None, mask_labels=None
    ) -> tuple[int, int]:
        """Upload and record the dispatch into ``encoder``; returns (n_poses, output nbytes).

        Without ``mask_labels`` the output is packed labels (4 per u32); with
        it, one bitmask per pose of the pixels whose label is
        ``mask_labels[i]`` (32 per u32, the layout of the morphology kernels).
        The output stays on the GPU in ``self.labels`` for kernels that follow.
        """
        w, h = int(size[0]), int(size[1])
        if w <= 0 or h <= 0:
            raise ValueError(f"size must be positive (width, height), got {size}")
        rows = self.pack_poses(body, poses, offsets, mask_labels, camera)
        n = len(rows)
        words = -(-w // 32) if mask_labels is not None else -(-w // 4)
        nbytes = n * h * words * 4
        params = self.pack_params(camera, body, (w, h), n, words)
        data = rows.reshape(-1, 4)
        if mask_labels is not None:
            tiles = mask_tiles(camera, body, rows, (w, h), _image_size(camera, size))
            self.last_tiles = tiles
            params["image"][2:] = (len(data), len(tiles))
            data = np.concatenate([data, tiles.view(np.float32)])
        self.device.queue.write_buffer(self.params, 0, params.tobytes())
        self.poses.write(data)
        self.labels.ensure(nbytes)
        group = self._bind("main", [self.params, self.poses, self.labels])
        if mask_labels is not None:
            encoder.clear_buffer(self.labels.buffer, 0, -(-nbytes // 4) * 4)  # the tiles not listed stay 0
            if len(tiles):
                limit = self.device.limits["max-compute-workgroups-per-dimension"]
                groups = -(-len(tiles) // MASK_TILES)
                x = min(groups, limit)
                self._dispatch(encoder, group, x, -(-groups // x), 1, entry="mask")
        else:
            self._dispatch(encoder, group, -(-words // 8), -(-h // 8), n, entry="main")
        return n, nbytes

    def render_masks(self, camera: Camera, body: BodyModel, poses, mask_labels, *, size, offsets=None) -> np.ndarray:
        """Bitmasks ``(N, h, ceil(w / 32))`` uint32 of the pixels with label ``mask_labels[i]``."""
        encoder = self.device.create_command_encoder()
        w, h = int(size[0]), int(size[1])
        n, nbytes = self.encode(encoder, camera, body, poses, size=(w, h), offsets=offsets, mask_labels=mask_labels)
        data = self.readback.submit_and_read(encoder, self.labels, nbytes)
        return np.frombuffer(data, dtype=np.uint32).reshape(n, h, -(-w // 32)).copy()

    def render(self, camera: Camera, body: BodyModel, poses, *, size, offsets=None) -> np.ndarray:
        """Label images ``(N, h, w)`` uint8, equal to the NumPy reference's ``render_labels``."""
        encoder = self.device.create_command_encoder()
        w, h = int(size[0]), int(size[1])
        n, nbytes = self.encode(encoder, camera, body, poses, size=(w, h), offsets=offsets)
        raw = self.readback.submit_and_read(encoder, self.labels, nbytes)
        words = -(-w // 4)
        data = np.frombuffer(raw, dtype=np.uint8)
        return data.reshape(n, h, words * 4)[:, :, :w].copy()
