"""Finding the box in a photo: ArUco marker detection and sub-pixel refinement of the markers' corners,
matched to their known 3D points."""

from __future__ import annotations

import cv2
import numpy as np

from .box import CalibrationBox, CalibrationError

__all__ = ["detect_box", "refine_marker_corners"]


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
