"""A triangle mesh (trimesh) of the posed upper body, from the same solids as
the silhouette kernel; exports to GLB for viewing in Blender or a browser.

Each face remembers the solid it came from (``mesh.metadata["face_prim"]``:
capsule index 0..6, 7 torso box, 8 head), so a ray cast of the mesh can be
labelled like the kernel's image (tests use this as an independent oracle).
"""

from __future__ import annotations

import numpy as np
import trimesh

from .body import BodyModel
from .pose import as_pose_array
from .raycast import PRIM_BOX, PRIM_HEAD
from .solids import N_CAPSULES, capsules, static_solids

__all__ = ["body_mesh", "PRIM_BOX", "PRIM_HEAD"]


_SKIN = np.array([150, 180, 230, 255], dtype=np.uint8)  # RGBA
_SHIRT = np.array([25, 25, 28, 255], dtype=np.uint8)


def _capsule_between(a: np.ndarray, b: np.ndarray, r: float, sections: int) -> trimesh.Trimesh:
    length = float(np.linalg.norm(b - a))
    cap = trimesh.creation.capsule(height=max(length, 1e-6), radius=r, count=[sections, sections])
    direction = (b - a) / max(length, 1e-12)
    transform = trimesh.geometry.align_vectors([0.0, 0.0, 1.0], direction)
    transform[:3, 3] = (a + b) / 2
    cap.apply_transform(transform)
    return cap


def body_mesh(body: BodyModel, pose, *, sections: int = 48) -> trimesh.Trimesh:
    """The posed body as one mesh with per-vertex colours (skin, black shirt).

    ``pose`` is a :class:`~armpose_gpu.model.pose.Pose` or a (10,) pose row.
    ``sections`` sets the tessellation of capsules and the head.
    """
    p = as_pose_array(pose)
    if len(p) != 1:
        raise ValueError(f"body_mesh takes one pose, got {len(p)}")
    caps = capsules(body, p)[0]
    solids = static_solids(body)
    parts: list[trimesh.Trimesh] = []
    prims: list[int] = []
    for k in range(N_CAPSULES):
        m = _capsule_between(caps[k, 0:3], caps[k, 4:7], caps[k, 3], sections)
        colors = np.tile(_SKIN, (len(m.vertices), 1))
        if caps[k, 7] > -1.0e5:  # shirt sleeve on the upper arm
            axis = (caps[k, 4:7] - caps[k, 0:3]) / np.linalg.norm(caps[k, 4:7] - caps[k, 0:3])
            along = (m.vertices - caps[k, 0:3]) @ axis
            colors[along < caps[k, 7]] = _SHIRT
        m.visual.vertex_colors = colors
        parts.append(m)
        prims.append(k)
    box = trimesh.creation.box(extents=solids.box_max - solids.box_min)
    box.apply_translation((solids.box_max + solids.box_min) / 2)
    box.visual.vertex_colors = np.tile(_SHIRT, (len(box.vertices), 1))
    parts.append(box)
    prims.append(PRIM_BOX)
    head = trimesh.creation.uv_sphere(radius=1.0, count=[sections, sections])
    head.apply_scale(solids.head_radii)
    head.apply_translation(solids.head_centre)
    head.visual.vertex_colors = np.tile(_SKIN, (len(head.vertices), 1))
    parts.append(head)
    prims.append(PRIM_HEAD)
    face_prim = np.concatenate([np.full(len(m.faces), k) for m, k in zip(parts, prims)])
    mesh = trimesh.util.concatenate(parts)
    mesh.metadata["face_prim"] = face_prim
    return mesh
