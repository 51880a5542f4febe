"""Wrapper of shaders/silhouette.wgsl: label images of many posed bodies in one dispatch."""

from __future__ import annotations

import numpy as np
import wgpu

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.solids import N_CAPSULES, capsules, static_solids
from .kernel import STORAGE_RO, STORAGE_RW, UNIFORM, GrowBuffer, Kernel, Readback

__all__ = ["SilhouetteKernel", "PARAMS_DTYPE"]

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


def _stadiums(camera: Camera, caps: np.ndarray, labels: np.ndarray) -> np.ndarray:
    """(N, 4, 4): projected ends of the wanted arm's 3 capsules and conservative 2D radii.

    The radius is :meth:`Camera.sphere_radius_px` of the nearer end sphere. A
    capsule's image lies in the stadium of its end spheres' largest radius.
    """
    n = len(caps)
    first = np.where(labels == 2, 4, 1)
    idx = first[:, None] + np.arange(3)[None]
    c = caps[np.arange(n)[:, None], idx]  # (N, 3, 8)
    ends = np.stack([c[..., 0:3], c[..., 4:7]], axis=2)  # (N, 3, 2, 3)
    px = camera.project(ends)
    r_px = camera.sphere_radius_px(ends, np.repeat(c[..., 3:4], 2, axis=2)).max(axis=2)
    out = np.zeros((n, 4, 4), np.float32)
    out[:, :3, :2] = px[:, :, 0]
    out[:, :3, 2:] = px[:, :, 1]
    out[:, 3, :3] = r_px
    return out


class SilhouetteKernel(Kernel):
    """Ray-cast label images (see :mod:`armpose_gpu.reference.silhouette`) on the GPU.

    Buffers, bind groups and the pipeline are kept between calls; a call
    uploads the pose rows, records one dispatch and reads the packed labels back.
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
        self.labels = GrowBuffer(d, wgpu.BufferUsage.STORAGE | wgpu.BufferUsage.COPY_SRC, label="silhouette.labels")
        self.readback = Readback(d, label="silhouette.readback")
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
        self.device.queue.write_buffer(self.params, 0, self.pack_params(camera, body, (w, h), n, words).tobytes())
        self.poses.write(rows)
        self.labels.ensure(nbytes)
        group = self._bind("main", [self.params, self.poses, self.labels])
        if mask_labels is not None:
            self._dispatch(encoder, group, words, -(-h // 8), n, entry="mask")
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
