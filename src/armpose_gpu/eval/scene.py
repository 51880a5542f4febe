"""Synthetic test scenes: the subject in a black short-sleeved shirt with bright
skin and a face, over a static background darker than the skin, with sensor
noise (or in any look of :mod:`.appearance`); with the ground truth (pose, 3D
and 2D joints, visible labels).

The renderer ray-casts the body solids with the NumPy reference (shaded with a
Lambert light), independent of the GPU kernels it is used to test. Tests,
demos and benchmarks use it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from ..camera.camera import Camera
from ..model import quaternion as quat
from ..model.body import BodyModel
from ..model.pose import ELBOW, SHOULDER, as_pose_array, forward_kinematics
from ..model.raycast import PRIM_BOX, PRIM_HEAD, cast_rays
from ..model.solids import N_CAPSULES, Label, capsules, static_solids
from .appearance import Appearance

__all__ = ["SceneRenderer", "SceneFrame", "procedural_motion"]


@dataclass
class SceneFrame:
    """One rendered frame with its ground truth."""

    frame: np.ndarray  # (H, W, 3) uint8 BGR
    pose: np.ndarray  # (10,) pose row
    joints3d: np.ndarray  # (2, 4, 3) world metres: side (left, right) x joint
    joints2d: np.ndarray  # (2, 4, 2) pixels
    labels: np.ndarray  # (H, W) uint8 visible Label per pixel
    index: int = 0
    meta: dict = field(default_factory=dict)


class SceneRenderer:
    """Render the subject in poses over a fixed background.

    Parameters
    ----------
    camera : Camera with ``image_size`` (the frame size)
    body : the rendered subject (may differ from the matcher's model)
    noise_sigma : sensor noise, grey levels (Gaussian, per channel)
    seed : fixes the background texture and the noise
    blobs : per frame, this many random bright false-foreground blobs on the background
    holes : per frame, this many random dark holes punched into the skin
    appearance : shirt, skin, light and scene changes (:mod:`.appearance`); its colours, where
        given, replace ``skin_bgr``, ``shirt_bgr`` and ``light_dir``
    """

    def __init__(
        self,
        camera: Camera,
        body: BodyModel | None = None,
        *,
        noise_sigma: float = 2.0,
        seed: int = 0,
        skin_bgr=(135, 165, 215),
        shirt_bgr=(22, 22, 26),
        light_dir=(-0.3, 0.6, 0.75),
        blobs: int = 0,
        holes: int = 0,
        appearance: Appearance | None = None,
    ) -> None:
        if camera.image_size is None:
            raise ValueError("the scene camera needs image_size=(width, height)")
        self.camera = camera
        self.body = body or BodyModel()
        self.noise_sigma = float(noise_sigma)
        self.rng = np.random.default_rng(seed)
        self.appearance = look = appearance or Appearance()
        self.skin = np.asarray(look.skin_bgr or skin_bgr, dtype=np.float64)
        self.shirt = np.asarray(look.shirt_bgr or shirt_bgr, dtype=np.float64)
        light = np.asarray(look.light_dir or light_dir, dtype=np.float64)
        self.light = light / np.linalg.norm(light)
        self.blobs = int(blobs)
        self.holes = int(holes)
        self._clean_background = look.lit_background(self._make_background(seed))
        self.background = self._noisy(self._clean_background)

    # -- background --------------------------------------------------------------
    def _make_background(self, seed: int) -> np.ndarray:
        """A smooth, darker-than-skin texture with a few flat shapes (a wall with furniture)."""
        w, h = self.camera.image_size
        rng = np.random.default_rng(seed + 1000)
        low = rng.uniform(35, 85, size=(6, 8, 3))
        bg = cv2.resize(low, (w, h), interpolation=cv2.INTER_CUBIC)
        for _ in range(5):
            x0, y0 = int(rng.uniform(0, w)), int(rng.uniform(0, h))
            x1, y1 = x0 + int(rng.uniform(30, w / 3)), y0 + int(rng.uniform(30, h / 3))
            cv2.rectangle(bg, (x0, y0), (x1, y1), rng.uniform(25, 95, 3).tolist(), -1)
        bg += cv2.GaussianBlur(rng.normal(0, 4, (h, w, 3)), (0, 0), 1.5)
        return np.clip(bg, 0, 105)

    def _noisy(self, img: np.ndarray) -> np.ndarray:
        if self.noise_sigma > 0:
            img = img + self.rng.normal(0, self.noise_sigma, img.shape)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    # -- subject -----------------------------------------------------------------
    def _bbox(self, caps: np.ndarray) -> tuple[int, int, int, int]:
        """Pixel window (x0, y0, x1, y1) that holds the whole body."""
        solids = static_solids(self.body)
        pts = [caps[:, 0:3], caps[:, 4:7]]
        radii = [caps[:, 3], caps[:, 3]]
        corners = np.array(np.meshgrid(*zip(solids.box_min, solids.box_max))).reshape(3, -1).T
        head = solids.head_centre + np.array(np.meshgrid(*[[-r, r] for r in solids.head_radii])).reshape(3, -1).T
        pts += [corners, head]
        radii += [np.zeros(len(corners)), np.zeros(len(head))]
        pts = np.concatenate(pts)
        radii = np.concatenate(radii)
        px = self.camera.project(pts)
        r_px = self.camera.sphere_radius_px(pts, radii) + 1.5
        w, h = self.camera.image_size
        x0 = int(np.clip(np.floor((px[:, 0] - r_px).min()), 0, w))
        x1 = int(np.clip(np.ceil((px[:, 0] + r_px).max()) + 1, 0, w))
        y0 = int(np.clip(np.floor((px[:, 1] - r_px).min()), 0, h))
        y1 = int(np.clip(np.ceil((px[:, 1] + r_px).max()) + 1, 0, h))
        return x0, y0, x1, y1

    def render(self, pose, *, index: int = 0) -> SceneFrame:
        """One frame of the subject in ``pose`` (a Pose or (10,) row)."""
        p = as_pose_array(pose)
        if len(p) != 1:
            raise ValueError(f"render takes one pose, got {len(p)}; use render_sequence for many")
        caps = capsules(self.body, p)[0]
        w, h = self.camera.image_size
        labels = np.zeros((h, w), dtype=np.uint8)
        look = self.appearance
        img = look.frame_background(self._clean_background, self.rng)
        x0, y0, x1, y1 = self._bbox(caps)
        if x1 > x0 and y1 > y0:
            ro = self.camera.center
            rd = self.camera.pixel_rays(x1 - x0, y1 - y0, x0, y0).reshape(-1, 3)
            t, lab, prim = cast_rays(ro, rd, caps, static_solids(self.body))
            hit = prim >= 0
            hitp = ro + np.where(hit, t, 0)[:, None] * rd
            normals = self._normals(hitp, prim, caps)
            shade = 0.62 + 0.38 * np.clip(normals @ self.light, 0, 1)
            shirt = look.shirt_colour(self.shirt, hitp[:, 1])
            albedo = np.where((lab == Label.SHIRT)[:, None], shirt, self.skin)
            color = albedo * shade[:, None] * np.asarray(look.light_bgr, float)
            win = img[y0:y1, x0:x1].reshape(-1, 3)
            win[hit] = color[hit]
            img[y0:y1, x0:x1] = win.reshape(y1 - y0, x1 - x0, 3)
            labels[y0:y1, x0:x1] = lab.reshape(y1 - y0, x1 - x0)
        self._clutter(img, labels)
        img = look.exposed(img)
        joints3d = forward_kinematics(self.body, p)[0]
        return SceneFrame(
            frame=self._noisy(img),
            pose=p[0],
            joints3d=joints3d,
            joints2d=self.camera.project(joints3d),
            labels=labels,
            index=index,
        )

    def _clutter(self, img: np.ndarray, labels: np.ndarray) -> None:
        """False-foreground blobs (bright, 1-5 px) off the body and dark holes (1-3 px) in the skin."""
        h, w = labels.shape
        for _ in range(self.blobs):
            x, y = int(self.rng.integers(0, w)), int(self.rng.integers(0, h))
            if labels[y, x] == Label.BACKGROUND:
                cv2.circle(img, (x, y), int(self.rng.integers(1, 6)), self.skin.tolist(), -1)
        skin = np.flatnonzero((labels == Label.LEFT) | (labels == Label.RIGHT) | (labels == Label.FACE))
        for _ in range(self.holes if len(skin) else 0):
            k = skin[int(self.rng.integers(0, len(skin)))]
            cv2.circle(img, (int(k % w), int(k // w)), int(self.rng.integers(1, 4)), self.shirt.tolist(), -1)

    def render_sequence(self, poses):
        """Yield a :class:`SceneFrame` per pose of an (N, 10) pose array."""
        for i, row in enumerate(as_pose_array(poses)):
            yield self.render(row, index=i)

    def _normals(self, hitp: np.ndarray, prim: np.ndarray, caps: np.ndarray) -> np.ndarray:
        n = np.zeros_like(hitp)
        for k in range(N_CAPSULES):
            on = prim == k
            if not np.any(on):
                continue
            a, b = caps[k, 0:3], caps[k, 4:7]
            ba = b - a
            s = np.clip(((hitp[on] - a) @ ba) / (ba @ ba), 0, 1)
            n[on] = hitp[on] - (a + s[:, None] * ba)
        solids = static_solids(self.body)
        on = prim == PRIM_HEAD
        n[on] = (hitp[on] - solids.head_centre) / solids.head_radii**2
        on = prim == PRIM_BOX
        if np.any(on):
            c = (solids.box_max + solids.box_min) / 2
            half = (solids.box_max - solids.box_min) / 2
            rel = (hitp[on] - c) / half
            axis = np.argmax(np.abs(rel), axis=1)
            nb = np.zeros((on.sum(), 3))
            nb[np.arange(len(axis)), axis] = np.sign(rel[np.arange(len(axis)), axis])
            n[on] = nb
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return n / np.where(norm > 0, norm, 1)


def procedural_motion(n_frames: int, *, seed: int = 0, fps: float = 30.0) -> np.ndarray:
    """A smooth made-up arm motion (N, 10): swings, raises and elbow bends.

    For demos before real motion capture is loaded; tests of accuracy use the
    mocap clips instead.
    """
    if n_frames <= 0:
        raise ValueError("n_frames must be positive")
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames) / fps
    out = np.empty((n_frames, 10))
    for s, sign in enumerate((1.0, -1.0)):
        f = rng.uniform(0.15, 0.45, 4)
        ph = rng.uniform(0, 2 * np.pi, 4)
        abduct = np.radians(60) + np.radians(55) * np.sin(2 * np.pi * f[0] * t + ph[0])  # sideways raise
        flexion = np.radians(30) + np.radians(40) * np.sin(2 * np.pi * f[1] * t + ph[1])  # forward raise
        twist = np.radians(25) * np.sin(2 * np.pi * f[2] * t + ph[2])
        elbow = np.radians(55) + np.radians(50) * np.sin(2 * np.pi * f[3] * t + ph[3])
        q_twist = quat.from_axis_angle(np.array([0.0, -1.0, 0.0]), twist)
        q_abd = quat.from_axis_angle(np.array([0.0, 0.0, sign]), abduct)
        q_flex = quat.from_axis_angle(np.array([-1.0, 0.0, 0.0]), flexion)
        q = quat.multiply(q_flex, quat.multiply(q_abd, q_twist))
        out[:, SHOULDER[s]] = quat.canonical(q)
        out[:, ELBOW[s]] = np.clip(elbow, 0, np.radians(150))
    return out
