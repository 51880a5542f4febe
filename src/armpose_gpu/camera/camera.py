"""The calibrated camera: the paper's eq.(1), ``[Hc*xc, Hc*yc, Hc]^T = C [X, Y, Z, 1]^T``.

``C`` is a 3x4 matrix mapping world metres (DESIGN.md world frame) to pixels of
the full-resolution frame; pixel (0, 0) is the centre of the top-left pixel, x
to the right, y down. Processing at a lower working resolution scales C by
``diag(s, s, 1)`` on the left (:meth:`Camera.scaled`).

A camera may carry lens distortion (``distortion=(k1, k2, p1, p2, k3)``,
OpenCV's order and model, in the normalised coordinates ``K^-1 x`` of the
ideal pixels ``x``, K from :meth:`Camera.decompose`). Then C maps the world to
the *ideal* pixels, those of the pinhole camera that the pipeline works in
(:meth:`Camera.undistorted`), and :meth:`Camera.distort_points` /
:meth:`Camera.undistort_points` map between ideal pixels and pixels of the
frame as the lens gives it; :meth:`Camera.undistort_image` makes the ideal
image of a frame (one remap table per camera, made once).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .._checks import as_array, read_json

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
    distortion : (k1, k2, p1, p2, k3), optional
        Lens distortion, OpenCV's order (zero: a pinhole camera, the default).
        :meth:`project` is eq.(1), the ideal pinhole pixels; ``project(X,
        distort=True)`` gives the pixels of the frame as the lens gives it.

    Examples
    --------
    >>> cam = Camera.look_at(eye=(0, 0.4, 2.5), target=(0, 0.4, 0), image_size=(640, 480))
    >>> cam.project([0, 0.4, 0]).round(3).tolist()
    [319.5, 239.5]
    """

    def __init__(self, C, *, image_size: tuple[int, int] | None = None, distortion=None) -> None:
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
        self._sigma = None  # (K's largest singular value, optical axis), for capsule_radius_px
        if image_size is not None:
            bad = ValueError(
                f"image_size must be two positive integers [width, height] such as [640, 480], got {image_size!r}"
            )
            if isinstance(image_size, (str, bytes)) or not hasattr(image_size, "__len__") or len(image_size) != 2:
                raise bad
            try:
                w, h = (int(v) for v in image_size)
            except (TypeError, ValueError):
                raise bad from None
            if w <= 0 or h <= 0 or (w, h) != tuple(image_size):
                raise bad
            image_size = (w, h)
        self.image_size = image_size
        if distortion is None:
            distortion = np.zeros(5)
        try:
            dist = np.asarray(distortion, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"distortion must be 5 numbers (k1, k2, p1, p2, k3), got {distortion!r}") from None
        if dist.shape != (5,) or not np.all(np.isfinite(dist)):
            raise ValueError(
                f"distortion must be 5 finite numbers (k1, k2, p1, p2, k3), OpenCV's order, got {distortion!r}"
            )
        self._dist = dist + 0.0  # no -0.0
        self._dist.setflags(write=False)
        self._K: np.ndarray | None = None  # of decompose(), for the distortion model
        self._maps = None  # the undistortion remap table, made once

    # -- basic properties ------------------------------------------------------
    @property
    def C(self) -> np.ndarray:
        """(3, 4) projection matrix (read-only)."""
        return self._C

    @property
    def center(self) -> np.ndarray:
        """(3,) camera centre in world metres."""
        return -self._Minv @ self._C[:, 3]

    @property
    def distortion(self) -> np.ndarray:
        """(5,) k1, k2, p1, p2, k3 (OpenCV's order; read-only); zero for a pinhole camera."""
        return self._dist

    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self._dist != 0))

    def __repr__(self) -> str:
        extra = f", distortion={np.round(self._dist, 5).tolist()}" if self.has_distortion else ""
        return f"Camera(center={np.round(self.center, 3).tolist()}, image_size={self.image_size}{extra})"

    # -- projection ------------------------------------------------------------
    def project(self, points, *, distort: bool = False) -> np.ndarray:
        """Pixels ``(..., 2)`` of world points ``(..., 3)``: eq.(1), the ideal pinhole pixels.

        ``distort=True``: the pixels of the frame as the lens gives it
        (:meth:`distort_points` of eq.(1)); the same for a camera without distortion.
        """
        pts = np.asarray(points, dtype=np.float64)
        if pts.shape[-1:] != (3,):
            raise ValueError(f"points must have shape (..., 3), got {pts.shape}")
        h = pts @ self._C[:, :3].T + self._C[:, 3]
        px = h[..., :2] / h[..., 2:3]
        return self.distort_points(px) if distort else px

    # -- lens distortion ---------------------------------------------------------
    def undistorted(self) -> Camera:
        """The ideal pinhole camera (the same C and size, no distortion) that the pipeline works in."""
        if not self.has_distortion:
            return self
        return Camera(self._C, image_size=self.image_size)

    def _intrinsics(self) -> np.ndarray:
        if self._K is None:
            self._K = self.decompose()[0]
        return self._K

    def _normalised(self, px: np.ndarray) -> np.ndarray:
        K = self._intrinsics()
        y = (px[..., 1] - K[1, 2]) / K[1, 1]
        x = (px[..., 0] - K[0, 2] - K[0, 1] * y) / K[0, 0]
        return np.stack([x, y], axis=-1)

    def _pixels(self, xy: np.ndarray) -> np.ndarray:
        K = self._intrinsics()
        return np.stack(
            [K[0, 0] * xy[..., 0] + K[0, 1] * xy[..., 1] + K[0, 2], K[1, 1] * xy[..., 1] + K[1, 2]], axis=-1
        )

    def _lens(self, xy: np.ndarray) -> np.ndarray:
        """OpenCV's model on normalised coordinates (..., 2)."""
        k1, k2, p1, p2, k3 = self._dist
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        return np.stack(
            [x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y],
            axis=-1,
        )

    def distort_points(self, pixels) -> np.ndarray:
        """Ideal pixels (..., 2) (eq.(1)) -> pixels of the frame as the lens gives it."""
        px = np.asarray(pixels, dtype=np.float64)
        if px.shape[-1:] != (2,):
            raise ValueError(f"pixels must have shape (..., 2), got {px.shape}")
        if not self.has_distortion:
            return px.copy()
        return self._pixels(self._lens(self._normalised(px)))

    def undistort_points(self, pixels, *, iterations: int = 20) -> np.ndarray:
        """Pixels of the frame (..., 2) -> ideal pixels: the inverse of :meth:`distort_points` (Newton's method)."""
        px = np.asarray(pixels, dtype=np.float64)
        if px.shape[-1:] != (2,):
            raise ValueError(f"pixels must have shape (..., 2), got {px.shape}")
        if not self.has_distortion:
            return px.copy()
        target = self._normalised(px)
        xy = target.copy()
        k1, k2, p1, p2, k3 = self._dist
        for _ in range(iterations):
            x, y = xy[..., 0], xy[..., 1]
            r2 = x * x + y * y
            radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
            dradial = k1 + r2 * (2 * k2 + 3 * k3 * r2)  # d radial / d r2
            f = self._lens(xy) - target
            # Jacobian of the model
            a = radial + 2 * x * x * dradial + 2 * p1 * y + 6 * p2 * x
            b = 2 * x * y * dradial + 2 * p1 * x + 2 * p2 * y
            d = radial + 2 * y * y * dradial + 6 * p1 * y + 2 * p2 * x
            det = a * d - b * b
            det = np.where(np.abs(det) < 1e-12, 1e-12, det)
            step = np.stack([(d * f[..., 0] - b * f[..., 1]) / det, (a * f[..., 1] - b * f[..., 0]) / det], axis=-1)
            xy = xy - step
            if np.max(np.abs(step), initial=0.0) < 1e-15:
                break
        return self._pixels(xy)

    def undistort_maps(self):
        """The remap table (made once) that turns a frame into the ideal camera's image.

        For each ideal pixel, where it lies in the frame (:meth:`distort_points`),
        as OpenCV fixed-point maps for ``cv2.remap``. It equals
        ``cv2.initUndistortRectifyMap(K, distortion, None, K, size)``: the ideal
        camera is this C itself, not a new camera matrix.
        """
        import cv2

        if self.image_size is None:
            raise ValueError("the camera needs image_size=(width, height) for an undistortion map")
        if self._maps is None:
            w, h = self.image_size
            ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
            src = self.distort_points(np.stack([xs, ys], axis=-1)).astype(np.float32)
            self._maps = cv2.convertMaps(src[..., 0], src[..., 1], cv2.CV_16SC2)
        return self._maps

    def undistort_image(self, frame: np.ndarray) -> np.ndarray:
        """The ideal camera's image of a frame of this camera's size (the frame itself without distortion)."""
        import cv2

        if not self.has_distortion:
            return frame
        if self.image_size is not None and (frame.shape[1], frame.shape[0]) != self.image_size:
            raise ValueError(
                f"frame is {frame.shape[1]}x{frame.shape[0]} "
                f"but the camera is {self.image_size[0]}x{self.image_size[1]}"
            )
        m1, m2 = self.undistort_maps()
        return cv2.remap(frame, m1, m2, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

    def distort_image(self, ideal: np.ndarray, *, origin=(0, 0), step: int = 4) -> np.ndarray:
        """What this lens makes of an ideal (pinhole C) image: a frame of ``image_size``, for synthetic tests.

        ``origin``: the ideal pixel at ``ideal[0, 0]`` (render the ideal image
        with a margin: a barrel lens sees beyond the ideal frame). The inverse map
        is solved on every ``step``-th pixel and interpolated (smooth: error under 1e-3 px).
        """
        import cv2

        if self.image_size is None:
            raise ValueError("the camera needs image_size=(width, height)")
        w, h = self.image_size
        if not self.has_distortion and tuple(origin) == (0, 0) and ideal.shape[:2] == (h, w):
            return ideal.copy()
        gx, gy = np.arange(0, w + step, step, dtype=np.float64), np.arange(0, h + step, step, dtype=np.float64)
        grid = np.stack(np.meshgrid(gx, gy), axis=-1)
        src = self.undistort_points(grid) - np.asarray(origin, np.float64)
        # interpolate the coarse table to every pixel
        xs, ys = np.arange(w) / step, np.arange(h) / step
        full = [_bilinear(src[..., k], xs, ys) for k in range(2)]
        return cv2.remap(ideal, full[0], full[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)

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
    def scaled(self, s: float) -> Camera:
        """The camera at a working resolution: ``diag(s, s, 1) @ C`` (DESIGN.md)."""
        s = float(s)
        if not np.isfinite(s) or s <= 0:
            raise ValueError(f"scale must be a positive number, got {s}")
        C = np.diag([s, s, 1.0]) @ self._C
        size = None
        if self.image_size is not None:
            size = (max(1, round(self.image_size[0] * s)), max(1, round(self.image_size[1] * s)))
        return Camera(C, image_size=size, distortion=self._dist)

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

    def capsule_radius_px(self, a, b, radii) -> np.ndarray:
        """A tight conservative bound (pixels) on how far the image of a capsule (segment ``a``-``b``
        (..., 3), radius ``radii`` (...)) reaches from the projected segment a'b'.

        A sphere at distance d from the camera centre and angle theta off the optical axis images
        within tan(theta + alpha) - tan(theta) of its projected centre in normalised coordinates,
        sin(alpha) = r / d (the far end of its image ellipse's major axis), times the largest
        singular value of K's 2x2 block in pixels. Along the segment, d is at least the segment's
        distance to the camera centre and theta at most the larger of its ends' (the angle to an
        axis is quasi-convex along a line), so the bound holds for every sphere of the capsule;
        0.25 px covers float32 rounding. Where theta + alpha passes 80 degrees, the looser
        :meth:`sphere_radius_px` of the nearer end is returned; a capsule that reaches the camera
        plane has no bound (inf).
        """
        a = np.asarray(a, dtype=np.float64)
        b = np.asarray(b, dtype=np.float64)
        r = np.asarray(radii, dtype=np.float64)
        if self._sigma is None:
            K, R, _ = self.decompose()
            self._sigma = (float(np.linalg.svd(K[:2, :2], compute_uv=False).max()), R[2].copy())
        sigma, axis = self._sigma
        o = self.center
        ab = b - a
        t = np.clip(((o - a) * ab).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-18), 0.0, 1.0)
        d_min = np.linalg.norm(a + t[..., None] * ab - o, axis=-1)
        alpha = np.arcsin(np.clip(r / np.maximum(d_min, 1e-9), 0.0, 1.0))

        def angle(p):
            v = p - o
            return np.arccos(np.clip((v @ axis) / np.maximum(np.linalg.norm(v, axis=-1), 1e-18), -1.0, 1.0))

        theta = np.maximum(angle(a), angle(b))
        edge = np.minimum(theta + alpha, np.radians(80.0))
        tight = sigma * (np.tan(edge) - np.tan(np.minimum(theta, edge))) + 0.25
        wide = theta + alpha > np.radians(80.0)
        if np.any(wide):
            near = np.where((self.depth(a) < self.depth(b))[..., None], a, b)
            tight = np.where(wide, self.sphere_radius_px(near, r), tight)
        reaches = np.minimum(self.depth(a), self.depth(b)) <= r + 1e-3
        return np.where(reaches, np.inf, tight)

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
    def from_krt(cls, K, R, t, *, image_size=None) -> Camera:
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
    ) -> Camera:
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
        if self.has_distortion:
            d["distortion"] = self._dist.tolist()  # k1, k2, p1, p2, k3
        return d

    @classmethod
    def from_dict(cls, data: dict) -> Camera:
        if not isinstance(data, dict) or "C" not in data:
            raise ValueError('a camera must be a JSON object with a "C" entry (3 rows of 4 numbers)')
        unknown = sorted(set(data) - {"C", "image_size", "distortion"})
        if unknown:
            raise ValueError(f"unknown camera field(s) {unknown}; a camera has C, image_size and distortion")
        return cls(data["C"], image_size=data.get("image_size"), distortion=data.get("distortion"))

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> Camera:
        data = read_json(path, "camera file", "; make one with `armpose-gpu calibrate`")
        try:
            return cls.from_dict(data)
        except ValueError as exc:
            raise ValueError(f"camera file {path}: {exc}") from None

    def __eq__(self, other) -> bool:
        if not isinstance(other, Camera):
            return NotImplemented
        a = self._C / np.linalg.norm(self._C)
        b = other._C / np.linalg.norm(other._C)
        return (
            bool(np.allclose(a, b, atol=1e-12))
            and self.image_size == other.image_size
            and bool(np.allclose(self._dist, other._dist, rtol=0, atol=1e-12))
        )

    __hash__ = None  # mutable-free but compared by value


def default_camera(image_size: tuple[int, int] = (640, 480)) -> Camera:
    """A front camera 2.2 m from the subject, framing the arms' whole reach."""
    return Camera.look_at(eye=(0.0, 0.55, 2.2), target=(0.0, 0.5, 0.0), image_size=image_size, fov_y_deg=48.0)


def _bilinear(table: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """``table`` (gh, gw) sampled at fractional columns ``xs`` and rows ``ys`` (float32 (len(ys), len(xs)))."""
    x0 = np.minimum(np.floor(xs).astype(int), table.shape[1] - 2)
    y0 = np.minimum(np.floor(ys).astype(int), table.shape[0] - 2)
    fx, fy = (xs - x0)[None, :], (ys - y0)[:, None]
    t00 = table[np.ix_(y0, x0)]
    t01 = table[np.ix_(y0, x0 + 1)]
    t10 = table[np.ix_(y0 + 1, x0)]
    t11 = table[np.ix_(y0 + 1, x0 + 1)]
    return ((t00 * (1 - fx) + t01 * fx) * (1 - fy) + (t10 * (1 - fx) + t11 * fx) * fy).astype(np.float32)
