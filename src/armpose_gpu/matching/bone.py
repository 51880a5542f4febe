"""The model's bone drawn directly: refinement's fast model image (paper 2.6, beyond the paper).

Thinning the rendered image of an arm (section 2.4) leaves, up to a pixel or
two, the projection of the arm's axis where its skin is seen: from a little
past the sleeve's end, through the elbow and the wrist, to about the centre
of the hand's end cap. Perspective maps segments to segments, so
that skeleton is a polyline of four projected points, and its graded image
(distance to the polyline, the same fall-off as the chain's) can be computed
for any pixel without rendering, dilating or thinning. One dispatch scores
all 32 perturbations of a refinement step this way (score.wgsl
``bones_main``), several times cheaper than render + thin + grade.

Measured against the chain's own templates (120 library poses per arm,
640x480): eq.(2) between the two images is 0.035-0.041 median, 0.13 p90
(identical images score 0, disjoint 1; a good template match scores 0.1-0.2).
Occlusion: a part of the bone behind the torso, the neck, the head or the
other arm is left out (:func:`link_visibility`, 9 samples per link, each
hidden when a ray from the camera centre meets one of those solids in front
of it), so each link keeps its visible stretch as its own segment. What it
still leaves out: an arm hiding a part of itself (a hand in front of its own
upper arm), and a link hidden in its middle only (drawn whole). The template
search, which finds the first estimate, always uses the rendered chain.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from ..camera.camera import Camera
from ..model.body import BodyModel
from ..model.pose import as_pose_array, forward_kinematics
from ..model.raycast import box_t, capsule_t, ellipsoid_t
from ..model.solids import static_solids
from ..reference.bone import EMPTY

__all__ = [
    "bone_segments",
    "link_visibility",
    "link_weights",
    "bone_boxes",
    "START_RADII",
    "END_RADII",
    "SAMPLES_PER_LINK",
]

# where the skeleton of a thinned arm begins and ends, in radii: past the sleeve's end by
# half an upper-arm radius, and 1.25 hand radii short of the finger tips (the hand capsule's
# end cap centre is 1 radius short). Chosen by refining 48 frames of four training clips
# (never the held-out ones) rendered with radii x0.8, x1 and x1.25: 1.0 / 1.25 / 1.5 end
# radii gave summed median wrist errors of 10.7 / 9.3 / 9.2 px, 1.25 the middle of the flat part.
START_RADII = 0.5
END_RADII = 1.25
SAMPLES_PER_LINK = 9  # visibility samples along each link, ends included


def _bone_world(body: BodyModel, j: np.ndarray) -> np.ndarray:
    """(N, 4, 3) world points of the bones from their arms' joints (N, 4, 3): past the
    sleeve's end, elbow, wrist, short of the tips."""
    sh, el, wr, tip = j[:, 0], j[:, 1], j[:, 2], j[:, 3]
    up = (el - sh) / body.upper_arm_length
    start = sh + up * min(body.sleeve_length + START_RADII * body.upper_arm_radius, 0.9 * body.upper_arm_length)
    fore = (tip - wr) / body.hand_length
    end = tip - fore * min(END_RADII * body.hand_radius, 0.9 * body.hand_length)
    return np.stack([start, el, wr, end], axis=1)


def link_weights(body: BodyModel) -> np.ndarray:
    """(3,) world lengths of the bone's links (upper arm's skin, forearm, hand), as :func:`_bone_world` draws them."""
    skin = body.upper_arm_length - min(
        body.sleeve_length + START_RADII * body.upper_arm_radius, 0.9 * body.upper_arm_length
    )
    hand = body.hand_length - min(END_RADII * body.hand_radius, 0.9 * body.hand_length)
    return np.array([skin, body.forearm_length, hand])


def link_visibility(camera: Camera, body: BodyModel, poses, sides) -> np.ndarray:
    """(N, 3, 2) the visible stretch (t0, t1), 0 <= t0 <= t1 <= 1 along each link of the bone
    (upper arm's skin, forearm, hand) of arm ``sides[i]`` in ``poses[i]``; NaN where a link is
    wholly hidden by the torso, the neck, the head or the other arm.

    9 samples per link on its axis; a sample is hidden when the ray from the camera centre
    to it meets one of those solids more than the link's radius in front of it. A link hidden
    in its middle only counts as visible.

    The answers for the last :data:`VISIBILITY_MEMO` (camera, body, pose, arm) are kept: a frame
    asks again for the same poses (the previous frame's pose when it is tracked and refined, the
    result's per-view scores and visible fractions), at about 0.5 ms a call.
    """
    p = as_pose_array(poses)
    n = len(p)
    sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (n,))
    if n == 0:
        return np.zeros((0, 3, 2))
    keys = [(id(camera), id(body), int(s), row.tobytes()) for row, s in zip(p, sides)]
    with _MEMO_LOCK:
        hits = [_MEMO.get(k) for k in keys]
    todo = [i for i, h in enumerate(hits) if h is None or h[0] is not camera or h[1] is not body]
    fresh = _link_visibility(camera, body, p[todo], sides[todo]) if todo else ()
    out = np.empty((n, 3, 2))
    with _MEMO_LOCK:
        for i, v in zip(todo, fresh):
            # the camera and the body are held with the answer, so that their ids stay theirs
            hits[i] = _MEMO[keys[i]] = (camera, body, v.copy())
        for i, (key, h) in enumerate(zip(keys, hits)):
            out[i] = h[2]
            _MEMO.move_to_end(key)
        while len(_MEMO) > VISIBILITY_MEMO:
            _MEMO.popitem(last=False)
    return out


VISIBILITY_MEMO = 64  # poses whose link_visibility is kept
_MEMO: OrderedDict = OrderedDict()
_MEMO_LOCK = threading.Lock()


def _link_visibility(camera: Camera, body: BodyModel, p: np.ndarray, sides: np.ndarray) -> np.ndarray:
    """:func:`link_visibility` computed, of poses ``p`` (N, 10) and arms ``sides`` (N,)."""
    n = len(p)
    joints = forward_kinematics(body, p)  # (N, 2, 4, 3)
    world = _bone_world(body, joints[np.arange(n), sides])
    # (a test in the image first, to skip the rays of bones far from any occluder, measured
    # slower: at the one or two poses per call of a frame the rays take 0.24 ms)
    return _visibility_by_rays(camera, body, world, joints[np.arange(n), 1 - sides])


def _visibility_by_rays(camera: Camera, body: BodyModel, world: np.ndarray, ob: np.ndarray) -> np.ndarray:
    """link_visibility for bones ``world`` (M, 4, 3) with the other arm's joints ``ob`` (M, 4, 3)."""
    n = len(world)
    out = np.zeros((n, 3, 2))
    out[..., 1] = 1.0
    k = _ray_constants(camera, body)
    a, b = world[:, :3], world[:, 1:]  # (M, 3, 3) link ends
    pts = a[:, :, None] + (b - a)[:, :, None] * k.ts[:, None]  # (M, 3, S, 3)
    d = pts.reshape(-1, 3) - k.o
    dist = np.sqrt(np.einsum("ij,ij->i", d, d))
    rd = d / np.maximum(dist, 1e-9)[:, None]
    front = dist - np.tile(k.link_radii, n)
    solids = k.solids
    nearest = np.minimum(
        box_t(k.o, rd, solids.box_min, solids.box_max), ellipsoid_t(k.o, rd, solids.head_centre, solids.head_radii)
    )
    # the neck and the other arm's three capsules in one call: every ray against each, one capsule per ray
    rays = len(rd)
    hand_end = ob[:, 3] - body.hand_radius * ((ob[:, 3] - ob[:, 2]) / body.hand_length)
    ends = np.empty((2, 4, n, 3))
    ends[:, 0] = k.neck[:, None]
    ends[0, 1:] = ob[:, 0:3].transpose(1, 0, 2)
    ends[1, 1], ends[1, 2], ends[1, 3] = ob[:, 1], ob[:, 2], hand_end
    ends = np.repeat(ends.reshape(2, 4 * n, 3), 3 * SAMPLES_PER_LINK, axis=1)  # (2, 4 x rays, 3): by capsule
    hits = capsule_t(k.o, np.tile(rd, (4, 1)), ends[0], ends[1], np.repeat(k.capsule_radii, rays))
    nearest = np.minimum(nearest, hits.reshape(4, rays).min(axis=0))
    seen = (nearest >= front).reshape(n, 3, SAMPLES_PER_LINK)
    if seen.all():
        return out
    ts = k.ts
    first = np.argmax(seen, axis=2)
    last = len(ts) - 1 - np.argmax(seen[:, :, ::-1], axis=2)
    step = ts[1] - ts[0]
    # cut halfway between the last hidden and the first visible sample
    out[..., 0] = np.where(first > 0, ts[first] - step / 2, 0.0)
    out[..., 1] = np.where(last < len(ts) - 1, ts[last] + step / 2, 1.0)
    out[~seen.any(axis=2)] = np.nan
    return out


class _RayConstants:
    """What :func:`_visibility_by_rays` needs of a camera and a body, made once per pair: a frame asks
    for the visibility of one or a few poses many times, where the count of NumPy calls (about 1 us
    each) is the cost."""

    def __init__(self, camera: Camera, body: BodyModel) -> None:
        self.camera, self.body = camera, body  # held, so that their ids stay theirs
        self.o = camera.center
        self.ts = np.linspace(0.0, 1.0, SAMPLES_PER_LINK)
        radii = np.array([body.upper_arm_radius, body.forearm_radius, body.hand_radius])
        self.link_radii = np.repeat(radii, SAMPLES_PER_LINK)  # per sample of one bone
        self.solids = static_solids(body)
        self.neck = np.array([self.solids.neck_a, self.solids.neck_b])  # (2, 3)
        self.capsule_radii = np.concatenate([[self.solids.neck_radius], radii])  # the neck, the other arm's links


def _ray_constants(camera: Camera, body: BodyModel) -> _RayConstants:
    key = (id(camera), id(body))
    k = _RAY_CONSTANTS.get(key)
    if k is None or k.camera is not camera or k.body is not body:
        k = _RayConstants(camera, body)
        with _MEMO_LOCK:
            _RAY_CONSTANTS[key] = k
            while len(_RAY_CONSTANTS) > RAY_CONSTANTS_KEPT:
                _RAY_CONSTANTS.pop(next(iter(_RAY_CONSTANTS)))
    return k


RAY_CONSTANTS_KEPT = 16  # (camera, body) pairs whose constants are kept
_RAY_CONSTANTS: dict = {}


def bone_segments(
    camera: Camera, body: BodyModel, poses, sides, *, occlusion: bool = True, visible: np.ndarray | None = None
) -> np.ndarray:
    """(N, 3, 2, 2) pixels of the bone's links (upper arm's skin, forearm, hand) as segments
    (start, end): their visible stretches (``visible`` (N, 3, 2) as from :func:`link_visibility`,
    computed here when None and ``occlusion``); a wholly hidden link is ``EMPTY``."""
    p = as_pose_array(poses)
    n = len(p)
    sides = np.broadcast_to(np.asarray(sides, dtype=np.int64), (n,))
    world = _bone_world(body, forward_kinematics(body, p)[np.arange(n), sides])
    a, b = world[:, :3], world[:, 1:]
    if visible is None:
        if not occlusion:
            return camera.project(np.stack([a, b], axis=2))
        visible = link_visibility(camera, body, p, sides)
    vis = np.broadcast_to(visible, (n, 3, 2))
    hidden = np.isnan(vis[..., 0])
    t = np.where(hidden[..., None], 0.0, vis)
    px = camera.project(np.stack([a + (b - a) * t[..., :1], a + (b - a) * t[..., 1:]], axis=2))
    px[hidden] = EMPTY
    return px


def bone_boxes(segments: np.ndarray, radius: int, image_size: tuple[int, int]) -> np.ndarray:
    """(N, 4) integer boxes x0, y0, x1, y1 (exclusive) holding each bone's graded image, clipped
    to the image (empty where every link is hidden); ``segments`` (N, k, 2, 2) or points (N, k, 2)."""
    r = float(radius) + 1.0
    w, h = image_size
    pts = np.asarray(segments, dtype=np.float64).reshape(len(segments), -1, 2)
    real = (pts[..., 0] > EMPTY[0] / 2)[..., None]
    lo = np.floor(np.where(real, pts, np.inf).min(axis=1) - r)
    hi = np.ceil(np.where(real, pts, -np.inf).max(axis=1) + r) + 1
    none = ~real[..., 0].any(axis=1)
    lo[none] = 0
    hi[none] = 0
    box = np.concatenate([lo, hi], axis=1)
    box[:, [0, 2]] = np.clip(box[:, [0, 2]], 0, w)
    box[:, [1, 3]] = np.clip(box[:, [1, 3]], 0, h)
    return box.astype(np.int64)
