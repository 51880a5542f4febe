"""Camera calibration from a calibration box (paper 2.1): the 3x4 camera parameter C of eq.(1).

The box is a cuboid of known size whose faces carry ArUco markers (OpenCV's
aruco module), one printed page per face. From one or more images of the box
(a fixed camera), the markers' corners are detected and matched to their
known 3D points, C is solved by the normalised direct linear transform
(>= 6 non-coplanar points), then refined by Levenberg-Marquardt over K (fx,
fy, cx, cy), R and t, minimising the reprojection error. Points whose error
is far above the rest are flagged as outliers and left out of a second fit.

The box description (a small JSON file, see :class:`CalibrationBox`) says
the box's size, the marker dictionary, the marker grid per face, and where
the box stands in the world frame of DESIGN.md (origin at the subject's waist
centre, +Y up, +Z toward the camera).
"""

from __future__ import annotations

import csv
import dataclasses
import json
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from ._checks import read_json
from .camera import Camera

__all__ = ["CalibrationBox", "CalibrationResult", "CalibrationError", "detect_box", "solve_dlt", "refine_krt",
           "calibrate", "calibrate_images", "read_correspondences", "render_box_image", "FACES"]


class CalibrationError(ValueError):
    """Calibration input that cannot give a camera: the message says what was wrong."""


# per face: its outward normal axis and the page's right (u) and down (v) directions, in box axes
FACES = {
    "front": {"centre": (0, 0, 1), "u": (1, 0, 0), "v": (0, -1, 0)},
    "top": {"centre": (0, 1, 0), "u": (1, 0, 0), "v": (0, 0, 1)},
    "left": {"centre": (1, 0, 0), "u": (0, 0, -1), "v": (0, -1, 0)},  # the subject's left: +X
    "right": {"centre": (-1, 0, 0), "u": (0, 0, 1), "v": (0, -1, 0)},
}
_DICTIONARIES = {name: getattr(cv2.aruco, name) for name in dir(cv2.aruco) if name.startswith("DICT_")}


@dataclass
class CalibrationBox:
    """A box with ArUco pages on its faces, placed in the world.

    size : (width along X, height along Y, depth along Z) in metres
    centre : the box centre in world metres (default: 0.9 m in front of the waist, at waist height)
    yaw_deg : rotation of the box about +Y
    grid : markers per face page (columns, rows); marker ids run face after face in FACES order
    marker_fraction : marker side / grid cell side
    """

    size: tuple[float, float, float] = (0.5, 0.5, 0.5)
    centre: tuple[float, float, float] = (0.0, 0.25, 0.0)
    yaw_deg: float = 40.0
    grid: tuple[int, int] = (3, 3)
    marker_fraction: float = 0.75
    dictionary: str = "DICT_5X5_250"
    faces: tuple[str, ...] = ("front", "top", "left", "right")
    page_margin: float = 0.02  # metres of white around the grid on each page
    # optional: where the box stood for each photo, when it was moved between photos
    # (one image per placement, in order); each {"centre": [x, y, z], "yaw_deg": a}
    placements: tuple = ()

    def __post_init__(self) -> None:
        places = []
        for k, pl in enumerate(self.placements):
            if not isinstance(pl, dict) or "centre" not in pl:
                raise CalibrationError(f"placement {k} must be an object with \"centre\": [x, y, z] and optional \"yaw_deg\"")
            c = tuple(float(v) for v in pl["centre"])
            if len(c) != 3 or not np.all(np.isfinite(c)):
                raise CalibrationError(f"placement {k}: centre must be three numbers (metres)")
            places.append({"centre": c, "yaw_deg": float(pl.get("yaw_deg", 0.0))})
        self.placements = tuple(places)
        self.size = tuple(float(v) for v in self.size)
        self.centre = tuple(float(v) for v in self.centre)
        self.grid = tuple(int(v) for v in self.grid)
        self.faces = tuple(self.faces)
        if len(self.size) != 3 or min(self.size) <= 0 or not np.all(np.isfinite(self.size)):
            raise CalibrationError(f"box size must be three positive lengths in metres, got {self.size}")
        if len(self.centre) != 3 or not np.all(np.isfinite(self.centre)):
            raise CalibrationError(f"box centre must be three numbers (metres), got {self.centre}")
        if len(self.grid) != 2 or min(self.grid) < 1:
            raise CalibrationError(f"grid must be (columns, rows) >= 1, got {self.grid}")
        if not (0.2 <= self.marker_fraction <= 0.95):
            raise CalibrationError(f"marker_fraction must be in [0.2, 0.95], got {self.marker_fraction}")
        if self.dictionary not in _DICTIONARIES:
            raise CalibrationError(f"unknown ArUco dictionary {self.dictionary!r}; e.g. DICT_5X5_250")
        unknown = [f for f in self.faces if f not in FACES]
        if unknown or not self.faces:
            raise CalibrationError(f"faces must be some of {list(FACES)}, got {list(self.faces)}")
        n = len(self.faces) * self.grid[0] * self.grid[1]
        if n > self.aruco_dictionary().bytesList.shape[0]:
            raise CalibrationError(f"{n} markers do not fit dictionary {self.dictionary}")

    # -- geometry --------------------------------------------------------------------------
    def aruco_dictionary(self):
        return cv2.aruco.getPredefinedDictionary(_DICTIONARIES[self.dictionary])

    def rotation(self) -> np.ndarray:
        a = np.radians(self.yaw_deg)
        return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])

    def face_size(self, face: str) -> tuple[float, float]:
        """(page width along u, page height along v) in metres."""
        f = FACES[face]
        dims = np.array(self.size)
        return float(abs(np.dot(f["u"], dims))), float(abs(np.dot(f["v"], dims)))

    def _cell(self, face: str) -> tuple[float, float, float]:
        w, h = self.face_size(face)
        cell = min((w - 2 * self.page_margin) / self.grid[0], (h - 2 * self.page_margin) / self.grid[1])
        if cell <= 0:
            raise CalibrationError(f"the {face} face ({w:.3f} x {h:.3f} m) is too small for its margins")
        ox = (w - cell * self.grid[0]) / 2
        oy = (h - cell * self.grid[1]) / 2
        return cell, ox, oy

    def page_to_world(self, face: str, uv: np.ndarray) -> np.ndarray:
        """World points (..., 3) of page coordinates (..., 2) in metres from the page's top-left."""
        f = FACES[face]
        w, h = self.face_size(face)
        half = np.array(self.size) / 2
        centre = np.array(f["centre"]) * half
        local = centre + (uv[..., :1] - w / 2) * np.array(f["u"]) + (uv[..., 1:2] - h / 2) * np.array(f["v"])
        return local @ self.rotation().T + np.array(self.centre)

    def markers(self) -> dict[int, tuple[str, np.ndarray]]:
        """Marker id -> (face, (4, 3) world corners in ArUco order: TL, TR, BR, BL)."""
        out = {}
        k = 0
        for face in self.faces:
            cell, ox, oy = self._cell(face)
            m = cell * self.marker_fraction
            for r in range(self.grid[1]):
                for c in range(self.grid[0]):
                    x0 = ox + c * cell + (cell - m) / 2
                    y0 = oy + r * cell + (cell - m) / 2
                    uv = np.array([[x0, y0], [x0 + m, y0], [x0 + m, y0 + m], [x0, y0 + m]])
                    out[k] = (face, self.page_to_world(face, uv))
                    k += 1
        return out

    def face_corners(self, face: str) -> np.ndarray:
        """(4, 3) world corners of a face's page: TL, TR, BR, BL."""
        w, h = self.face_size(face)
        return self.page_to_world(face, np.array([[0, 0], [w, 0], [w, h], [0, h]], float))

    def edges(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """The 12 edges of the box as world point pairs."""
        half = np.array(self.size) / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        world = corners @ self.rotation().T + np.array(self.centre)
        pairs = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
        return [(world[i], world[j]) for i, j in pairs]

    def page_image(self, face: str, px_per_m: float = 4000.0) -> np.ndarray:
        """The printable page of a face (grey uint8), to print at exactly ``face_size`` metres."""
        w, h = self.face_size(face)
        img = np.full((int(round(h * px_per_m)), int(round(w * px_per_m))), 255, np.uint8)
        cell, ox, oy = self._cell(face)
        m = cell * self.marker_fraction
        d = self.aruco_dictionary()
        first = list(self.faces).index(face) * self.grid[0] * self.grid[1]
        side = int(round(m * px_per_m))
        for r in range(self.grid[1]):
            for c in range(self.grid[0]):
                mid = first + r * self.grid[0] + c
                marker = cv2.aruco.generateImageMarker(d, mid, side)
                x0 = int(round((ox + c * cell + (cell - m) / 2) * px_per_m))
                y0 = int(round((oy + r * cell + (cell - m) / 2) * px_per_m))
                img[y0 : y0 + side, x0 : x0 + side] = marker
        cv2.putText(img, f"armpose-gpu box: {face}", (int(0.2 * self.page_margin * px_per_m), int(0.7 * self.page_margin * px_per_m)),
                    cv2.FONT_HERSHEY_SIMPLEX, max(0.4, px_per_m / 4000), 0, max(1, int(px_per_m / 2000)), cv2.LINE_AA)
        return img

    def placed(self) -> list["CalibrationBox"]:
        """One box per placement (just this one when it was never moved)."""
        if not self.placements:
            return [self]
        return [dataclasses.replace(self, centre=p["centre"], yaw_deg=p["yaw_deg"], placements=()) for p in self.placements]

    # -- files -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "size": list(self.size), "centre": list(self.centre), "yaw_deg": self.yaw_deg, "grid": list(self.grid),
            "marker_fraction": self.marker_fraction, "dictionary": self.dictionary, "faces": list(self.faces),
            "page_margin": self.page_margin,
            "placements": [{"centre": list(p["centre"]), "yaw_deg": p["yaw_deg"]} for p in self.placements],
            "_comment": "metres; world frame: origin at the subject's waist centre, +Y up, +Z toward the camera, +X to the subject's left",
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> "CalibrationBox":
        path = Path(path)
        try:
            data = read_json(path, "box file", "; make one with `armpose-gpu calibration-target`")
        except ValueError as exc:
            raise CalibrationError(str(exc)) from None
        if not isinstance(data, dict):
            raise CalibrationError(f"box file {path} must hold a JSON object")
        data.pop("_comment", None)
        known = set(cls.__dataclass_fields__)
        unknown = sorted(set(data) - known)
        if unknown:
            raise CalibrationError(f"box file {path} has unknown field(s) {unknown}; known: {sorted(known)}")
        try:
            return cls(**data)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, CalibrationError):
                raise CalibrationError(f"box file {path}: {exc}") from None
            raise CalibrationError(f"box file {path} is malformed: {exc}") from None


# -- detection ------------------------------------------------------------------------------------
def _sample(img: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Bilinear samples of a float image at (n, 2) pixel coordinates."""
    m = pts.astype(np.float32).reshape(-1, 1, 2)
    return cv2.remap(img, m[..., 0], m[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE).ravel()


def refine_marker_corners(gray: np.ndarray, quad: np.ndarray, *, search: float = 2.5) -> np.ndarray:
    """Sub-pixel corners of a marker's black square by fitting its four edges.

    ArUco's corners sit about half a pixel inside the square (measured: 0.42 px
    on rendered boxes; they follow the contour of the dark pixels). Here, at
    many points along each edge, the grey-level profile across it is sampled and
    the half-way crossing between white and black found; a line is fitted
    through those points, and the corners are the intersections of neighbouring
    lines. Returns ``quad`` unchanged where an
    edge is too short or too weak to fit.
    """
    img = gray.astype(np.float32)
    lines = []
    for k in range(4):
        a, b = quad[k], quad[(k + 1) % 4]
        length = np.linalg.norm(b - a)
        if length < 8:
            return quad
        d = (b - a) / length
        n = np.array([-d[1], d[0]])
        ts = np.linspace(0.2, 0.8, max(6, int(length * 0.6)))
        offs = np.arange(-search, search + 1e-9, 0.25)
        base = a[None] + ts[:, None] * (b - a)[None]
        pts = base[:, None, :] + offs[None, :, None] * n[None, None, :]
        prof = _sample(img, pts.reshape(-1, 2)).reshape(len(ts), len(offs))
        # the edge is where the profile crosses half-way between the page's white and the
        # marker's black: exact for an area-sampled (and symmetrically blurred) step
        lo, hi = prof.min(axis=1, keepdims=True), prof.max(axis=1, keepdims=True)
        level = (lo + hi) / 2
        above = prof > level
        cross = above[:, :-1] != above[:, 1:]
        ok = (hi[:, 0] - lo[:, 0] > 20.0) & (cross.sum(axis=1) >= 1)
        if ok.sum() < 4:
            return quad
        centre = len(offs) // 2
        idx = np.where(cross, np.abs(np.arange(len(offs) - 1) - centre + 0.5), np.inf).argmin(axis=1)
        rows = np.arange(len(ts))
        p0, p1 = prof[rows, idx], prof[rows, idx + 1]
        frac = np.clip((level[:, 0] - p0) / np.where(np.abs(p1 - p0) > 1e-9, p1 - p0, 1.0), 0, 1)
        off = offs[idx] + frac * (offs[1] - offs[0])
        edge = base + off[:, None] * n[None]
        edge = edge[ok]
        c = edge.mean(axis=0)
        _, _, vt = np.linalg.svd(edge - c)
        lines.append((c, vt[0]))
    out = np.empty_like(quad)
    for k in range(4):
        (c1, d1), (c2, d2) = lines[k - 1], lines[k]
        A = np.array([d1, -d2]).T
        if abs(np.linalg.det(A)) < 1e-6:
            return quad
        s_ = np.linalg.solve(A, c2 - c1)
        out[k] = c1 + s_[0] * d1
    if np.max(np.linalg.norm(out - quad, axis=1)) > search:
        return quad
    return out


def detect_box(image: np.ndarray, box: CalibrationBox) -> tuple[np.ndarray, np.ndarray, list]:
    """Marker corners found in ``image``: 3D points (n, 3), pixels (n, 2) and the marker ids."""
    if image is None or not isinstance(image, np.ndarray) or image.ndim not in (2, 3) or image.size == 0:
        raise CalibrationError("the calibration image is empty or not an image")
    gray = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    params = cv2.aruco.DetectorParameters()
    params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_CONTOUR
    det = cv2.aruco.ArucoDetector(box.aruco_dictionary(), params)
    corners, ids, _ = det.detectMarkers(gray)
    known = box.markers()
    pts3, pts2, used = [], [], []
    if ids is not None:
        for c, i in zip(corners, ids.ravel()):
            q = c.reshape(4, 2)
            sides = np.linalg.norm(q - np.roll(q, 1, axis=0), axis=1)
            # markers seen at a grazing angle (one side under 0.45 of the other) locate their
            # corners worst (measured 0.4 px RMS against 0.1 for markers seen face-on): left out
            if sides.min() < 0.45 * sides.max():
                continue
            if int(i) in known:
                pts3.append(known[int(i)][1])
                pts2.append(refine_marker_corners(gray, c.reshape(4, 2).astype(np.float64)))
                used.append(int(i))
    if not used:
        return np.zeros((0, 3)), np.zeros((0, 2)), []
    return np.concatenate(pts3), np.concatenate(pts2).astype(np.float64), used


# -- solving --------------------------------------------------------------------------------------------
def _normaliser(x: np.ndarray) -> np.ndarray:
    d = x.shape[1]
    c = x.mean(axis=0)
    s = np.sqrt(d) / max(np.mean(np.linalg.norm(x - c, axis=1)), 1e-12)
    T = np.eye(d + 1)
    T[:d, :d] *= s
    T[:d, d] = -s * c
    return T


def _check_points(X: np.ndarray, x: np.ndarray) -> None:
    if len(X) != len(x):
        raise CalibrationError(f"{len(X)} 3D points but {len(x)} image points")
    if len(X) < 6:
        raise CalibrationError(f"{len(X)} points are too few: C needs at least 6 (non-coplanar) 3D-2D correspondences")
    if not (np.all(np.isfinite(X)) and np.all(np.isfinite(x))):
        raise CalibrationError("the correspondences contain NaN or infinite values")
    s = np.linalg.svd(X - X.mean(axis=0), compute_uv=False)
    if s[2] < 1e-3 * s[0]:
        raise CalibrationError(
            "all 3D points lie in one plane: C is not determined. Photograph at least two faces of the box "
            "so their markers are seen together; markers seen at a grazing angle are not used, so turn the box "
            "(yaw_deg about 40) until two faces face the camera at about 45 degrees"
        )


def solve_dlt(X: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The normalised direct linear transform: C (3, 4) from >= 6 non-coplanar correspondences."""
    X = np.asarray(X, np.float64)
    x = np.asarray(x, np.float64)
    _check_points(X, x)
    T3, T2 = _normaliser(X), _normaliser(x)
    Xn = (np.c_[X, np.ones(len(X))] @ T3.T)
    xn = (np.c_[x, np.ones(len(x))] @ T2.T)
    n = len(X)
    A = np.zeros((2 * n, 12))
    A[0::2, 0:4] = Xn
    A[0::2, 8:12] = -xn[:, :1] * Xn
    A[1::2, 4:8] = Xn
    A[1::2, 8:12] = -xn[:, 1:2] * Xn
    _, s, vt = np.linalg.svd(A)
    if s[-2] < 1e-10 * s[0]:
        raise CalibrationError("the correspondences do not determine a camera (degenerate configuration)")
    P = vt[-1].reshape(3, 4)
    C = np.linalg.inv(T2) @ P @ T3
    return C / np.linalg.norm(C)


def _rodrigues(r: np.ndarray) -> np.ndarray:
    return cv2.Rodrigues(np.asarray(r, np.float64).reshape(3, 1))[0]


def _residuals(params: np.ndarray, X: np.ndarray, x: np.ndarray) -> np.ndarray:
    fx, fy, cx, cy = params[:4]
    R = _rodrigues(params[4:7])
    t = params[7:10]
    Xc = X @ R.T + t
    proj = np.stack([fx * Xc[:, 0] / Xc[:, 2] + cx, fy * Xc[:, 1] / Xc[:, 2] + cy], axis=1)
    return (proj - x).ravel()


def refine_krt(C0: np.ndarray, X: np.ndarray, x: np.ndarray, *, iterations: int = 100) -> np.ndarray:
    """Levenberg-Marquardt over fx, fy, cx, cy, R, t (zero skew) from an initial C; returns C."""
    K, R, t = Camera(C0).decompose()
    params = np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], cv2.Rodrigues(R)[0].ravel(), t])
    lam = 1e-3
    r = _residuals(params, X, x)
    cost = r @ r
    for _ in range(iterations):
        J = np.empty((len(r), 10))
        for k in range(10):
            h = 1e-6 * max(abs(params[k]), 1.0)
            p = params.copy()
            p[k] += h
            J[:, k] = (_residuals(p, X, x) - r) / h
        JtJ = J.T @ J
        g = J.T @ r
        improved = False
        for _ in range(10):
            step = np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), -g)
            p = params + step
            rn = _residuals(p, X, x)
            cn = rn @ rn
            if cn < cost:
                params, r, cost = p, rn, cn
                lam = max(lam / 3, 1e-9)
                improved = True
                break
            lam *= 4
        if not improved or np.linalg.norm(step) < 1e-10 * (1 + np.linalg.norm(params)):
            break
    K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    return K @ np.hstack([_rodrigues(params[4:7]), params[7:10, None]])


@dataclass
class CalibrationResult:
    """The camera and how well it explains the points."""

    camera: Camera
    rms: float  # reprojection error over the points used, pixels
    max_error: float
    n_points: int
    n_outliers: int
    errors: np.ndarray  # (n,) per point, all points
    outliers: np.ndarray  # (n,) bool
    points3d: np.ndarray = field(repr=False, default=None)
    points2d: np.ndarray = field(repr=False, default=None)

    def summary(self) -> str:
        K, R, t = self.camera.decompose()
        return (f"{self.n_points} points used ({self.n_outliers} outliers left out): reprojection RMS {self.rms:.3f} px, "
                f"max {self.max_error:.3f} px; camera centre {np.round(self.camera.center, 3).tolist()} m, "
                f"fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} px, principal point ({K[0, 2]:.1f}, {K[1, 2]:.1f})")


def calibrate(X: np.ndarray, x: np.ndarray, *, image_size=None, outlier_px: float = 2.0) -> CalibrationResult:
    """C from 3D-2D correspondences: normalised DLT, LM refinement, outliers flagged and refit once."""
    X = np.asarray(X, np.float64)
    x = np.asarray(x, np.float64)
    _check_points(X, x)
    C = refine_krt(solve_dlt(X, x), X, x)
    err = np.linalg.norm(Camera(C).project(X) - x, axis=1)
    limit = max(outlier_px, 4.0 * float(np.median(err)))
    out = err > limit
    if out.any() and (~out).sum() >= 6:
        try:
            C = refine_krt(solve_dlt(X[~out], x[~out]), X[~out], x[~out])
        except CalibrationError:
            out[:] = False
        err = np.linalg.norm(Camera(C).project(X) - x, axis=1)
    else:
        out[:] = False
    used = err[~out]
    cam = Camera(C / np.linalg.norm(C), image_size=image_size)
    return CalibrationResult(cam, float(np.sqrt(np.mean(used**2))), float(used.max()), int((~out).sum()), int(out.sum()), err, out, X, x)


def calibrate_images(images: list[np.ndarray], box: CalibrationBox) -> CalibrationResult:
    """Calibrate from one or more images of the box (the same fixed camera).

    With ``box.placements``, image i shows the box at placement i (the box was
    moved between photos); the spread of placements over the working volume
    is what makes C accurate far from any one placement.
    """
    if not images:
        raise CalibrationError("give at least one image of the calibration box")
    sizes = {(im.shape[1], im.shape[0]) for im in images}
    if len(sizes) != 1:
        raise CalibrationError(f"the images differ in size {sorted(sizes)}; use images of one camera")
    boxes = box.placed()
    if len(boxes) > 1 and len(boxes) != len(images):
        raise CalibrationError(f"the box file lists {len(boxes)} placements but {len(images)} image(s) were given; give one image per placement, in order")
    if len(boxes) == 1:
        boxes = boxes * len(images)
    X, x = [], []
    for im, placed in zip(images, boxes):
        a, b, _ = detect_box(im, placed)
        X.append(a)
        x.append(b)
    X, x = np.concatenate(X), np.concatenate(x)
    if len(X) == 0:
        raise CalibrationError(
            f"no marker of the box ({box.dictionary}) was found in the image(s); check the lighting, that the "
            "pages are flat and in focus, and that the box file matches the printed pages"
        )
    return calibrate(X, x, image_size=sizes.pop())


def read_correspondences(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """A CSV of hand-measured correspondences: columns X, Y, Z (metres), x, y (pixels); a header line is optional."""
    path = Path(path)
    if not path.is_file():
        raise CalibrationError(f"correspondence file {path} does not exist")
    rows = []
    with open(path, newline="") as f:
        for n, row in enumerate(csv.reader(f), 1):
            if not row or row[0].strip().startswith("#"):
                continue
            try:
                vals = [float(v) for v in row]
            except ValueError:
                if n == 1:
                    continue  # a header
                raise CalibrationError(f"{path}, line {n}: expected 5 numbers X,Y,Z,x,y, got {row}") from None
            if len(vals) != 5:
                raise CalibrationError(f"{path}, line {n}: expected 5 numbers X,Y,Z,x,y, got {len(vals)}")
            rows.append(vals)
    if not rows:
        raise CalibrationError(f"{path} holds no correspondences")
    a = np.array(rows)
    return a[:, :3], a[:, 3:]


# -- synthetic images for validation ----------------------------------------------------------------
def render_box_image(box: CalibrationBox, camera: Camera, *, noise_sigma: float = 2.0, blur_sigma: float = 0.6,
                     seed: int = 0, px_per_m: float = 8000.0, supersample: int = 3) -> np.ndarray:
    """The box photographed by ``camera``: each visible face's page warped by its exact homography.

    The warp runs at ``supersample`` times the resolution and is area-averaged
    down, as a sensor integrates light over its pixels (a point-sampled warp
    aliases the markers of faces seen at a grazing angle).
    """
    s = int(supersample)
    if s > 1:
        # high-resolution pixel X = s * x + (s - 1) / 2 for pixel centres x
        up = np.array([[s, 0, (s - 1) / 2], [0, s, (s - 1) / 2], [0, 0, 1.0]])
        w, h = camera.image_size
        hi = Camera(up @ camera.C, image_size=(w * s, h * s))
        big = render_box_image(box, hi, noise_sigma=0.0, blur_sigma=blur_sigma * s, seed=seed, px_per_m=px_per_m, supersample=1)
        img = cv2.resize(big.astype(np.float32), (w, h), interpolation=cv2.INTER_AREA)
        img = img + np.random.default_rng(seed + 1).normal(0, noise_sigma, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    w, h = camera.image_size
    rng = np.random.default_rng(seed)
    img = cv2.resize(rng.uniform(70, 150, (6, 8)), (w, h), interpolation=cv2.INTER_CUBIC)
    img = np.dstack([img] * 3)
    centre = camera.center
    for face in box.faces:
        corners = box.face_corners(face)
        normal = np.cross(corners[1] - corners[0], corners[3] - corners[0])
        normal /= np.linalg.norm(normal)
        # pages face outward: u x v points into the box, so the outward normal is -(u x v)
        if np.dot(-normal, centre - corners.mean(axis=0)) <= 0:
            continue
        dst = camera.project(corners)
        span = max(np.linalg.norm(dst[1] - dst[0]), np.linalg.norm(dst[3] - dst[0]))
        fw, fh = box.face_size(face)
        # a sharp page, shrunk by an integer factor (pixel grids stay aligned) to about
        # twice its size in the image, so the warp does not alias
        page = box.page_image(face, px_per_m)
        k = max(1, int(px_per_m * max(fw, fh) / (2.0 * span)))
        page = cv2.resize(page, (page.shape[1] // k, page.shape[0] // k), interpolation=cv2.INTER_AREA)
        ph, pw = page.shape
        scale = px_per_m / k
        src = np.array([[0, 0], [fw, 0], [fw, fh], [0, fh]], np.float64) * scale - 0.5
        H = cv2.getPerspectiveTransform(src.astype(np.float32), dst.astype(np.float32))
        shade = 0.75 + 0.25 * abs(np.dot(normal, [0.3, 0.8, 0.5]))
        warped = cv2.warpPerspective(page.astype(np.float32) * shade, H, (w, h), flags=cv2.INTER_LINEAR)
        mask = cv2.warpPerspective(np.ones((ph, pw), np.float32), H, (w, h), flags=cv2.INTER_LINEAR)
        img = img * (1 - mask[..., None]) + warped[..., None] * mask[..., None]
    if blur_sigma > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma)
    img = img + rng.normal(0, noise_sigma, img.shape)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)
