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

from .._checks import read_json
from .camera import Camera

__all__ = ["CalibrationBox", "CalibrationResult", "CalibrationError", "detect_box", "solve_dlt", "refine_krt", "WORKING_VOLUME", "working_volume_points", "box_schema_problems",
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
        problems = box_schema_problems(data)
        if problems:
            raise CalibrationError(f"box file {path}: " + "; ".join(problems)
                                   + " (`armpose-gpu calibration-target` writes every field; docs/calibration.md)")
        data = {k: v for k, v in data.items() if k != "_comment"}
        try:
            return cls(**data)
        except (TypeError, ValueError) as exc:
            if isinstance(exc, CalibrationError):
                raise CalibrationError(f"box file {path}: {exc}") from None
            raise CalibrationError(f"box file {path} is malformed: {exc}") from None


# -- the box file's schema ----------------------------------------------------------------------------------
# required: what the printed pages are (a default that differs from the print moves every marker) and
# where the box stands (centre and yaw_deg, or one entry per photo in placements)
BOX_REQUIRED = ("size", "grid", "marker_fraction", "dictionary", "faces", "page_margin")
BOX_OPTIONAL = ("centre", "yaw_deg", "placements", "_comment")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and bool(np.isfinite(v))


def _numbers(v, n: int, lo: float, hi: float, what: str, unit: str) -> str | None:
    if not isinstance(v, list) or len(v) != n or not all(_is_number(a) for a in v):
        return f"{what} must be a list of {n} numbers ({unit}), got {json.dumps(v)}"
    if not all(lo <= a <= hi for a in v):
        return f"{what} must lie in [{lo:g}, {hi:g}] {unit}, got {json.dumps(v)}"
    return None


def box_schema_problems(data) -> list[str]:
    """Every way a box file's JSON differs from the schema (empty when it matches).

    Required: size [W, H, D] (metres, 0.05-5), grid [cols, rows] (1-20),
    marker_fraction (0.2-0.95), dictionary (an OpenCV DICT_ name), faces (some
    of front, top, left, right), page_margin (metres, 0-0.5); and where the box
    stands: centre [x, y, z] (metres, |v| <= 10) with yaw_deg (degrees,
    -360..360), or placements, a list of {"centre": [x, y, z], "yaw_deg": a},
    one per photo. ``_comment`` is allowed.
    """
    if not isinstance(data, dict):
        return ["must hold a JSON object"]
    out = []
    unknown = sorted(set(data) - set(BOX_REQUIRED) - set(BOX_OPTIONAL))
    if unknown:
        out.append(f"unknown field(s) {unknown}; known: {sorted(BOX_REQUIRED + BOX_OPTIONAL[:-1])}")
    missing = [k for k in BOX_REQUIRED if k not in data]
    placements = data.get("placements", [])
    if not placements:
        missing += [k for k in ("centre", "yaw_deg") if k not in data]
    if missing:
        out.append(f"missing required field(s) {missing}" + ("" if placements or "placements" in missing else
                                                             " (centre and yaw_deg may instead be given per photo in placements)"))
    checks = {
        "size": lambda v: _numbers(v, 3, 0.05, 5.0, "size", "metres"),
        "centre": lambda v: _numbers(v, 3, -10.0, 10.0, "centre", "metres"),
        "yaw_deg": lambda v: None if _is_number(v) and -360 <= v <= 360 else f"yaw_deg must be a number of degrees in [-360, 360], got {json.dumps(v)}",
        "grid": lambda v: None if isinstance(v, list) and len(v) == 2 and all(isinstance(a, int) and not isinstance(a, bool) and 1 <= a <= 20 for a in v)
        else f"grid must be [columns, rows], integers 1-20, got {json.dumps(v)}",
        "marker_fraction": lambda v: None if _is_number(v) and 0.2 <= v <= 0.95 else f"marker_fraction must be a number in [0.2, 0.95], got {json.dumps(v)}",
        "dictionary": lambda v: None if isinstance(v, str) and v in _DICTIONARIES else f"dictionary must name an OpenCV ArUco dictionary such as \"DICT_5X5_250\", got {json.dumps(v)}",
        "faces": lambda v: None if isinstance(v, list) and v and all(f in FACES for f in v) and len(set(v)) == len(v)
        else f"faces must be a list of distinct names out of {list(FACES)}, got {json.dumps(v)}",
        "page_margin": lambda v: None if _is_number(v) and 0 <= v <= 0.5 else f"page_margin must be a number of metres in [0, 0.5], got {json.dumps(v)}",
        "_comment": lambda v: None,
    }
    for k, check in checks.items():
        if k in data:
            msg = check(data[k])
            if msg:
                out.append(msg)
    if "placements" in data:
        pl = data["placements"]
        if not isinstance(pl, list):
            out.append(f"placements must be a list of {{\"centre\": [x, y, z], \"yaw_deg\": a}}, got {json.dumps(pl)}")
        else:
            for k, p in enumerate(pl):
                if not isinstance(p, dict):
                    out.append(f"placement {k} must be an object {{\"centre\": [x, y, z], \"yaw_deg\": a}}")
                    continue
                extra = sorted(set(p) - {"centre", "yaw_deg"})
                lacking = [f for f in ("centre", "yaw_deg") if f not in p]
                if extra:
                    out.append(f"placement {k} has unknown field(s) {extra}")
                if lacking:
                    out.append(f"placement {k} lacks {lacking}")
                if "centre" in p and (m := _numbers(p["centre"], 3, -10.0, 10.0, f"placement {k}'s centre", "metres")):
                    out.append(m)
                if "yaw_deg" in p and not (_is_number(p["yaw_deg"]) and -360 <= p["yaw_deg"] <= 360):
                    out.append(f"placement {k}'s yaw_deg must be a number of degrees in [-360, 360]")
    return out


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


# the parameters of the fit: fx, fy, cx, cy, rotation vector (3), t (3), k1, k2, p1, p2, k3
N_PINHOLE, N_PARAMS = 10, 15

# where the subject's arms reach around the waist origin (DESIGN.md world frame), metres: the
# default adult body's shoulders (0.5 m up, 0.19 m out) plus a 0.72 m arm with its hand
WORKING_VOLUME = ((-0.9, 0.9), (-0.3, 1.3), (-0.5, 0.7))


def _project_params(params: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Frame pixels (n, 2) of world points through the camera of ``params`` (10 or 15 numbers)."""
    fx, fy, cx, cy = params[:4]
    R = _rodrigues(params[4:7])
    Xc = X @ R.T + params[7:10]
    x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
    if len(params) > N_PINHOLE:
        k1, k2, p1, p2, k3 = params[10:15]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        x, y = (x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x), y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y)
    return np.stack([fx * x + cx, fy * y + cy], axis=1)


def _residuals(params: np.ndarray, X: np.ndarray, x: np.ndarray) -> np.ndarray:
    return (_project_params(params, X) - x).ravel()


def _jacobian(params: np.ndarray, X: np.ndarray, r0: np.ndarray) -> np.ndarray:
    J = np.empty((len(r0), len(params)))
    for k in range(len(params)):
        h = 1e-6 * max(abs(params[k]), 1.0) if k < 4 or 7 <= k < 10 else 1e-7
        p = params.copy()
        p[k] += h
        J[:, k] = (_project_params(p, X).ravel() - r0) / h
    return J


# A weak prior on the lens (standard deviations of k1, k2, p1, p2, k3), weighed as if each were
# one more corner seen with PRIOR_PX of noise: without it, k2 and k3 of a box that covers the
# middle of the frame are free to bend the corners by tens of pixels (measured: 35 px at the
# working volume's edge for a lens without any distortion); with it they stay near zero
# unless the points ask for them.
LENS_PRIOR_SIGMA = np.array([0.5, 0.1, 0.01, 0.01, 0.05])
PRIOR_PX = 0.3


def _prior_info(n_params: int) -> np.ndarray:
    """The prior's information (diagonal, pixel^-2 units of the residuals) per parameter."""
    info = np.zeros(n_params)
    if n_params > N_PINHOLE:
        info[N_PINHOLE:] = (PRIOR_PX / LENS_PRIOR_SIGMA) ** 2
    return info


def _levenberg_marquardt(params: np.ndarray, X: np.ndarray, x: np.ndarray, *, iterations: int = 100,
                         free: np.ndarray | None = None) -> np.ndarray:
    """Levenberg-Marquardt (Marquardt's diagonal damping) on the reprojection error (and the lens prior).

    ``free``: which parameters move (bool mask); the others keep their values.
    """
    params = np.asarray(params, np.float64).copy()
    free = np.ones(len(params), bool) if free is None else np.asarray(free, bool)
    info = _prior_info(len(params))
    lam = 1e-3
    proj = _project_params(params, X).ravel()
    r = proj - x.ravel()
    cost = r @ r + info @ params**2
    for _ in range(iterations):
        J = _jacobian(params, X, proj)[:, free]
        JtJ = J.T @ J + np.diag(info[free])
        g = J.T @ r + (info * params)[free]
        improved = False
        for _ in range(10):
            step = np.zeros(len(params))
            try:
                step[free] = np.linalg.solve(JtJ + lam * np.diag(np.diag(JtJ) + 1e-12), -g)
            except np.linalg.LinAlgError:
                lam *= 4
                continue
            p = params + step
            pn = _project_params(p, X).ravel()
            rn = pn - x.ravel()
            cn = rn @ rn + info @ p**2
            if np.isfinite(cn) and cn < cost:
                small = cost - cn <= 1e-14 * cost
                params, proj, r, cost = p, pn, rn, cn
                lam = max(lam / 3, 1e-9)
                improved = not small
                break
            lam *= 4
        if not improved or np.linalg.norm(step) < 1e-12 * (1 + np.linalg.norm(params)):
            break
    return params


def _params_of(C: np.ndarray) -> np.ndarray:
    K, R, t = Camera(C).decompose()
    return np.concatenate([[K[0, 0], K[1, 1], K[0, 2], K[1, 2]], cv2.Rodrigues(R)[0].ravel(), t])


def _camera_of(params: np.ndarray, image_size=None) -> Camera:
    K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    C = K @ np.hstack([_rodrigues(params[4:7]), params[7:10, None]])
    dist = params[10:15] if len(params) > N_PINHOLE else None
    return Camera(C / np.linalg.norm(C), image_size=image_size, distortion=dist)


def refine_krt(C0: np.ndarray, X: np.ndarray, x: np.ndarray, *, iterations: int = 100) -> np.ndarray:
    """Levenberg-Marquardt over fx, fy, cx, cy, R, t (zero skew) from an initial C; returns C."""
    params = _levenberg_marquardt(_params_of(C0), np.asarray(X, np.float64), np.asarray(x, np.float64), iterations=iterations)
    K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    return K @ np.hstack([_rodrigues(params[4:7]), params[7:10, None]])


LENS_NAMES = ("k1", "k2", "p1", "p2", "k3")
# the lens models tried, simplest first (indices into k1, k2, p1, p2, k3)
LENS_MODELS = ((0,), (0, 1), (0, 1, 2, 3), (0, 1, 2, 3, 4))


def _fit(X: np.ndarray, x: np.ndarray, distortion: bool, start: np.ndarray | None = None,
         lens: tuple | None = None) -> tuple[np.ndarray, tuple]:
    """The parameters (10, or 15 with distortion) of the fit and the lens terms that were free.

    DLT, pinhole LM, then the lens models of LENS_MODELS from the simplest:
    the one with the least Bayesian information criterion, ``n ln(SSR / n) + k
    ln(n)`` (a term is kept only when the points ask for it: a k2 or k3 that
    the box's points cannot pin down bends the frame's corners, where no
    point is, by pixels). ``start`` and ``lens``: refit from there with those terms.
    """
    if start is not None:
        free = np.ones(len(start), bool)
        if len(start) > N_PINHOLE:
            free[N_PINHOLE:] = False
            free[[N_PINHOLE + i for i in lens]] = True
        return _levenberg_marquardt(start, X, x, free=free), lens
    pinhole = _levenberg_marquardt(_params_of(solve_dlt(X, x)), X, x)
    if not distortion:
        return pinhole, ()
    n = 2 * len(X)
    best = None
    for model in LENS_MODELS:
        free = np.ones(N_PARAMS, bool)
        free[N_PINHOLE:] = False
        free[[N_PINHOLE + i for i in model]] = True
        init = np.concatenate([pinhole, np.zeros(5)]) if best is None else best[1]
        q = _levenberg_marquardt(init, X, x, free=free)
        r = _residuals(q, X, x)
        bic = n * np.log(max(float(r @ r), 1e-300) / n) + (N_PINHOLE + len(model)) * np.log(n)
        if best is None or bic < best[0]:
            best = (bic, q, model)
    return best[1], best[2]


def working_volume_points(n: int = 7) -> np.ndarray:
    """(n^3, 3) grid over :data:`WORKING_VOLUME` (world metres)."""
    axes = [np.linspace(lo, hi, n) for lo, hi in WORKING_VOLUME]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def _in_view(camera: Camera, X: np.ndarray) -> np.ndarray:
    """Points in front of the camera whose image falls inside its frame (all in front without a size)."""
    ok = camera.depth(X) > 0
    if camera.image_size is not None:
        p = camera.project(X)
        w, h = camera.image_size
        ok &= (p[:, 0] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= h - 1)
    return ok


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
    views: np.ndarray = field(repr=False, default=None)  # (n,) the placement of the box each point belongs to
    photos: np.ndarray = field(repr=False, default=None)  # (n,) the photo each point was seen in
    # expected error (1 sigma, pixels) of a point of WORKING_VOLUME seen in the frame, from the
    # fit's covariance: the largest and the RMS over the volume
    volume_error_max: float = float("nan")
    volume_error_rms: float = float("nan")
    # leave-one-placement-out: RMS of each placement's points predicted by the fit to the others
    holdout_rms: list = field(default_factory=list)
    holdout_views: list = field(default_factory=list)  # the placement of each holdout_rms
    warnings: list = field(default_factory=list)  # what the photos leave under-determined
    params: np.ndarray = field(repr=False, default=None)
    lens_terms: tuple = ()  # the distortion terms the points determined (the others are zero)

    def summary(self) -> str:
        K, R, t = self.camera.decompose()
        text = (f"{self.n_points} points used ({self.n_outliers} outliers left out): reprojection RMS {self.rms:.3f} px, "
                f"max {self.max_error:.3f} px; camera centre {np.round(self.camera.center, 3).tolist()} m, "
                f"fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} px, principal point ({K[0, 2]:.1f}, {K[1, 2]:.1f})")
        if self.camera.has_distortion:
            text += ("; distortion k1 k2 p1 p2 k3 " + " ".join(f"{v:.4f}" for v in self.camera.distortion)
                     + f" (fitted: {' '.join(self.lens_terms)})")
        elif self.params is not None:
            text += "; no lens distortion (3x4 model)"
        if np.isfinite(self.volume_error_max):
            text += (f"\nexpected error in the working volume (x {WORKING_VOLUME[0]}, y {WORKING_VOLUME[1]}, z {WORKING_VOLUME[2]} m, "
                     f"from the fit's covariance; it leaves out what the lens model cannot represent, so with one "
                     f"placement the true error can be twice it): {self.volume_error_rms:.2f} px RMS, "
                     f"{self.volume_error_max:.2f} px largest")
        if self.holdout_rms:
            views = self.holdout_views or list(range(len(self.holdout_rms)))
            text += ("\nleave-one-placement-out: each placement's points predicted by the fit to the others: "
                     + ", ".join(f"placement {v}: " + ("no fit" if not np.isfinite(e) else f"{e:.2f} px RMS")
                                 for v, e in zip(views, self.holdout_rms)))
        return text

    def problems(self, boxes=(), *, max_rms: float = 2.0) -> list[str]:
        """Why this fit cannot be a real camera (empty when it is plausible); ``boxes``: the placed boxes."""
        out = []
        cam = self.camera
        K, _, _ = cam.decompose()
        if self.params is not None and (self.params[0] <= 0 or self.params[1] <= 0):
            out.append(f"the focal length is not positive (fx {self.params[0]:.1f}, fy {self.params[1]:.1f} px)")
        size = cam.image_size
        if size is not None and min(K[0, 0], K[1, 1]) < 0.1 * max(size):
            out.append(f"the focal length {min(K[0, 0], K[1, 1]):.1f} px is implausibly short for a {size[0]}x{size[1]} frame")
        if not (0.8 < K[0, 0] / K[1, 1] < 1.25):
            out.append(f"fx {K[0, 0]:.1f} and fy {K[1, 1]:.1f} px differ too much for square pixels")
        if size is not None and not (0 <= K[0, 2] <= size[0] and 0 <= K[1, 2] <= size[1]):
            out.append(f"the principal point ({K[0, 2]:.0f}, {K[1, 2]:.0f}) lies outside the frame")
        if self.rms > max_rms:
            out.append(f"the reprojection RMS {self.rms:.2f} px is over {max_rms:g} px")
        if self.points3d is not None and np.any(cam.depth(self.points3d[~self.outliers]) <= 0):
            out.append("points of the box lie behind the fitted camera")
        for k, b in enumerate(boxes):
            local = (cam.center - np.array(b.centre)) @ b.rotation()
            if np.all(np.abs(local) <= np.array(b.size) / 2 + 0.05):
                out.append(f"the camera centre {np.round(cam.center, 2).tolist()} m lies inside the box"
                           + (f" (placement {k})" if len(boxes) > 1 else ""))
                break
        if cam.has_distortion and size is not None:
            # the lens model must not fold over inside the frame: r_d grows with r up to the corners
            corners = cam._normalised(np.array([[0, 0], [size[0] - 1, 0], [0, size[1] - 1], [size[0] - 1, size[1] - 1]], float))
            k1, k2, _, _, k3 = cam.distortion
            r2 = np.linspace(0, 1.1 * float(np.max(np.sum(corners**2, axis=1))), 200)
            if np.any(1 + 3 * k1 * r2 + 5 * k2 * r2**2 + 7 * k3 * r2**3 <= 0):
                out.append("the fitted lens distortion folds over inside the frame")
        return out


def calibrate(X: np.ndarray, x: np.ndarray, *, image_size=None, outlier_px: float = 2.0, distortion: bool = True,
              views=None, holdout: bool = True) -> CalibrationResult:
    """C (and the lens, unless ``distortion=False``) from 3D-2D correspondences.

    Normalised DLT, Levenberg-Marquardt over fx, fy, cx, cy, R, t, then with
    k1, k2, p1, p2, k3 too; outliers flagged and the fit made again once.
    ``views`` (n,): the photo (placement) of each point, for the
    leave-one-placement-out figures (with 3 or more) and the warnings.
    """
    X = np.asarray(X, np.float64)
    x = np.asarray(x, np.float64)
    _check_points(X, x)
    box_views = views is not None  # photos of the box (not hand-measured points): the placement warnings apply
    views = np.zeros(len(X), int) if views is None else np.asarray(views, int)
    if distortion and len(X) < 30:
        distortion = False  # too few points to tell a lens from noise
    params, lens = _fit(X, x, distortion)
    err = np.linalg.norm(_project_params(params, X) - x, axis=1)
    limit = max(outlier_px, 4.0 * float(np.median(err)))
    out = err > limit
    if out.any() and (~out).sum() >= 6:
        try:
            params, lens = _fit(X[~out], x[~out], distortion)
        except CalibrationError:
            out[:] = False
        err = np.linalg.norm(_project_params(params, X) - x, axis=1)
    else:
        out[:] = False
    used = err[~out]
    try:
        cam = _camera_of(params, image_size)
    except ValueError:
        raise CalibrationError(
            f"the fit is implausible: its C is singular (fx {params[0]:.1f}, fy {params[1]:.1f} px, reprojection RMS "
            f"{float(np.sqrt(np.mean(used**2))):.1f} px), no real camera. Check that the photos are given in the order of "
            "box.json's placements (one photo per placement), that box.json lists every placement the box was moved to, "
            "and its size (docs/calibration.md)") from None
    result = CalibrationResult(cam, float(np.sqrt(np.mean(used**2))), float(used.max()), int((~out).sum()), int(out.sum()),
                               err, out, X, x, views, params=params, lens_terms=tuple(LENS_NAMES[i] for i in lens))
    _uncertainty(result, X[~out], x[~out], views[~out], holdout, lens, box_views=box_views)
    return result


def _uncertainty(result: CalibrationResult, X: np.ndarray, x: np.ndarray, views: np.ndarray, holdout: bool, lens: tuple,
                 *, box_views: bool = True) -> None:
    """The working-volume error from the covariance, leave-one-placement-out, and the warnings."""
    params = result.params
    cam = result.camera
    n, p = 2 * len(X), len(params)
    r = _residuals(params, X, x)
    free = np.ones(p, bool)
    if p > N_PINHOLE:
        free[N_PINHOLE:] = False
        free[[N_PINHOLE + i for i in lens]] = True
    J = _jacobian(params, X, _project_params(params, X).ravel())[:, free]
    sigma2 = max(float(r @ r) / max(n - int(free.sum()), 1), 1e-12)
    # the covariance of the free parameters: the points' information (residual variance sigma2) and the
    # lens prior's; the lens terms left out count as known (zero)
    cov = np.zeros((p, p))
    cov[np.ix_(free, free)] = np.linalg.pinv(J.T @ J / sigma2 + np.diag(_prior_info(p)[free] / PRIOR_PX**2), rcond=1e-12)
    W = working_volume_points()
    W = W[_in_view(cam, W)]
    if len(W):
        G = _jacobian(params, W, _project_params(params, W).ravel()).reshape(len(W), 2, p)
        var = np.einsum("nip,pq,niq->n", G, cov, G)
        e = np.sqrt(np.maximum(var, 0))
        result.volume_error_max, result.volume_error_rms = float(e.max()), float(np.sqrt(np.mean(e**2)))
    groups = np.unique(views)
    if holdout and len(groups) >= 3:
        for g in groups:
            keep = views != g
            try:
                q, _ = _fit(X[keep], x[keep], p > N_PINHOLE, start=params, lens=lens)
            except CalibrationError:
                result.holdout_rms.append(float("nan"))
                continue
            d = np.linalg.norm(_project_params(q, X[~keep]) - x[~keep], axis=1)
            result.holdout_rms.append(float(np.sqrt(np.mean(d**2))))
        result.holdout_views = [int(g) for g in groups]
    w = result.warnings
    if len(groups) < 2 and box_views:
        w.append("one placement of the box: C is extrapolated from one box to the arms' whole reach; "
                 "photograph the box at 3-4 placements across the working volume (docs/calibration.md)")
    depth = cam.depth(X) / np.linalg.norm(cam.C[2, :3])
    spread = (np.percentile(depth, 95) - np.percentile(depth, 5)) / max(np.median(depth), 1e-9)
    if spread < 0.1:
        w.append(f"the points span only {100 * spread:.0f} % of their distance in depth: place the box nearer and "
                 "farther too, or turn it so that its faces recede")
    if np.isfinite(result.volume_error_max) and result.volume_error_max > 0.5:
        w.append(f"the working volume's expected error reaches {result.volume_error_max:.2f} px: add placements "
                 "where the arms reach (left, right, raised)")
    if result.holdout_rms and np.nanmax(result.holdout_rms) > 2 * result.rms + 0.3:
        w.append(f"a placement's points are predicted with {np.nanmax(result.holdout_rms):.2f} px RMS by the others' fit: "
                 "check that placement's centre and yaw_deg in box.json, and the lens model")
    if p > N_PINHOLE and cam.image_size is not None:
        wid, hei = cam.image_size
        corner = float(np.max(np.linalg.norm(cam._normalised(np.array([[0, 0], [wid - 1, hei - 1], [wid - 1, 0], [0, hei - 1]], float)), axis=1)))
        reach = float(np.max(np.linalg.norm(cam._normalised(cam.undistort_points(x)), axis=1)))
        if reach < 0.5 * corner:
            w.append("the box's points cover only the middle of the frame: the lens distortion is extrapolated toward "
                     "the corners; take a photo with the box nearer an edge of the frame")


def calibrate_images(images: list[np.ndarray], box: CalibrationBox, *, distortion: bool = True,
                     names: list[str] | None = None) -> CalibrationResult:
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
    X, x, photos = [], [], []
    names = list(names) if names is not None else [f"image {k}" for k in range(len(images))]
    for k, (im, placed) in enumerate(zip(images, boxes)):
        a, b, _ = detect_box(im, placed)
        X.append(a)
        x.append(b)
        photos.append(np.full(len(a), k))
    counts = [len(a) for a in X]
    empty = [names[k] for k, c in enumerate(counts) if c == 0]
    if empty and len(images) > 1:  # a photo that adds nothing would leave its placement out silently
        raise CalibrationError(
            f"no marker of the box was found in {', '.join(empty)} ({len(empty)} of {len(images)} photos): blurred, "
            "too dark, or not the box? Retake it, or leave it out together with its placement in box.json")
    X, x, photos = np.concatenate(X), np.concatenate(x), np.concatenate(photos)
    placement = photos if len(box.placed()) > 1 else np.zeros(len(X), int)
    if len(X) == 0:
        raise CalibrationError(
            f"no marker of the box ({box.dictionary}) was found in the image(s); check the lighting, that the "
            "pages are flat and in focus, and that the box file matches the printed pages"
        )
    result = calibrate(X, x, image_size=sizes.pop(), distortion=distortion, views=placement)
    result.photos = photos
    few = [f"{names[k]} ({c} points)" for k, c in enumerate(counts) if 0 < c < 0.25 * max(counts)]
    if few:
        result.warnings.append(f"few markers were found in {', '.join(few)}: check focus and light there, or that "
                               "the box faces the camera")
    return result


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

    A camera with lens distortion: the ideal (pinhole C) image is rendered on a
    canvas with the margin the lens sees beyond the frame, then warped through
    the lens (:meth:`Camera.distort_image`, the inverse distortion map) at the
    supersampled resolution, before the area average and the noise.
    """
    if camera.has_distortion and supersample <= 1:
        w, h = camera.image_size
        edge = np.concatenate([np.stack([np.linspace(0, w - 1, 64), np.full(64, y)], 1) for y in (0, h - 1)]
                              + [np.stack([np.full(64, x), np.linspace(0, h - 1, 64)], 1) for x in (0, w - 1)])
        ideal = camera.undistort_points(edge)
        lo = np.floor(np.minimum(ideal.min(axis=0), 0)) - 4
        hi = np.ceil(np.maximum(ideal.max(axis=0), [w - 1, h - 1])) + 4
        shift = np.array([[1, 0, -lo[0]], [0, 1, -lo[1]], [0, 0, 1.0]])
        canvas = Camera(shift @ camera.C, image_size=(int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1))
        img = render_box_image(box, canvas, noise_sigma=0.0, blur_sigma=blur_sigma, seed=seed, px_per_m=px_per_m,
                               supersample=1).astype(np.float32)
        img = camera.distort_image(img, origin=lo)
        img = img + np.random.default_rng(seed + 2).normal(0, noise_sigma, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    s = int(supersample)
    if s > 1:
        # high-resolution pixel X = s * x + (s - 1) / 2 for pixel centres x
        up = np.array([[s, 0, (s - 1) / 2], [0, s, (s - 1) / 2], [0, 0, 1.0]])
        w, h = camera.image_size
        hi = Camera(up @ camera.C, image_size=(w * s, h * s), distortion=camera.distortion)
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
