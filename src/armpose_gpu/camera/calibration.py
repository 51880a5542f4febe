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

This module holds the calibration as a user runs it (:func:`calibrate_images`,
:func:`calibrate`, :class:`CalibrationResult` with its uncertainty); the box
and its rendering are in ``box.py``, the marker detection in ``markers.py``,
the DLT and Levenberg-Marquardt fit in ``fit.py``.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .box import FACES, CalibrationBox, CalibrationError, box_schema_problems, render_box_image
from .camera import Camera
from .fit import (
    LENS_NAMES,
    WORKING_VOLUME,
    camera_of,
    check_points,
    fit_params,
    project_params,
    refine_krt,
    solve_dlt,
    uncertainty,
    working_volume_points,
)
from .markers import detect_box

__all__ = [
    "CalibrationBox",
    "CalibrationResult",
    "CalibrationError",
    "detect_box",
    "solve_dlt",
    "refine_krt",
    "WORKING_VOLUME",
    "working_volume_points",
    "box_schema_problems",
    "calibrate",
    "calibrate_images",
    "read_correspondences",
    "render_box_image",
    "FACES",
]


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
        text = (
            f"{self.n_points} points used ({self.n_outliers} outliers left out): reprojection RMS {self.rms:.3f} px, "
            f"max {self.max_error:.3f} px; camera centre {np.round(self.camera.center, 3).tolist()} m, "
            f"fx {K[0, 0]:.1f} fy {K[1, 1]:.1f} px, principal point ({K[0, 2]:.1f}, {K[1, 2]:.1f})"
        )
        if self.camera.has_distortion:
            text += (
                "; distortion k1 k2 p1 p2 k3 "
                + " ".join(f"{v:.4f}" for v in self.camera.distortion)
                + f" (fitted: {' '.join(self.lens_terms)})"
            )
        elif self.params is not None:
            text += "; no lens distortion (3x4 model)"
        if np.isfinite(self.volume_error_max):
            text += (
                f"\nexpected error in the working volume (x {WORKING_VOLUME[0]}, y {WORKING_VOLUME[1]}, "
                f"z {WORKING_VOLUME[2]} m, from the fit's covariance; it leaves out what the lens model cannot "
                f"represent, so with one placement the true error can be twice it): "
                f"{self.volume_error_rms:.2f} px RMS, {self.volume_error_max:.2f} px largest"
            )
        if self.holdout_rms:
            views = self.holdout_views or list(range(len(self.holdout_rms)))
            text += (
                "\nleave-one-placement-out: each placement's points predicted by the fit to the others: "
                + ", ".join(
                    f"placement {v}: " + ("no fit" if not np.isfinite(e) else f"{e:.2f} px RMS")
                    for v, e in zip(views, self.holdout_rms)
                )
            )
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
            out.append(
                f"the focal length {min(K[0, 0], K[1, 1]):.1f} px is implausibly short for a {size[0]}x{size[1]} frame"
            )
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
                out.append(
                    f"the camera centre {np.round(cam.center, 2).tolist()} m lies inside the box"
                    + (f" (placement {k})" if len(boxes) > 1 else "")
                )
                break
        if cam.has_distortion and size is not None:
            # the lens model must not fold over inside the frame: r_d grows with r up to the corners
            corners = cam._normalised(
                np.array([[0, 0], [size[0] - 1, 0], [0, size[1] - 1], [size[0] - 1, size[1] - 1]], float)
            )
            k1, k2, _, _, k3 = cam.distortion
            r2 = np.linspace(0, 1.1 * float(np.max(np.sum(corners**2, axis=1))), 200)
            if np.any(1 + 3 * k1 * r2 + 5 * k2 * r2**2 + 7 * k3 * r2**3 <= 0):
                out.append("the fitted lens distortion folds over inside the frame")
        return out


def calibrate(
    X: np.ndarray,
    x: np.ndarray,
    *,
    image_size=None,
    outlier_px: float = 2.0,
    distortion: bool = True,
    views=None,
    holdout: bool = True,
) -> CalibrationResult:
    """C (and the lens, unless ``distortion=False``) from 3D-2D correspondences.

    Normalised DLT, Levenberg-Marquardt over fx, fy, cx, cy, R, t, then with
    k1, k2, p1, p2, k3 too; outliers flagged and the fit made again once.
    ``views`` (n,): the photo (placement) of each point, for the
    leave-one-placement-out figures (with 3 or more) and the warnings.
    """
    X = np.asarray(X, np.float64)
    x = np.asarray(x, np.float64)
    check_points(X, x)
    box_views = views is not None  # photos of the box (not hand-measured points): the placement warnings apply
    views = np.zeros(len(X), int) if views is None else np.asarray(views, int)
    if distortion and len(X) < 30:
        distortion = False  # too few points to tell a lens from noise
    params, lens = fit_params(X, x, distortion)
    err = np.linalg.norm(project_params(params, X) - x, axis=1)
    limit = max(outlier_px, 4.0 * float(np.median(err)))
    out = err > limit
    if out.any() and (~out).sum() >= 6:
        try:
            params, lens = fit_params(X[~out], x[~out], distortion)
        except CalibrationError:
            out[:] = False
        err = np.linalg.norm(project_params(params, X) - x, axis=1)
    else:
        out[:] = False
    used = err[~out]
    try:
        cam = camera_of(params, image_size)
    except ValueError:
        raise CalibrationError(
            f"the fit is implausible: its C is singular (fx {params[0]:.1f}, fy {params[1]:.1f} px, reprojection RMS "
            f"{float(np.sqrt(np.mean(used**2))):.1f} px), no real camera. Check that the photos are given in the "
            "order of box.json's placements (one photo per placement), that box.json lists every placement the box "
            "was moved to, and its size (docs/calibration.md)"
        ) from None
    result = CalibrationResult(
        cam,
        float(np.sqrt(np.mean(used**2))),
        float(used.max()),
        int((~out).sum()),
        int(out.sum()),
        err,
        out,
        X,
        x,
        views,
        params=params,
        lens_terms=tuple(LENS_NAMES[i] for i in lens),
    )
    uncertainty(result, X[~out], x[~out], views[~out], holdout, lens, box_views=box_views)
    return result


def calibrate_images(
    images: list[np.ndarray], box: CalibrationBox, *, distortion: bool = True, names: list[str] | None = None
) -> CalibrationResult:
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
        raise CalibrationError(
            f"the box file lists {len(boxes)} placements but {len(images)} image(s) were given; "
            "give one image per placement, in order"
        )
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
            "too dark, or not the box? Retake it, or leave it out together with its placement in box.json"
        )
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
        result.warnings.append(
            f"few markers were found in {', '.join(few)}: check focus and light there, or that the box faces the camera"
        )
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
