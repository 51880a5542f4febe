"""The calibrated camera: the paper's eq.(1), ``[Hc*xc, Hc*yc, Hc]^T = C [X, Y, Z, 1]^T``.

``C`` is a 3x4 matrix mapping world metres (DESIGN.md world frame) to pixels of
the full-resolution frame; pixel (0, 0) is the centre of the top-left pixel, x
to the right, y down. Processing at a lower working resolution scales C by
``diag(s, s, 1)`` on the left (:meth:`Camera.scaled`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ._checks import as_array, read_json

__all__ = ["Camera"]


class Camera:
    """A pinhole camera given by its 3x4 projection matrix ``C``.

    Parameters
    ----------
    C : (3, 4) float
        World metres to pixels. Scale is free; the sign is normalised so that
        points in front of the camera have ``Hc > 0``.
    image_size : (width, height), optional
        Size of the frames this matrix is calibrated for.

    Examples
    --------
    >>> cam = Camera.look_at(eye=(0, 0.4, 2.5), target=(0, 0.4, 0), image_size=(640, 480))
    >>> cam.project([0, 0.4, 0]).round(3).tolist()
    [319.5, 239.5]
    """

    def __init__(self, C, *, image_size: tuple[int, int] | None = None) -> None:
        C = as_array(C, "C", (3, 4)).copy()
        M = C[:, :3]
        det = np.linalg.det(M)
        scale = np.abs(M).max()
        if scale == 0 or abs(det) < 1e-12 * scale**3:
            raise ValueError("C's left 3x3 block is singular: this is not a projection matrix of a real camera")
        if det < 0:
            C = -C
        self._C = C
        self._C.setflags(write=False)
        self._Minv = np.linalg.inv(C[:, :3])
        self._focal: float | None = None  # of decompose(), for sphere_radius_px
        if image_size is not None:
            w, h = (int(v) for v in image_size)
            if w <= 0 or h <= 0 or (w, h) != tuple(image_size):
                raise ValueError(f"image_size must be two positive integers (width, height), got {image_size}")
            image_size = (w, h)
        self.image_size = image_size

    # -- basic properties ------------------------------------------------------
    @property
    def C(self) -> np.ndarray:
        """(3, 4) projection matrix (read-only)."""
        return self._C

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world metres."""
        return -self._Minv @ self._C[:, 3]

    def __repr__(self) -> str:
        return f"Camera(center={np.round(self.center, 3).tolist()}, image_size={self.image_size})"

    # -- projection ------------------------------------------------------------
    def project(self, points) -> np.ndarray:
        """Pixels ``(..., 2)`` of world points ``(..., 3)``."""
        pts = np.asarray(points, dtype=np.float64)
        if pts.shape[-1:] != (3,):
            raise ValueError(f"points must have shape (..., 3), got {pts.shape}")
        h = pts @ self._C[:, :3].T + self._C[:, 3]
        return h[..., :2] / h[..., 2:3]

    def depth(self, points) -> np.ndarray:
        """``Hc`` of eq.(1) for world points (..., 3); positive in front of the camera."""
        pts = np.asarray(points, dtype=np.float64)
        return pts @ self._C[2, :3] + self._C[2, 3]

    def rays(self, pixels) -> np.ndarray:
        """Unit world directions ``(..., 3)`` of the rays through pixels ``(..., 2)``."""
        px = np.asarray(pixels, dtype=np.float64)
        if px.shape[-1:] != (2,):
            raise ValueError(f"pixels must have shape (..., 2), got {px.shape}")
        hom = np.concatenate([px, np.ones(px.shape[:-1] + (1,))], axis=-1)
        d = hom @ self._Minv.T
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def pixel_rays(self, width: int, height: int, x0: int = 0, y0: int = 0) -> np.ndarray:
        """Unit directions (height, width, 3) of the pixel centres of a window."""
        ys, xs = np.mgrid[y0 : y0 + height, x0 : x0 + width]
        return self.rays(np.stack([xs, ys], axis=-1).astype(np.float64))

    # -- resolution --------------------------------------------------------------
    def scaled(self, s: float) -> "Camera":
        """The camera at a working resolution: ``diag(s, s, 1) @ C`` (DESIGN.md)."""
        s = float(s)
        if not np.isfinite(s) or s <= 0:
            raise ValueError(f"scale must be a positive number, got {s}")
        C = np.diag([s, s, 1.0]) @ self._C
        size = None
        if self.image_size is not None:
            size = (max(1, round(self.image_size[0] * s)), max(1, round(self.image_size[1] * s)))
        return Camera(C, image_size=size)

    # -- decomposition -----------------------------------------------------------
    def sphere_radius_px(self, centres, radii) -> np.ndarray:
        """A conservative bound (pixels) on how far the image of a sphere reaches from its projected centre.

        ``f r / depth`` stretched by up to 1 / cos^2 of the angle off the optical
        axis (under 1.5 inside a 90-degree field of view): 1.6 x, plus 1.5 px.
        """
        if self._focal is None:
            K, _, _ = self.decompose()
            self._focal = float(max(K[0, 0], K[1, 1]))
        depth = np.maximum(self.depth(centres), 1e-3)
        return self._focal * np.asarray(radii, dtype=np.float64) / depth * 1.6 + 1.5

    def decompose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``K, R, t`` with ``C ~ K [R | t]``, K upper triangular with positive diagonal and K[2,2] = 1."""
        M = self._C[:, :3]
        P = np.flipud(np.eye(3))
        Q, U = np.linalg.qr((P @ M).T)
        K = P @ U.T @ P
        R = P @ Q.T
        D = np.diag(np.sign(np.diag(K)))
        K, R = K @ D, D @ R
        lam = K[2, 2]
        t = np.linalg.solve(K, self._C[:, 3])  # C = [K R | K t], before K is scaled to K[2,2] = 1
        K = K / lam
        if np.linalg.det(R) < 0:  # cannot happen with det(M) > 0, kept as a guard
            R, t = -R, -t
        return K, R, t

    @classmethod
    def from_krt(cls, K, R, t, *, image_size=None) -> "Camera":
        K = as_array(K, "K", (3, 3))
        R = as_array(R, "R", (3, 3))
        t = as_array(t, "t", (3,))
        return cls(K @ np.hstack([R, t[:, None]]), image_size=image_size)

    @classmethod
    def look_at(
        cls,
        *,
        eye,
        target=(0.0, 0.4, 0.0),
        up=(0.0, 1.0, 0.0),
        image_size: tuple[int, int] = (640, 480),
        fov_y_deg: float = 45.0,
    ) -> "Camera":
        """A camera at ``eye`` looking at ``target`` (world metres), square pixels, centred principal point."""
        eye = as_array(eye, "eye", (3,))
        target = as_array(target, "target", (3,))
        up = as_array(up, "up", (3,))
        forward = target - eye
        if np.linalg.norm(forward) < 1e-9:
            raise ValueError("eye and target must differ")
        forward /= np.linalg.norm(forward)
        right = np.cross(forward, up)
        if np.linalg.norm(right) < 1e-9:
            raise ValueError("up must not be parallel to the viewing direction")
        right /= np.linalg.norm(right)
        down = np.cross(forward, right)
        R = np.stack([right, down, forward])
        w, h = image_size
        if not (0 < fov_y_deg < 180):
            raise ValueError(f"fov_y_deg must be in (0, 180), got {fov_y_deg}")
        f = 0.5 * h / np.tan(np.radians(fov_y_deg) / 2)
        K = np.array([[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1.0]])
        return cls.from_krt(K, R, -R @ eye, image_size=image_size)

    # -- serialisation -------------------------------------------------------------
    def to_dict(self) -> dict:
        d = {"C": self._C.tolist()}
        if self.image_size is not None:
            d["image_size"] = list(self.image_size)
        return d

    @classmethod
    def from_dict(cls, data: dict) -> "Camera":
        if not isinstance(data, dict) or "C" not in data:
            raise ValueError('a camera must be a JSON object with a "C" entry (3 rows of 4 numbers)')
        return cls(data["C"], image_size=data.get("image_size"))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "Camera":
        return cls.from_dict(read_json(path, "camera file", "; make one with `armpose-gpu calibrate`"))

    def __eq__(self, other) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        a = self._C / np.linalg.norm(self._C)
        b = other._C / np.linalg.norm(other._C)
        return bool(np.allclose(a, b, atol=1e-12)) and self.image_size == other.image_size

    __hash__ = None  # mutable-free but compared by value
