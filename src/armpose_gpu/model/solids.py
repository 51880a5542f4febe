"""The posed body as ray-castable solids: one source of geometry for the
silhouette kernel, its NumPy reference, the scene renderer and the trimesh mesh.

Per pose there are seven capsules (segment a-b with radius r), in this order:

==  =================  ==========================================
0   neck               skin of the face region (``Label.FACE``)
1   left upper arm     shirt up to ``sleeve_length``, then skin
2   left forearm       skin (``Label.LEFT``)
3   left hand          skin (``Label.LEFT``)
4   right upper arm    shirt up to ``sleeve_length``, then skin
5   right forearm      skin (``Label.RIGHT``)
6   right hand         skin (``Label.RIGHT``)
==  =================  ==========================================

and two pose-independent solids: the torso box (shirt) and the head
ellipsoid (face). A capsule row is ``[ax, ay, az, r, bx, by, bz, sleeve]``:
a hit whose distance from ``a`` along the axis is below ``sleeve`` is shirt,
else the capsule's skin label (``sleeve = NO_SLEEVE`` for no shirt).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from .body import BodyModel
from .pose import as_pose_array, forward_kinematics

__all__ = ["Label", "StaticSolids", "CAPSULE_LABELS", "N_CAPSULES", "NO_SLEEVE", "capsules", "static_solids"]


class Label(IntEnum):
    """Per-pixel labels of a rendered model image."""

    BACKGROUND = 0
    LEFT = 1  # skin of the subject's left arm
    RIGHT = 2  # skin of the subject's right arm
    FACE = 3  # head and neck skin
    SHIRT = 4  # torso and sleeves (black shirt)


N_CAPSULES = 7
NO_SLEEVE = -1.0e6
CAPSULE_LABELS = np.array(
    [Label.FACE, Label.LEFT, Label.LEFT, Label.LEFT, Label.RIGHT, Label.RIGHT, Label.RIGHT], dtype=np.uint32
)


@dataclass(frozen=True)
class StaticSolids:
    """The solids that do not move with the arms (world metres)."""

    box_min: np.ndarray  # (3,) torso box
    box_max: np.ndarray  # (3,)
    head_centre: np.ndarray  # (3,) ellipsoid
    head_radii: np.ndarray  # (3,) semi-axes
    neck_a: np.ndarray  # (3,) the neck capsule's ends (capsule 0 of every pose)
    neck_b: np.ndarray  # (3,)
    neck_radius: float


def static_solids(body: BodyModel) -> StaticSolids:
    hw, hd = body.torso_width / 2, body.torso_depth / 2
    return StaticSolids(
        box_min=np.array([-hw, -body.torso_bottom, -hd]),
        box_max=np.array([hw, body.shoulder_height + body.torso_top, hd]),
        head_centre=np.array(body.head_centre),
        head_radii=np.array([body.head_width, body.head_height, body.head_depth]) / 2,
        neck_a=np.array(body.neck_base) - np.array([0.0, body.neck_radius, 0.0]),
        neck_b=np.array(body.neck_base) + np.array([0.0, body.neck_length, 0.0]),
        neck_radius=body.neck_radius,
    )


def capsules(body: BodyModel, poses) -> np.ndarray:
    """Capsule rows ``(N, 7, 8)`` float64 of posed bodies (see module docstring)."""
    p = as_pose_array(poses)
    n = len(p)
    joints = forward_kinematics(body, p)  # (N, 2, 4, 3)
    out = np.empty((n, N_CAPSULES, 8))
    st = static_solids(body)
    out[:, 0] = np.concatenate([st.neck_a, [st.neck_radius], st.neck_b, [NO_SLEEVE]])
    for s in range(2):
        sh, el, wr, tip = (joints[:, s, j] for j in range(4))
        fore_dir = (tip - wr) / body.hand_length
        hand_end = tip - body.hand_radius * fore_dir
        base = 1 + 3 * s
        out[:, base] = _rows(sh, body.upper_arm_radius, el, body.sleeve_length)
        out[:, base + 1] = _rows(el, body.forearm_radius, wr, NO_SLEEVE)
        out[:, base + 2] = _rows(wr, body.hand_radius, hand_end, NO_SLEEVE)
    return out


def _rows(a: np.ndarray, r: float, b: np.ndarray, sleeve: float) -> np.ndarray:
    n = len(a)
    return np.concatenate([a, np.full((n, 1), r), b, np.full((n, 1), sleeve)], axis=1)
