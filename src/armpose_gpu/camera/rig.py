"""Several cameras calibrated in one world frame: where each stands, their poses relative to the first, and how
well their views of one placement of the box agree.

Every camera of a rig is calibrated on its own (``armpose-gpu calibrate``, once per camera, with the same
box.json): they share one world frame only if every camera photographed the same placements of the box. Nothing
in one camera's file can show that the box moved between its photos and another camera's; what shows it is one
more placement of the box photographed by every camera without moving it, and the box's corners triangulated from
those photos (:func:`box_agreement`): each view's ray through a corner must meet the others' at the corner's known
position. One camera in a frame shifted by a few centimetres puts the triangulated corners centimetres away from
it, and that view's own projection of the known corners pixels away from what it saw.

Photos that ``calibrate`` used agree by construction (each camera's C was fitted to them): they check that the
cameras were calibrated with that placement, not that the box stayed put. The multi-view Matcher takes the
cameras in the order given here (view 0 first).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .box import CalibrationBox, CalibrationError
from .camera import Camera
from .fit import in_view, working_volume_points
from .markers import detect_box

__all__ = [
    "CameraPlace",
    "RelativePose",
    "BoxAgreement",
    "camera_place",
    "relative_pose",
    "triangulate",
    "box_agreement",
    "volume_coverage",
    "FRAME_MM",
    "VIEWS_PX",
]

# the triangulated corners' median distance from their known positions above which the cameras are taken not to
# share one world frame (synthetic rigs calibrated from four placements: 0.5-1.0 mm; one camera calibrated on a
# box moved by 1-3.6 cm: 14-27 mm)
FRAME_MM = 5.0
# the median reprojection error of the triangulated corners in a view above which the views disagree, pixels
# (the same rigs: 0.01-0.04 px; the moved box: 1.0-2.6 px)
VIEWS_PX = 1.0


def _rotation_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))


@dataclass(frozen=True)
class CameraPlace:
    """Where a camera stands in the world frame and where it looks."""

    centre: np.ndarray  # (3,) world metres
    direction: np.ndarray  # (3,) unit world vector of the optical axis (the camera's +z)
    azimuth_deg: float  # of the centre about +Y, seen from above: 0 in front of the subject (+Z), + to its left (+X)
    elevation_deg: float  # of the centre above the waist origin, seen from the origin
    down_deg: float  # how far the optical axis tilts below the horizontal


def camera_place(camera: Camera) -> CameraPlace:
    """The camera's centre, viewing direction and bearing from the subject (DESIGN.md world frame)."""
    _, R, _ = camera.decompose()
    c = camera.center
    d = R[2] / np.linalg.norm(R[2])
    return CameraPlace(
        centre=c,
        direction=d,
        azimuth_deg=float(np.degrees(np.arctan2(c[0], c[2]))),
        elevation_deg=float(np.degrees(np.arctan2(c[1], np.hypot(c[0], c[2])))),
        down_deg=float(np.degrees(np.arcsin(np.clip(-d[1], -1.0, 1.0)))),
    )


@dataclass(frozen=True)
class RelativePose:
    """Camera ``other``'s pose relative to camera ``first``: ``x_other = R x_first + t`` in camera coordinates."""

    R: np.ndarray  # (3, 3) first camera's axes -> other camera's axes
    t: np.ndarray  # (3,) metres
    baseline_m: float  # distance between the centres
    rotation_deg: float  # angle of R
    axes_deg: float  # angle between the optical axes
    position: np.ndarray  # (3,) other's centre in the first camera's coordinates (x right, y down, z forward), m


def relative_pose(first: Camera, other: Camera) -> RelativePose:
    """``other`` relative to ``first`` (each C decomposed into K [R | t])."""
    _, R0, t0 = first.decompose()
    _, R1, t1 = other.decompose()
    R = R1 @ R0.T
    t = t1 - R @ t0
    c0, c1 = first.center, other.center
    return RelativePose(
        R=R,
        t=t,
        baseline_m=float(np.linalg.norm(c1 - c0)),
        rotation_deg=_rotation_deg(R),
        axes_deg=float(np.degrees(np.arccos(np.clip(R0[2] @ R1[2], -1.0, 1.0)))),
        position=R0 @ (c1 - c0),
    )


def triangulate(cameras, pixels, *, distorted: bool = True) -> np.ndarray:
    """World points (n, 3) from their pixels in several views: linear triangulation over every view that sees them.

    ``pixels``: one (n, 2) array per camera, NaN where that view does not see the point; ``distorted``: pixels of
    the frame as the lens gives it (undistorted first), else ideal pixels. The direct linear transform (two rows
    ``x C3 - C1``, ``y C3 - C2`` per view, solved by SVD), reweighted twice by each view's depth so that it
    minimises (nearly) the pixel error rather than depth times it. NaN where fewer than two views see a point.
    """
    cameras = list(cameras)
    if len(pixels) != len(cameras):
        raise ValueError(f"{len(pixels)} arrays of pixels for {len(cameras)} cameras")
    n = len(pixels[0]) if len(pixels) else 0
    ideal = []
    for cam, px in zip(cameras, pixels):
        px = np.asarray(px, np.float64).reshape(-1, 2)
        if len(px) != n:
            raise ValueError("every view must give pixels for the same points (NaN where it does not see one)")
        ok = np.all(np.isfinite(px), axis=1)
        q = np.full_like(px, np.nan)
        q[ok] = cam.undistort_points(px[ok]) if distorted else px[ok]
        ideal.append(q)
    Cs = [cam.C / np.linalg.norm(cam.C[2, :3]) for cam in cameras]  # third row in metres of depth
    X = np.full((n, 3), np.nan)
    for i in range(n):
        views = [(C, q[i]) for C, q in zip(Cs, ideal) if np.all(np.isfinite(q[i]))]
        if len(views) < 2:
            continue
        w = np.ones(len(views))
        for _ in range(3):
            A = np.concatenate([[(x[0] * C[2] - C[0]) / s, (x[1] * C[2] - C[1]) / s] for (C, x), s in zip(views, w)])
            _, _, vt = np.linalg.svd(A)
            h = vt[-1]
            if abs(h[3]) < 1e-12:
                break
            X[i] = h[:3] / h[3]
            w = np.array([max(C[2, :3] @ X[i] + C[2, 3], 1e-6) for C, _ in views])
    return X


@dataclass
class BoxAgreement:
    """How well the views of one placement of the box agree: its corners seen in two or more views, triangulated.

    Rows are the corners seen in at least two views (``keys``: marker id, corner 0-3); per view, NaN where that
    view did not see the corner.
    """

    keys: list  # (marker id, corner index) per corner
    known: np.ndarray  # (n, 3) where box.json's placement puts each corner, world metres
    triangulated: np.ndarray  # (n, 3) from every view that saw it
    seen: np.ndarray  # (views, n) bool
    reprojection: np.ndarray  # (views, n) pixels: the triangulated corner through the camera (and its lens)
    known_error: np.ndarray  # (views, n) pixels: the known corner through the camera, against where it was seen
    detected: list = field(default_factory=list)  # corners found per view (also those seen in that view only)

    @property
    def distance_mm(self) -> np.ndarray:
        """(n,) of each triangulated corner from its known position, millimetres."""
        return 1000.0 * np.linalg.norm(self.triangulated - self.known, axis=1)

    @property
    def median_mm(self) -> float:
        return float(np.median(self.distance_mm)) if len(self.keys) else float("nan")

    @property
    def max_mm(self) -> float:
        return float(np.max(self.distance_mm)) if len(self.keys) else float("nan")

    def view_px(self, k: int, which: str = "reprojection") -> tuple[float, float]:
        """(median, max) pixel error in view ``k`` over the corners it saw: ``reprojection`` or ``known``."""
        e = (self.reprojection if which == "reprojection" else self.known_error)[k]
        e = e[np.isfinite(e)]
        return (float(np.median(e)), float(np.max(e))) if len(e) else (float("nan"), float("nan"))

    @property
    def one_world_frame(self) -> bool:
        """The corners lie where box.json says (median within :data:`FRAME_MM`) and every view agrees with them
        (median reprojection within :data:`VIEWS_PX`)."""
        if not len(self.keys):
            return False
        return self.median_mm <= FRAME_MM and all(
            self.view_px(k)[0] <= VIEWS_PX for k in range(len(self.seen)) if self.seen[k].any()
        )

    def worst_view(self) -> int:
        """The view whose projection of the known corners is farthest from what it saw (the camera, or the photo,
        that is out of the others' frame when one is)."""
        return int(np.nanargmax([self.view_px(k, "known")[0] for k in range(len(self.seen))]))


def box_agreement(cameras, images, box: CalibrationBox, *, names=None) -> BoxAgreement:
    """Detect the box's markers in one photo per camera (the same placement, ``box`` placed where it stood),
    triangulate the corners that two or more views see, and measure them against their known positions.

    A photo must be its camera's frame size; a photo without a marker, or fewer than two views that share a
    corner, is a :class:`CalibrationError` naming it.
    """
    cameras, images = list(cameras), list(images)
    names = list(names) if names is not None else [f"photo {k}" for k in range(len(images))]
    if len(images) != len(cameras):
        raise CalibrationError(f"{len(images)} photo(s) for {len(cameras)} cameras: give one photo per camera")
    if box.placements:
        raise CalibrationError("give the box at the one placement the photos show (CalibrationBox.placed()[k])")
    found = []
    for cam, im, name in zip(cameras, images, names):
        if cam.image_size is not None and (im.shape[1], im.shape[0]) != tuple(cam.image_size):
            raise CalibrationError(
                f"{name} is {im.shape[1]}x{im.shape[0]} but its camera was calibrated at "
                f"{cam.image_size[0]}x{cam.image_size[1]}: give each camera's photo in the cameras' order"
            )
        X, x, ids = detect_box(im, box)
        if not ids:
            raise CalibrationError(
                f"no marker of the box was found in {name}: blurred, too dark, or not the box? "
                "Every camera must see the box at the same placement"
            )
        found.append({(i, c): (X[4 * m + c], x[4 * m + c]) for m, i in enumerate(ids) for c in range(4)})
    keys = sorted(set().union(*found))
    keys = [k for k in keys if sum(k in f for f in found) >= 2]
    if not keys:
        raise CalibrationError(
            "no corner of the box is seen by two cameras: place the box where every camera sees two of its faces"
        )
    known = np.array([next(f[k][0] for f in found if k in f) for k in keys])
    pixels = [np.array([f[k][1] if k in f else (np.nan, np.nan) for k in keys]) for f in found]
    X = triangulate(cameras, pixels)
    seen = np.array([[k in f for k in keys] for f in found])
    reproj = np.full(seen.shape, np.nan)
    known_err = np.full(seen.shape, np.nan)
    for v, (cam, px) in enumerate(zip(cameras, pixels)):
        s = seen[v]
        reproj[v, s] = np.linalg.norm(cam.project(X[s], distort=True) - px[s], axis=1)
        known_err[v, s] = np.linalg.norm(cam.project(known[s], distort=True) - px[s], axis=1)
    return BoxAgreement(keys, known, X, seen, reproj, known_err, detected=[len(f) for f in found])


def volume_coverage(cameras, n: int = 7) -> tuple[list[float], float]:
    """The fraction of the working volume's n^3 grid points (:data:`fit.WORKING_VOLUME`, the arms' reach) each
    camera sees in its frame, and the fraction two or more cameras see."""
    W = working_volume_points(n)
    seen = np.array([in_view(cam, W) for cam in cameras])
    return [float(s.mean()) for s in seen], float((seen.sum(axis=0) >= 2).mean())
