"""Solving C from 2D-3D correspondences: the normalised direct linear transform, then
Levenberg-Marquardt over K, R, t and the lens, with the lens model chosen by BIC."""

from __future__ import annotations

from typing import TYPE_CHECKING

import cv2
import numpy as np

from .box import CalibrationError
from .camera import Camera

if TYPE_CHECKING:
    from .calibration import CalibrationResult

__all__ = [
    "solve_dlt",
    "refine_krt",
    "fit_params",
    "camera_of",
    "check_points",
    "project_params",
    "uncertainty",
    "in_view",
    "working_volume_points",
    "WORKING_VOLUME",
    "LENS_NAMES",
    "LENS_MODELS",
]


# -- solving --------------------------------------------------------------------------------------------
def _normaliser(x: np.ndarray) -> np.ndarray:
    d = x.shape[1]
    c = x.mean(axis=0)
    s = np.sqrt(d) / max(np.mean(np.linalg.norm(x - c, axis=1)), 1e-12)
    T = np.eye(d + 1)
    T[:d, :d] *= s
    T[:d, d] = -s * c
    return T


def check_points(X: np.ndarray, x: np.ndarray) -> None:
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
    check_points(X, x)
    T3, T2 = _normaliser(X), _normaliser(x)
    Xn = np.c_[X, np.ones(len(X))] @ T3.T
    xn = np.c_[x, np.ones(len(x))] @ T2.T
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


def project_params(params: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Frame pixels (n, 2) of world points through the camera of ``params`` (10 or 15 numbers)."""
    fx, fy, cx, cy = params[:4]
    R = _rodrigues(params[4:7])
    Xc = X @ R.T + params[7:10]
    x, y = Xc[:, 0] / Xc[:, 2], Xc[:, 1] / Xc[:, 2]
    if len(params) > N_PINHOLE:
        k1, k2, p1, p2, k3 = params[10:15]
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        x, y = (
            x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
            y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
        )
    return np.stack([fx * x + cx, fy * y + cy], axis=1)


def _residuals(params: np.ndarray, X: np.ndarray, x: np.ndarray) -> np.ndarray:
    return (project_params(params, X) - x).ravel()


def _jacobian(params: np.ndarray, X: np.ndarray, r0: np.ndarray) -> np.ndarray:
    J = np.empty((len(r0), len(params)))
    for k in range(len(params)):
        h = 1e-6 * max(abs(params[k]), 1.0) if k < 4 or 7 <= k < 10 else 1e-7
        p = params.copy()
        p[k] += h
        J[:, k] = (project_params(p, X).ravel() - r0) / h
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


def _levenberg_marquardt(
    params: np.ndarray, X: np.ndarray, x: np.ndarray, *, iterations: int = 100, free: np.ndarray | None = None
) -> np.ndarray:
    """Levenberg-Marquardt (Marquardt's diagonal damping) on the reprojection error (and the lens prior).

    ``free``: which parameters move (bool mask); the others keep their values.
    """
    params = np.asarray(params, np.float64).copy()
    free = np.ones(len(params), bool) if free is None else np.asarray(free, bool)
    info = _prior_info(len(params))
    lam = 1e-3
    proj = project_params(params, X).ravel()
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
            pn = project_params(p, X).ravel()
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


def camera_of(params: np.ndarray, image_size=None) -> Camera:
    K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    C = K @ np.hstack([_rodrigues(params[4:7]), params[7:10, None]])
    dist = params[10:15] if len(params) > N_PINHOLE else None
    return Camera(C / np.linalg.norm(C), image_size=image_size, distortion=dist)


def refine_krt(C0: np.ndarray, X: np.ndarray, x: np.ndarray, *, iterations: int = 100) -> np.ndarray:
    """Levenberg-Marquardt over fx, fy, cx, cy, R, t (zero skew) from an initial C; returns C."""
    params = _levenberg_marquardt(
        _params_of(C0), np.asarray(X, np.float64), np.asarray(x, np.float64), iterations=iterations
    )
    K = np.array([[params[0], 0, params[2]], [0, params[1], params[3]], [0, 0, 1.0]])
    return K @ np.hstack([_rodrigues(params[4:7]), params[7:10, None]])


LENS_NAMES = ("k1", "k2", "p1", "p2", "k3")


# the lens models tried, simplest first (indices into k1, k2, p1, p2, k3)
LENS_MODELS = ((0,), (0, 1), (0, 1, 2, 3), (0, 1, 2, 3, 4))


def fit_params(
    X: np.ndarray, x: np.ndarray, distortion: bool, start: np.ndarray | None = None, lens: tuple | None = None
) -> tuple[np.ndarray, tuple]:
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


def in_view(camera: Camera, X: np.ndarray) -> np.ndarray:
    """Points in front of the camera whose image falls inside its frame (all in front without a size)."""
    ok = camera.depth(X) > 0
    if camera.image_size is not None:
        p = camera.project(X)
        w, h = camera.image_size
        ok &= (p[:, 0] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= h - 1)
    return ok


def uncertainty(
    result: CalibrationResult,
    X: np.ndarray,
    x: np.ndarray,
    views: np.ndarray,
    holdout: bool,
    lens: tuple,
    *,
    box_views: bool = True,
) -> None:
    """The working-volume error from the covariance, leave-one-placement-out, and the warnings."""
    params = result.params
    cam = result.camera
    n, p = 2 * len(X), len(params)
    r = _residuals(params, X, x)
    free = np.ones(p, bool)
    if p > N_PINHOLE:
        free[N_PINHOLE:] = False
        free[[N_PINHOLE + i for i in lens]] = True
    J = _jacobian(params, X, project_params(params, X).ravel())[:, free]
    sigma2 = max(float(r @ r) / max(n - int(free.sum()), 1), 1e-12)
    # the covariance of the free parameters: the points' information (residual variance sigma2) and the
    # lens prior's; the lens terms left out count as known (zero)
    cov = np.zeros((p, p))
    cov[np.ix_(free, free)] = np.linalg.pinv(
        J.T @ J / sigma2 + np.diag(_prior_info(p)[free] / PRIOR_PX**2), rcond=1e-12
    )
    W = working_volume_points()
    W = W[in_view(cam, W)]
    if len(W):
        G = _jacobian(params, W, project_params(params, W).ravel()).reshape(len(W), 2, p)
        var = np.einsum("nip,pq,niq->n", G, cov, G)
        e = np.sqrt(np.maximum(var, 0))
        result.volume_error_max, result.volume_error_rms = float(e.max()), float(np.sqrt(np.mean(e**2)))
    groups = np.unique(views)
    if holdout and len(groups) >= 3:
        for g in groups:
            keep = views != g
            try:
                q, _ = fit_params(X[keep], x[keep], p > N_PINHOLE, start=params, lens=lens)
            except CalibrationError:
                result.holdout_rms.append(float("nan"))
                continue
            d = np.linalg.norm(project_params(q, X[~keep]) - x[~keep], axis=1)
            result.holdout_rms.append(float(np.sqrt(np.mean(d**2))))
        result.holdout_views = [int(g) for g in groups]
    w = result.warnings
    if len(groups) < 2 and box_views:
        w.append(
            "one placement of the box: C is extrapolated from one box to the arms' whole reach; "
            "photograph the box at 3-4 placements across the working volume (docs/calibration.md)"
        )
    depth = cam.depth(X) / np.linalg.norm(cam.C[2, :3])
    spread = (np.percentile(depth, 95) - np.percentile(depth, 5)) / max(np.median(depth), 1e-9)
    if spread < 0.1:
        w.append(
            f"the points span only {100 * spread:.0f} % of their distance in depth: place the box nearer and "
            "farther too, or turn it so that its faces recede"
        )
    if np.isfinite(result.volume_error_max) and result.volume_error_max > 0.5:
        w.append(
            f"the working volume's expected error reaches {result.volume_error_max:.2f} px: add placements "
            "where the arms reach (left, right, raised)"
        )
    if result.holdout_rms and np.nanmax(result.holdout_rms) > 2 * result.rms + 0.3:
        w.append(
            f"a placement's points are predicted with {np.nanmax(result.holdout_rms):.2f} px RMS by the others' fit: "
            "check that placement's centre and yaw_deg in box.json, and the lens model"
        )
    if p > N_PINHOLE and cam.image_size is not None:
        wid, hei = cam.image_size
        corner = float(
            np.max(
                np.linalg.norm(
                    cam._normalised(np.array([[0, 0], [wid - 1, hei - 1], [wid - 1, 0], [0, hei - 1]], float)), axis=1
                )
            )
        )
        reach = float(np.max(np.linalg.norm(cam._normalised(cam.undistort_points(x)), axis=1)))
        if reach < 0.5 * corner:
            w.append(
                "the box's points cover only the middle of the frame: the lens distortion is extrapolated toward "
                "the corners; take a photo with the box nearer an edge of the frame"
            )
