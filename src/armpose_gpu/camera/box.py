"""The calibration box: its description (a small JSON file), its marker layout per face, and a
rendered image of it (for printing checks and tests)."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from .._checks import read_json
from .camera import Camera

__all__ = ["CalibrationError", "CalibrationBox", "FACES", "box_schema_problems", "render_box_image"]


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
                raise CalibrationError(
                    f'placement {k} must be an object with "centre": [x, y, z] and optional "yaw_deg"'
                )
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
        cv2.putText(
            img,
            f"armpose-gpu box: {face}",
            (int(0.2 * self.page_margin * px_per_m), int(0.7 * self.page_margin * px_per_m)),
            cv2.FONT_HERSHEY_SIMPLEX,
            max(0.4, px_per_m / 4000),
            0,
            max(1, int(px_per_m / 2000)),
            cv2.LINE_AA,
        )
        return img

    def placed(self) -> list[CalibrationBox]:
        """One box per placement (just this one when it was never moved)."""
        if not self.placements:
            return [self]
        return [
            dataclasses.replace(self, centre=p["centre"], yaw_deg=p["yaw_deg"], placements=()) for p in self.placements
        ]

    # -- files -------------------------------------------------------------------------------
    def to_dict(self) -> dict:
        return {
            "size": list(self.size),
            "centre": list(self.centre),
            "yaw_deg": self.yaw_deg,
            "grid": list(self.grid),
            "marker_fraction": self.marker_fraction,
            "dictionary": self.dictionary,
            "faces": list(self.faces),
            "page_margin": self.page_margin,
            "placements": [{"centre": list(p["centre"]), "yaw_deg": p["yaw_deg"]} for p in self.placements],
            "_comment": (
                "metres; world frame: origin at the subject's waist centre, +Y up, +Z toward the camera, "
                "+X to the subject's left"
            ),
        }

    def save(self, path: str | Path) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> CalibrationBox:
        path = Path(path)
        try:
            data = read_json(path, "box file", "; make one with `armpose-gpu calibration-target`")
        except ValueError as exc:
            raise CalibrationError(str(exc)) from None
        if not isinstance(data, dict):
            raise CalibrationError(f"box file {path} must hold a JSON object")
        problems = box_schema_problems(data)
        if problems:
            raise CalibrationError(
                f"box file {path}: "
                + "; ".join(problems)
                + " (`armpose-gpu calibration-target` writes every field; docs/calibration.md)"
            )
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
        out.append(
            f"missing required field(s) {missing}"
            + (
                ""
                if placements or "placements" in missing
                else " (centre and yaw_deg may instead be given per photo in placements)"
            )
        )
    checks = {
        "size": lambda v: _numbers(v, 3, 0.05, 5.0, "size", "metres"),
        "centre": lambda v: _numbers(v, 3, -10.0, 10.0, "centre", "metres"),
        "yaw_deg": lambda v: (
            None
            if _is_number(v) and -360 <= v <= 360
            else f"yaw_deg must be a number of degrees in [-360, 360], got {json.dumps(v)}"
        ),
        "grid": lambda v: (
            None
            if isinstance(v, list)
            and len(v) == 2
            and all(isinstance(a, int) and not isinstance(a, bool) and 1 <= a <= 20 for a in v)
            else f"grid must be [columns, rows], integers 1-20, got {json.dumps(v)}"
        ),
        "marker_fraction": lambda v: (
            None
            if _is_number(v) and 0.2 <= v <= 0.95
            else f"marker_fraction must be a number in [0.2, 0.95], got {json.dumps(v)}"
        ),
        "dictionary": lambda v: (
            None
            if isinstance(v, str) and v in _DICTIONARIES
            else f'dictionary must name an OpenCV ArUco dictionary such as "DICT_5X5_250", got {json.dumps(v)}'
        ),
        "faces": lambda v: (
            None
            if isinstance(v, list) and v and all(f in FACES for f in v) and len(set(v)) == len(v)
            else f"faces must be a list of distinct names out of {list(FACES)}, got {json.dumps(v)}"
        ),
        "page_margin": lambda v: (
            None
            if _is_number(v) and 0 <= v <= 0.5
            else f"page_margin must be a number of metres in [0, 0.5], got {json.dumps(v)}"
        ),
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
            out.append(f'placements must be a list of {{"centre": [x, y, z], "yaw_deg": a}}, got {json.dumps(pl)}')
        else:
            for k, p in enumerate(pl):
                if not isinstance(p, dict):
                    out.append(f'placement {k} must be an object {{"centre": [x, y, z], "yaw_deg": a}}')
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


# -- synthetic images for validation ----------------------------------------------------------------
def render_box_image(
    box: CalibrationBox,
    camera: Camera,
    *,
    noise_sigma: float = 2.0,
    blur_sigma: float = 0.6,
    seed: int = 0,
    px_per_m: float = 8000.0,
    supersample: int = 3,
) -> np.ndarray:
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
        edge = np.concatenate(
            [np.stack([np.linspace(0, w - 1, 64), np.full(64, y)], 1) for y in (0, h - 1)]
            + [np.stack([np.full(64, x), np.linspace(0, h - 1, 64)], 1) for x in (0, w - 1)]
        )
        ideal = camera.undistort_points(edge)
        lo = np.floor(np.minimum(ideal.min(axis=0), 0)) - 4
        hi = np.ceil(np.maximum(ideal.max(axis=0), [w - 1, h - 1])) + 4
        shift = np.array([[1, 0, -lo[0]], [0, 1, -lo[1]], [0, 0, 1.0]])
        canvas = Camera(shift @ camera.C, image_size=(int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1))
        img = render_box_image(
            box, canvas, noise_sigma=0.0, blur_sigma=blur_sigma, seed=seed, px_per_m=px_per_m, supersample=1
        ).astype(np.float32)
        img = camera.distort_image(img, origin=lo)
        img = img + np.random.default_rng(seed + 2).normal(0, noise_sigma, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)
    s = int(supersample)
    if s > 1:
        # high-resolution pixel X = s * x + (s - 1) / 2 for pixel centres x
        up = np.array([[s, 0, (s - 1) / 2], [0, s, (s - 1) / 2], [0, 0, 1.0]])
        w, h = camera.image_size
        hi = Camera(up @ camera.C, image_size=(w * s, h * s), distortion=camera.distortion)
        big = render_box_image(
            box, hi, noise_sigma=0.0, blur_sigma=blur_sigma * s, seed=seed, px_per_m=px_per_m, supersample=1
        )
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
