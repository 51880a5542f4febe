"""An independent renderer for accuracy checks: a triangle-mesh body rasterised with OpenCV.

The package's own scene (armpose_gpu.eval.scene) ray-casts the same capsules the
model is made of, so it flatters the matcher. This one shares nothing with
the model but the skeleton (link lengths, shoulder positions): the arms are
tapered tubes with rounded joints, the hand a flat ellipsoid, the torso an
elliptic cylinder with round shirt-covered shoulders, the head an ellipsoid
with dark hair; a different light, skin tone, sleeve length and background;
triangles are painted far to near with anti-aliased edges (no ray casting).

    from mesh_scene import MeshScene
    scene = MeshScene(camera, body)      # body: link lengths; the shape is this module's own
    fr = scene.render(pose)              # .frame (H, W, 3) uint8 BGR, .labels, .pose
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
import trimesh

from armpose_gpu.camera.camera import Camera
from armpose_gpu.eval.appearance import Appearance
from armpose_gpu.model.body import BodyModel
from armpose_gpu.model.pose import as_pose_array, forward_kinematics
from armpose_gpu.model.solids import Label

SKIN, SHIRT, HAIR = 1, 2, 3


@dataclass(frozen=True)
class MeshShape:
    """The rendered subject's shape (metres); deliberately not the model's solids."""

    shoulder_radius: float = 0.062  # round shoulder, shirt
    sleeve_length: float = 0.12  # the model's default is 0.10
    sleeve_radius: float = 0.054
    upper_arm_radii: tuple = (0.048, 0.038)  # at the shoulder, at the elbow
    forearm_radii: tuple = (0.042, 0.027)  # at the elbow, at the wrist
    hand_size: tuple = (0.045, 0.016, 0.095)  # half width, half thickness, half length (ellipsoid)
    torso_size: tuple = (0.165, 0.11)  # half width, half depth (elliptic cylinder)
    neck_radius: float = 0.05
    head_size: tuple = (0.085, 0.12, 0.105)  # half width, height, depth

    def scaled(self, f: float) -> MeshShape:
        """Every radius and the torso and head scaled by ``f`` (the lengths kept)."""
        return MeshShape(
            self.shoulder_radius * f,
            self.sleeve_length,
            self.sleeve_radius * f,
            tuple(r * f for r in self.upper_arm_radii),
            tuple(r * f for r in self.forearm_radii),
            (self.hand_size[0] * f, self.hand_size[1] * f, self.hand_size[2]),
            tuple(r * f for r in self.torso_size),
            self.neck_radius * f,
            tuple(r * f for r in self.head_size),
        )


@dataclass
class MeshFrame:
    frame: np.ndarray
    pose: np.ndarray
    labels: np.ndarray


def _frame(axis: np.ndarray) -> np.ndarray:
    """Two unit vectors perpendicular to ``axis`` (3,) and to each other, (2, 3)."""
    a = axis / np.linalg.norm(axis)
    h = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(a, h)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(a, u)])


def _tube(a, b, r0, r1, sections=20):
    """An open truncated cone from a (radius r0) to b (radius r1): vertices, faces."""
    uv = _frame(b - a)
    ang = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    ring = np.cos(ang)[:, None] * uv[0] + np.sin(ang)[:, None] * uv[1]
    v = np.concatenate([a + r0 * ring, b + r1 * ring])
    i = np.arange(sections)
    j = (i + 1) % sections
    f = np.concatenate([np.stack([i, j, sections + j], 1), np.stack([i, sections + j, sections + i], 1)])
    return v, f


def _ellipsoid(centre, axes, radii, count=(14, 14)):
    """An ellipsoid with semi-axes ``radii`` along the rows of ``axes`` (3, 3)."""
    s = trimesh.creation.uv_sphere(radius=1.0, count=list(count))
    v = (s.vertices * np.asarray(radii)) @ np.asarray(axes) + centre
    return v, s.faces


class MeshScene:
    """Renders poses of a mesh body over a textured background (see the module docstring)."""

    def __init__(
        self,
        camera: Camera,
        body: BodyModel | None = None,
        shape: MeshShape | None = None,
        *,
        noise_sigma: float = 3.0,
        seed: int = 0,
        skin_bgr=(105, 140, 190),
        shirt_bgr=(28, 26, 24),
        hair_bgr=(20, 24, 30),
        light_dir=(0.4, 0.7, 0.6),
        ambient: float = 0.45,
        appearance: Appearance | None = None,
    ) -> None:
        self.camera = camera
        self.body = body or BodyModel()
        self.shape = shape or MeshShape()
        self.noise_sigma = noise_sigma
        self.rng = np.random.default_rng(seed)
        self.appearance = look = appearance or Appearance()
        self.colours = {
            SKIN: np.array(look.skin_bgr or skin_bgr, float),
            SHIRT: np.array(look.shirt_bgr or shirt_bgr, float),
            HAIR: np.array(hair_bgr, float),
        }
        light = np.asarray(look.light_dir or light_dir, float)
        self.light = light / np.linalg.norm(light)
        self.ambient = ambient
        w, h = camera.image_size
        rng = np.random.default_rng(seed + 7)
        yy, xx = np.mgrid[0:h, 0:w]
        base = 60 + 25 * np.sin(xx / 97.0 + 1.3)[..., None] * np.array([1.0, 0.8, 0.6]) + 15 * (yy / h)[..., None]
        for _ in range(6):
            x0, y0 = int(rng.uniform(0, w)), int(rng.uniform(0, h))
            cv2.ellipse(
                base,
                (x0, y0),
                (int(rng.uniform(20, 120)), int(rng.uniform(20, 90))),
                float(rng.uniform(0, 180)),
                0,
                360,
                rng.uniform(30, 100, 3).tolist(),
                -1,
            )
        self._background = look.lit_background(np.clip(base, 0, 110))
        self.background = self._noisy(self._background)

    def _noisy(self, img):
        img = img + self.rng.normal(0, self.noise_sigma, img.shape) if self.noise_sigma > 0 else img
        return np.clip(np.rint(img), 0, 255).astype(np.uint8)

    def _parts(self, pose: np.ndarray):
        """(vertices, faces, material, label) of every part of the posed body."""
        b, sh = self.body, self.shape
        j = forward_kinematics(b, pose[None])[0]
        parts = []
        y_top = b.shoulder_height + b.torso_top
        # one tube, or a stack of rings where the shirt has stripes (a triangle takes one colour)
        rings = np.linspace(-b.torso_bottom, y_top, 25 if self.appearance.stripe_bgr is not None else 2)
        for ya, yb in zip(rings[:-1], rings[1:]):
            tv, tf = _tube(np.array([0, ya, 0.0]), np.array([0, yb, 0.0]), 1.0, 1.0, 32)
            tv[:, 0] *= sh.torso_size[0]
            tv[:, 2] *= sh.torso_size[1]
            parts.append((tv, tf, SHIRT, Label.SHIRT))
        cap, capf = _ellipsoid(
            np.array([0, y_top, 0.0]), np.eye(3), (sh.torso_size[0], 0.03, sh.torso_size[1]), (16, 24)
        )
        parts.append((cap, capf, SHIRT, Label.SHIRT))
        neck = b.neck_base
        nv, nf = _tube(
            np.array(neck) - [0, 0.02, 0], np.array(neck) + [0, b.neck_length + 0.03, 0], sh.neck_radius, sh.neck_radius
        )
        parts.append((nv, nf, SKIN, Label.FACE))
        hc = np.array(b.head_centre)
        parts.append((*_ellipsoid(hc, np.eye(3), sh.head_size, (20, 20)), SKIN, Label.FACE))
        hair = hc + np.array([0, 0.035, -0.02])
        parts.append(
            (
                *_ellipsoid(
                    hair, np.eye(3), (sh.head_size[0] * 1.05, sh.head_size[1] * 0.8, sh.head_size[2] * 1.02), (20, 20)
                ),
                HAIR,
                Label.FACE,
            )
        )
        for s, lab in ((0, Label.LEFT), (1, Label.RIGHT)):
            S, E, W, T = j[s]
            up = (E - S) / np.linalg.norm(E - S)
            fore = (W - E) / np.linalg.norm(W - E)
            parts.append((*_ellipsoid(S, np.eye(3), (sh.shoulder_radius,) * 3), SHIRT, Label.SHIRT))
            cut = S + sh.sleeve_length * up
            r_cut = np.interp(sh.sleeve_length, [0, b.upper_arm_length], sh.upper_arm_radii)
            parts.append((*_tube(S, cut, sh.sleeve_radius, sh.sleeve_radius), SHIRT, Label.SHIRT))
            # the sleeve's end: a shirt ring covering the arm's cut
            ring_v, ring_f = _tube(cut, cut + 1e-3 * up, sh.sleeve_radius, r_cut * 0.5)
            parts.append((ring_v, ring_f, SHIRT, Label.SHIRT))
            parts.append((*_tube(cut - 0.01 * up, E, r_cut, sh.upper_arm_radii[1]), SKIN, lab))
            parts.append((*_ellipsoid(E, np.eye(3), (sh.upper_arm_radii[1],) * 3, (12, 12)), SKIN, lab))
            parts.append((*_tube(E, W, sh.forearm_radii[0], sh.forearm_radii[1]), SKIN, lab))
            parts.append((*_ellipsoid(W, np.eye(3), (sh.forearm_radii[1],) * 3, (10, 10)), SKIN, lab))
            # the hand: a flat ellipsoid along the forearm, its palm facing the flexion axis
            side_ax = np.cross(up, fore)
            if np.linalg.norm(side_ax) < 1e-6:
                side_ax = _frame(fore)[0]
            side_ax /= np.linalg.norm(side_ax)
            thick_ax = np.cross(fore, side_ax)
            hl = sh.hand_size[2]
            centre = W + fore * (b.hand_length - hl)
            parts.append((*_ellipsoid(centre, np.stack([side_ax, thick_ax, fore]), sh.hand_size, (12, 16)), SKIN, lab))
        return parts

    def render(self, pose) -> MeshFrame:
        p = as_pose_array(pose)[0]
        w, h = self.camera.image_size
        look = self.appearance
        img = look.frame_background(self._background, self.rng)
        labels = np.zeros((h, w), np.uint8)
        tris, depth, col, lab = [], [], [], []
        eye = self.camera.center
        for v, f, mat, lb in self._parts(p):
            tri = v[f]  # (F, 3, 3)
            n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
            c = tri.mean(1)
            # both orientations: some generated faces wind inwards; shade by the side facing the eye
            toward = np.sign(np.sum(n * (eye - c), axis=1))
            n *= toward[:, None]
            shade = self.ambient + (1 - self.ambient) * np.clip(n @ self.light, 0, 1)
            tris.append(tri)
            depth.append(self.camera.depth(c))
            albedo = look.shirt_colour(self.colours[SHIRT], c[:, 1]) if mat == SHIRT else self.colours[mat][None]
            col.append(albedo * shade[:, None] * np.asarray(look.light_bgr, float))
            lab.append(np.full(len(f), int(lb)))
        tris = np.concatenate(tris)
        depth = np.concatenate(depth)
        col = np.concatenate(col)
        lab = np.concatenate(lab)
        px = self.camera.project(tris.reshape(-1, 3)).reshape(-1, 3, 2)
        fixed = np.rint(px * 16).astype(np.int32)
        for k in np.argsort(-depth):
            cv2.fillConvexPoly(img, fixed[k], col[k].tolist(), lineType=cv2.LINE_AA, shift=4)
            cv2.fillConvexPoly(labels, fixed[k], int(lab[k]), lineType=cv2.LINE_8, shift=4)
        return MeshFrame(self._noisy(look.exposed(img)), p, labels)
