"""The template library: graded CG model images of each arm for every pose (paper 2.2).

For N poses there are 2N templates (the paper: 4796 poses, 9592 arm images).
Each template is its graded arm image (u8) cropped to its bounding box, with
what the prefilter (eq.3-7) and eq.(2) need: the bbox, its aspect ratio and
centre, the sum of m^2, the arm and the pose index.

Storage: all crops are concatenated in one flat u8 array ``data``; template
``i`` is ``data[offset[i] : offset[i] + h[i] * w[i]]`` reshaped to ``(h, w)``.
A library is valid for one camera (at its working resolution), one body, one
pose set and one set of operator radii; its ``key`` hashes all of them, and
:meth:`TemplateLibrary.load` refuses a file whose key or checksum differs.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import time
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..poses.poseset import PoseSet
from ..reference.score import sum_sq
from .chain import ChainParams
from .renderer import ModelImageRenderer

if TYPE_CHECKING:
    from ..backend import Backend

__all__ = [
    "TemplateLibrary",
    "LibraryError",
    "library_key",
    "default_cache_dir",
    "check_subject_in_view",
    "FORMAT_VERSION",
]

FORMAT_VERSION = 1


class LibraryError(ValueError):
    """A library file that cannot be used (missing, stale, corrupt)."""


def library_key(camera: Camera, body: BodyModel, poses: PoseSet, params: ChainParams) -> str:
    """Hash of everything a library depends on."""
    h = hashlib.sha256()
    C = camera.C / np.linalg.norm(camera.C)
    h.update(np.round(C, 12).astype("<f8").tobytes())
    h.update(
        json.dumps(
            {
                "format": FORMAT_VERSION,
                "image_size": list(camera.image_size),
                "body": body.to_dict(),
                "poses": poses.digest,
                "dilate_radius": params.dilate_radius,
                "grade_radius": params.grade_radius,
            },
            sort_keys=True,
        ).encode()
    )
    return h.hexdigest()[:32]


# the projected upper-arm length below which an arm's model image has no shape left
MIN_UPPER_ARM_PX = 12.0


def check_subject_in_view(camera: Camera, body: BodyModel) -> None:
    """Refuse a working camera that does not see the subject, or sees it too small for templates.

    The subject stands at the world origin (DESIGN.md): the waist and both
    shoulders must be in front of the camera and inside the frame, and an
    upper arm must be at least ``MIN_UPPER_ARM_PX`` pixels long in the image.
    Raises ``ValueError`` saying what the camera sees and what to change.
    """
    w, h = camera.image_size
    names = ("waist", "left shoulder", "right shoulder")
    pts = np.array([[0.0, 0.0, 0.0], body.shoulder_position("left"), body.shoulder_position("right")])
    depth = camera.depth(pts)
    behind = [n for n, d in zip(names, depth) if d <= 0]
    if behind:
        raise ValueError(
            f"the camera does not see the subject: the {' and the '.join(behind)} "
            f"{'is' if len(behind) == 1 else 'are'} behind it (the subject stands at the world origin, facing +Z); "
            "check the camera file's C (calibrate with the box where the subject will stand)"
        )
    px = camera.project(pts)
    outside = [f"{n} at ({x:.0f}, {y:.0f})" for n, (x, y) in zip(names, px) if not (0 <= x < w and 0 <= y < h)]
    if outside:
        raise ValueError(
            f"the camera does not see the subject: in its {w}x{h} frame it sees the {', the '.join(outside)} "
            "pixels, outside the frame; the subject stands at the world origin (see docs/calibration.md)"
        )
    arm_px = float(np.min(camera.sphere_radius_px(pts[1:], np.full(2, body.upper_arm_length))))
    if arm_px < MIN_UPPER_ARM_PX:
        need = int(np.ceil(w * MIN_UPPER_ARM_PX / max(arm_px, 1e-6) / 16) * 16)
        raise ValueError(
            f"at a working width of {w} px an upper arm is {arm_px:.1f} px long in the image, too small for "
            f"templates (at least {MIN_UPPER_ARM_PX:.0f}); use a working width of {need} px or more (--width)"
        )


def _check_cache_dir(folder: Path) -> None:
    """Refuse a cache folder that cannot be created or written, saying which and what to do."""
    hint = "; choose another with --cache-dir (or ARMPOSE_GPU_CACHE)"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise ValueError(f"the template cache {folder} is a file, not a folder{hint}") from None
    except OSError as exc:
        raise ValueError(f"the template cache folder {folder} cannot be created ({exc.strerror}){hint}") from None
    if not folder.is_dir():
        raise ValueError(f"the template cache {folder} is not a folder{hint}")
    if not os.access(folder, os.W_OK):
        raise ValueError(f"the template cache folder {folder} is not writable{hint}")


def default_cache_dir() -> Path:
    base = os.environ.get("ARMPOSE_GPU_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache"), "armpose-gpu"
    )
    return Path(base)


# zlib level of the library file: np.savez_compressed's 6 took 0.80 s of a 640x480 library's start-up
# (56.6 MB of templates -> 4.4 MB); 3 takes 0.34 s (5.7 MB), 1 0.27 s (6.8 MB)
NPZ_COMPRESS_LEVEL = 3


def _write_npz(f, arrays: dict) -> None:
    """``arrays`` into the open file ``f`` as an .npz that np.load reads (as np.savez_compressed, at
    :data:`NPZ_COMPRESS_LEVEL`)."""
    with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=NPZ_COMPRESS_LEVEL) as z:
        for name, arr in arrays.items():
            with z.open(f"{name}.npy", "w", force_zip64=True) as out:
                np.lib.format.write_array(out, np.asanyarray(arr), allow_pickle=False)


@dataclass
class TemplateLibrary:
    """Graded, cropped templates of both arms for a pose set (see module docstring)."""

    key: str
    image_size: tuple[int, int]  # working resolution (w, h)
    params: ChainParams
    arm: np.ndarray  # (T,) uint8: 0 left, 1 right
    pose_index: np.ndarray  # (T,) int32 into poses
    bbox: np.ndarray  # (T, 4) int32 x0, y0, x1, y1 (exclusive), working pixels
    sum_m2: np.ndarray  # (T,) float64: sum of squared graded values
    offset: np.ndarray  # (T,) int64 into data
    data: np.ndarray  # (S,) uint8
    poses: np.ndarray  # (N, 10) the pose set
    build_seconds: float = 0.0
    _tables: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    # -- derived per-template quantities for the prefilter ------------------------------
    @property
    def size(self) -> np.ndarray:
        """(T, 2) width, height."""
        return self.bbox[:, 2:] - self.bbox[:, :2]

    @property
    def aspect(self) -> np.ndarray:
        """(T,) width / height (0 for an empty template)."""
        s = self.size.astype(np.float64)
        return np.divide(s[:, 0], s[:, 1], out=np.zeros(len(s)), where=s[:, 1] > 0)

    @property
    def centre(self) -> np.ndarray:
        """(T, 2) bbox centre in working pixels."""
        return (self.bbox[:, :2] + self.bbox[:, 2:] - 1) / 2.0

    @property
    def valid(self) -> np.ndarray:
        """(T,) the arm is visible in the template."""
        return np.all(self.size > 0, axis=1)

    def prefilter_table(self, side: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """What the prefilter (eq.3-7) compares for arm ``side``, made once: the visible templates'
        indices (K,), their boxes (K, 4) float64, log aspect ratios (K,) and centres (K, 2)."""
        if side not in self._tables:
            sel = np.flatnonzero((self.arm == side) & self.valid)
            self._tables[side] = (
                sel,
                self.bbox[sel].astype(np.float64),
                np.log(np.maximum(self.aspect[sel], 1e-6)),
                self.centre[sel],
            )
        return self._tables[side]

    def template_index(self, side: int) -> np.ndarray:
        """(N,) int64: the template of arm ``side`` for each pose of the pose set, -1 where the arm is
        not visible (several views join their candidates by pose index), made once."""
        key = ("templates", side)
        if key not in self._tables:
            out = np.full(len(self.poses), -1, dtype=np.int64)
            sel = np.flatnonzero((self.arm == side) & self.valid)
            out[self.pose_index[sel]] = sel
            self._tables[key] = out
        return self._tables[key]

    def __len__(self) -> int:
        return len(self.arm)

    def template(self, i: int) -> np.ndarray:
        """The graded crop (h, w) uint8 of template ``i``."""
        x0, y0, x1, y1 = self.bbox[i]  # (not self.size[i]: the whole (T, 2) a call, 1 s a library)
        w, h = x1 - x0, y1 - y0
        o = self.offset[i]
        return self.data[o : o + w * h].reshape(h, w)

    @property
    def nbytes(self) -> int:
        return sum(
            a.nbytes for a in (self.arm, self.pose_index, self.bbox, self.sum_m2, self.offset, self.data, self.poses)
        )

    # -- building ----------------------------------------------------------------------
    @classmethod
    def build(
        cls,
        camera: Camera,
        body: BodyModel,
        poses: PoseSet,
        *,
        params: ChainParams | None = None,
        backend: str | Backend = "wgpu",
        batch: int = 128,
        progress: Callable[[int, int], None] | None = None,
        gpu=None,
    ) -> TemplateLibrary:
        """Render and grade both arms of every pose. ``camera`` is at the working resolution;
        ``backend`` a :class:`~armpose_gpu.backend.Backend` or its name ("wgpu" on ``gpu``, "numpy")."""
        if camera.image_size is None:
            raise ValueError("the camera needs image_size=(width, height) (the working resolution)")
        t0 = time.perf_counter()
        renderer = ModelImageRenderer(camera, body, params, backend=backend, gpu=gpu)
        params = renderer.params
        n = len(poses)
        pose_idx = np.concatenate([np.arange(n), np.arange(n)])
        arm = np.concatenate([np.zeros(n, np.uint8), np.ones(n, np.uint8)])
        windows = np.concatenate([renderer.windows(poses.poses, 0), renderer.windows(poses.poses, 1)])
        wh = windows[:, 2:] - windows[:, :2]
        # batches of similar window size: a batch renders at its largest window
        order = np.lexsort((wh[:, 0], wh[:, 1]))
        total = len(order)
        crops = [None] * total
        done = 0
        sels = [order[start : start + batch] for start in range(0, total, batch)]
        # closed on any exit (a progress callback that cancels): the batch it had begun is finished
        with contextlib.closing(renderer.render_batches((poses.poses[pose_idx[sel]], arm[sel]) for sel in sels)) as it:
            for sel, got in zip(sels, it):
                for i, crop in zip(sel, got):
                    crops[i] = crop
                done += len(sel)
                if progress is not None:
                    progress(done, total)
        sizes = np.array([(c.image.shape[1], c.image.shape[0]) for c in crops], dtype=np.int64)
        offset = np.concatenate([[0], np.cumsum(sizes[:, 0] * sizes[:, 1])[:-1]]).astype(np.int64)
        data = np.concatenate([c.image.ravel() for c in crops]) if total else np.zeros(0, np.uint8)
        bbox = np.array([c.bbox for c in crops], dtype=np.int32).reshape(total, 4)
        sum_m2 = np.array([sum_sq(c.image) for c in crops])
        return cls(
            key=library_key(camera, body, poses, params),
            image_size=tuple(camera.image_size),
            params=params,
            arm=arm,
            pose_index=pose_idx.astype(np.int32),
            bbox=bbox,
            sum_m2=sum_m2,
            offset=offset,
            data=data.astype(np.uint8),
            poses=poses.poses.copy(),
            build_seconds=time.perf_counter() - t0,
        )

    # -- files ---------------------------------------------------------------------------
    def _checksum(self) -> str:
        h = hashlib.sha256()
        for a in (self.arm, self.pose_index, self.bbox, self.sum_m2, self.offset, self.data, self.poses):
            h.update(np.ascontiguousarray(a).tobytes())
        return h.hexdigest()

    def save(self, path: str | Path) -> Path:
        """Write the library (.npz); written to a temporary name first, then renamed."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {
            "format": FORMAT_VERSION,
            "key": self.key,
            "image_size": list(self.image_size),
            "dilate_radius": self.params.dilate_radius,
            "grade_radius": self.params.grade_radius,
            "checksum": self._checksum(),
            "build_seconds": self.build_seconds,
        }
        from .._files import OutputFile

        arrays = {
            "meta": np.array(json.dumps(meta)),
            "arm": self.arm,
            "pose_index": self.pose_index,
            "bbox": self.bbox,
            "sum_m2": self.sum_m2,
            "offset": self.offset,
            "data": self.data,
            "poses": self.poses,
        }
        with OutputFile(path) as temp, open(temp, "wb") as f:  # a failed write leaves no temporary file behind
            _write_npz(f, arrays)
        return path

    @classmethod
    def load(cls, path: str | Path, *, expect_key: str | None = None) -> TemplateLibrary:
        """Read a library; raises :class:`LibraryError` if it is missing, stale (other key) or corrupt."""
        path = Path(path)
        try:
            with np.load(path, allow_pickle=False) as z:
                meta = json.loads(str(z["meta"]))
                arrays = {k: z[k] for k in ("arm", "pose_index", "bbox", "sum_m2", "offset", "data", "poses")}
        except FileNotFoundError:
            raise LibraryError(f"template library {path} does not exist") from None
        except Exception as exc:  # zip, npy and JSON errors all mean: not a usable file
            raise LibraryError(
                f"template library {path} is corrupt or not a library ({type(exc).__name__}: {exc})"
            ) from None
        if meta.get("format") != FORMAT_VERSION:
            raise LibraryError(
                f"template library {path} has format {meta.get('format')}, this version reads {FORMAT_VERSION}"
            )
        if expect_key is not None and meta.get("key") != expect_key:
            raise LibraryError(f"template library {path} was built for another camera, body, pose set or radii")
        lib = cls(
            key=meta["key"],
            image_size=tuple(meta["image_size"]),
            params=ChainParams(meta["dilate_radius"], meta["grade_radius"]),
            build_seconds=float(meta.get("build_seconds", 0.0)),
            **arrays,
        )
        if lib._checksum() != meta.get("checksum"):
            raise LibraryError(f"template library {path} is corrupt (checksum mismatch)")
        return lib

    @classmethod
    def load_or_build(
        cls,
        camera: Camera,
        body: BodyModel,
        poses: PoseSet,
        *,
        params: ChainParams | None = None,
        cache_dir: str | Path | None = None,
        backend: str | Backend = "wgpu",
        progress: Callable[[int, int], None] | None = None,
        gpu=None,
    ) -> tuple[TemplateLibrary, Path, bool]:
        """The cached library for these inputs, built (and cached) if missing, stale or corrupt.

        Returns (library, path, built).
        """
        check_subject_in_view(camera, body)
        params = params or ChainParams.for_width(camera.image_size[0])
        key = library_key(camera, body, poses, params)
        path = Path(cache_dir or default_cache_dir()) / f"library-{key}.npz"
        if not path.exists():
            _check_cache_dir(path.parent)  # before the build, not after it
        if path.exists():
            try:
                return cls.load(path, expect_key=key), path, False
            except LibraryError:
                pass  # rebuilt below, and the bad file replaced
        lib = cls.build(camera, body, poses, params=params, backend=backend, progress=progress, gpu=gpu)
        visible = float(lib.valid.mean()) if len(lib) else 0.0
        if visible < 0.5:  # not cached: a library of empty templates matches nothing
            w, h = camera.image_size
            raise LibraryError(
                f"only {visible:.0%} of the {len(lib)} templates show their arm in the {w}x{h} working image; "
                "the camera sees too little of the subject's arms (check the camera file, or use a larger --width)"
            )
        lib.save(path)
        return lib, path, True
