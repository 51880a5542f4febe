"""The body's widths, measured from the fit's frames: limb radii and head size.

The bone score (eq.(2) of thinned skeletons) hardly depends on how thick an
arm is, so the radii are measured directly. For each link of a fitted arm
(the upper arm's skin below the sleeve, the forearm, the hand), at 7 points
along its middle, the arm region's distance transform (OpenCV) gives the
half-width in pixels (the largest within a pixel of the projected axis, less
half a pixel for the pixel centres); the camera turns it into metres at that
point's depth (pixels per metre across the link, perpendicular to the ray).
The head's width is the face region's width (its 90th-percentile row), in
metres at the head's centre; its height and depth keep their ratio to it.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..matching.bone import _bone_world, link_visibility
from ..model.body import BodyModel
from ..model.pose import ELBOW, forward_kinematics
from ..segmentation.config import Status
from ..segmentation.split import segment_distance

__all__ = ["Shape", "measure_shape", "reach_from_lines", "upper_arm_from_bends", "RADII", "HEAD_RANGE"]

RADII = ("upper_arm_radius", "forearm_radius", "hand_radius")  # the bone's links, in order
HEAD_RANGE = (0.8, 1.25)  # the head's measured size, as a factor of the initial body's
SAMPLES = np.linspace(0.2, 0.8, 7)


@dataclass
class Shape:
    values: dict  # field name -> metres
    uncertainty: dict  # field name -> a standard error (metres), NaN where unknown
    samples: dict  # field name -> how many frames measured it


def _across(camera, point: np.ndarray, axis: np.ndarray, eps: float = 0.01) -> float:
    """Pixels per metre at world ``point`` across the direction ``axis`` (perpendicular to the ray)."""
    ray = point - camera.center
    n = np.cross(axis, ray)
    norm = np.linalg.norm(n)
    if norm < 1e-9:
        return float("nan")
    n /= norm
    px = camera.project(np.stack([point, point + eps * n]))
    return float(np.linalg.norm(px[1] - px[0]) / eps)


def _distance(region) -> np.ndarray:
    """The region's distance transform (pixels to the nearest non-region pixel), its crop padded by one."""
    m = np.pad(region.mask.astype(np.uint8), 1)
    return cv2.distanceTransform(m, cv2.DIST_L2, 5)[1:-1, 1:-1]


def _robust_se(values: list) -> float:
    v = np.asarray(values, dtype=np.float64)
    if len(v) < 3:
        return float("nan")
    return float(max(1.4826 * np.median(np.abs(v - np.median(v))) / np.sqrt(len(v)), 1e-4))


def measure_shape(fs, body: BodyModel, poses: np.ndarray) -> Shape:
    """Radii and head size measured in the fit's frames ``fs`` (a FrameSet) at ``poses`` (K, 10)."""
    per_frame = {name: [] for name in (*RADII, "head_width")}
    joints = forward_kinematics(body, poses)  # (K, 2, 4, 3)
    for k, frame in enumerate(fs.frames):
        for v, camera in enumerate(fs.cameras):
            for s in (0, 1):
                if not fs.sees[k, v, s]:
                    continue
                region = frame.arms[v][s].region
                if region is None:
                    continue
                dist = _distance(region)
                world = _bone_world(body, joints[k : k + 1, s])[0]  # (4, 3): the bone's ends
                vis = link_visibility(camera, body, poses[k : k + 1], [s])[0]  # (3, 2)
                for link, name in enumerate(RADII):
                    got = _link_width(camera, region, dist, world[link], world[link + 1], vis[link])
                    if got is not None:
                        per_frame[name].append(got)
            arms = frame.arms[v]
            face = frame.faces[v]
            if face is not None and all(a.status != Status.MERGED for a in arms):
                width = _face_width(camera, body, face)
                if width is not None:
                    per_frame["head_width"].append(width)
    values, unc, counts = {}, {}, {}
    for name, got in per_frame.items():
        counts[name] = len(got)
        if len(got) < 2:
            continue
        values[name] = float(np.median(got))
        unc[name] = _robust_se(got)
    if "head_width" in values:
        f = float(np.clip(values["head_width"] / body.head_width, *HEAD_RANGE))
        values["head_width"] = body.head_width * f
        values["head_height"] = body.head_height * f
        values["head_depth"] = body.head_depth * f
        unc["head_height"] = unc["head_width"] * body.head_height / body.head_width
        unc["head_depth"] = unc["head_width"] * body.head_depth / body.head_width
        counts["head_height"] = counts["head_depth"] = counts["head_width"]
    # a limb thinner than a centimetre or thicker than 9 is a measurement gone wrong
    for name in RADII:
        if name in values:
            values[name] = float(np.clip(values[name], 0.01, 0.09))
    if "hand_radius" in values:
        values["hand_radius"] = min(values["hand_radius"], 0.8 * body.hand_length)
    return Shape(values, unc, counts)


def _link_width(camera, region, dist, a: np.ndarray, b: np.ndarray, visible) -> float | None:
    """The median radius (metres) of one link (world ends ``a``, ``b``) in its region, or None."""
    if np.isnan(visible[0]):
        return None
    ts = SAMPLES[(SAMPLES >= visible[0]) & (SAMPLES <= visible[1])]
    if len(ts) < 3:
        return None
    axis = b - a
    pts = a + ts[:, None] * axis
    px = camera.project(pts)
    x0, y0, x1, y1 = region.bbox
    h, w = dist.shape
    radii = []
    for p, px_ in zip(pts, px):
        ix, iy = int(round(px_[0])) - x0, int(round(px_[1])) - y0
        if not (1 <= ix < w - 1 and 1 <= iy < h - 1):
            continue
        d = float(dist[iy - 1 : iy + 2, ix - 1 : ix + 2].max())
        if d < 1.0:
            continue  # the axis is not on the region here
        scale = _across(camera, p, axis)
        if not np.isfinite(scale) or scale <= 0:
            continue
        radii.append((d - 0.5) / scale)
    length_px = np.linalg.norm(px[-1] - px[0]) / max(ts[-1] - ts[0], 1e-9)
    if len(radii) < 3 or length_px < 3 * np.median(radii) * _across(camera, (a + b) / 2, axis):
        return None  # too few points, or the link seen nearly end-on (its width is its cap's)
    return float(np.median(radii))


def _face_width(camera, body: BodyModel, face) -> float | None:
    """The head's width (metres) from the face region: its 90th-percentile row, at the head centre."""
    m = face.mask
    rows = m.any(axis=1)
    if rows.sum() < 5:
        return None
    xs = np.arange(m.shape[1])
    widths = []
    for row in m[rows]:
        on = xs[row]
        widths.append(on[-1] - on[0] + 1)
    width_px = float(np.percentile(widths, 90))
    centre = np.asarray(body.head_centre, dtype=np.float64)
    scale = _across(camera, centre, np.array([0.0, 1.0, 0.0]))
    if not np.isfinite(scale) or scale <= 0:
        return None
    return width_px / scale


# -- the wrist: where the arm's width steps from the forearm's to the hand's ---------------------------
# the wrist's place along forearm + hand, as a fraction of both, searched: people's forearms are 0.55-0.6 of
# the two (the adult default 0.58); a step at either end of the range is the range's, not a wrist
WRIST_RANGE = (0.45, 0.72)
MIN_STEP_GAIN = 0.04  # the two-level profile must explain this much more of the widths than one level
MIN_STEP = 0.04  # ... its levels must differ by this fraction of their mean (a body with no step: 1-2 %)
MAX_STEP_SE = 0.03  # ... and the profiles' own steps must agree on its place (no step: 0.04; a step: 0.004-0.02)


def wrist_fraction(fs, body: BodyModel, poses: np.ndarray) -> tuple[float | None, float, int]:
    """Where the wrist lies along the forearm and hand: the fraction of ``forearm + hand`` length from
    the elbow at which the arm regions' half-widths step from one level (the forearm) to another (the
    hand), pooled over the frames. Returns (fraction, its standard error, profiles used), or
    (None, NaN, profiles) where the widths show no step (a hand as thick as its forearm).

    The drawn bone cannot tell: the model's hand continues its forearm, so only the hand's end shows
    in the skeleton; the width does (a wrist is narrower than a forearm and a hand)."""
    joints = forward_kinematics(body, poses)
    profiles = []
    for k in range(len(fs.frames)):
        for v, camera in enumerate(fs.cameras):
            for s in (0, 1):
                if not fs.sees[k, v, s] or fs.frames[k].arms[v][s].region is None:
                    continue
                region = fs.frames[k].arms[v][s].region
                vis = link_visibility(camera, body, poses[k : k + 1], [s])[0]
                if np.isnan(vis[1:]).any() or vis[1, 0] > 0.05 or vis[2, 1] < 0.95:
                    continue
                # up to where the hand's round end begins to narrow the region
                end = 1.0 - 1.5 * body.hand_radius / (body.forearm_length + body.hand_length)
                prof = _profile(camera, region, _distance(region), joints[k, s, 1], joints[k, s, 3], end)
                if prof is not None:
                    profiles.append(prof)
    if len(profiles) < 3:
        return None, float("nan"), len(profiles)
    grid = np.linspace(*WRIST_RANGE, 36)
    sse = np.zeros(len(grid))
    single = 0.0
    for t, r in profiles:
        single += np.sum((r - r.mean()) ** 2)
        for g, w in enumerate(grid):
            a, b = r[t < w], r[t >= w]
            if len(a) < 3 or len(b) < 3:
                sse[g] += np.sum((r - r.mean()) ** 2)
                continue
            sse[g] += np.sum((a - a.mean()) ** 2) + np.sum((b - b.mean()) ** 2)
    best = int(np.argmin(sse))
    gain = 1.0 - sse[best] / max(single, 1e-12)
    if gain < MIN_STEP_GAIN or best in (0, len(grid) - 1):  # no step, or one the range cut short
        return None, float("nan"), len(profiles)
    # the step lies where the width crosses halfway between its levels; for round links meeting at
    # the wrist (the model's capsules) that is past the wrist by the thicker link's cap, where its
    # half-width falls to the middle: sqrt(r_big^2 - ((r_fore + r_hand) / 2)^2). The direction of the
    # step is not asked to agree: a flat hand is wider than its wrist face-on and narrower edge-on
    before = np.concatenate([r[t < grid[best]] for t, r in profiles])
    after = np.concatenate([r[t >= grid[best]] for t, r in profiles])
    r_fore, r_hand = float(np.median(before)), float(np.median(after))
    mid = (r_fore + r_hand) / 2
    if abs(r_fore - r_hand) < MIN_STEP * mid:
        return None, float("nan"), len(profiles)  # a hand as thick as its forearm: no wrist to see
    cap = np.sqrt(max(max(r_fore, r_hand) ** 2 - mid**2, 0.0)) * np.sign(r_fore - r_hand)
    length = body.forearm_length + body.hand_length
    # each profile's own step: where they scatter, the pooled step is a trend of the widths, not a wrist
    own = []
    for t, r in profiles:
        errs = [
            np.sum((r[t < w] - r[t < w].mean()) ** 2) + np.sum((r[t >= w] - r[t >= w].mean()) ** 2)
            if (t < w).sum() >= 3 and (t >= w).sum() >= 3
            else np.inf
            for w in grid
        ]
        own.append(grid[int(np.argmin(errs))])
    se = _robust_se(own)
    if not se <= MAX_STEP_SE:
        return None, float("nan"), len(profiles)
    return float(grid[best] - cap / length), se, len(profiles)


def _profile(camera, region, dist, elbow: np.ndarray, tip: np.ndarray, end: float):
    """(t, half-width metres) along the arm from the elbow (t = 0) to the hand's end (t = 1), one sample a
    pixel, from 0.3 to ``end`` of the way; None where the arm is seen end-on or leaves its region."""
    axis = tip - elbow
    px = camera.project(np.stack([elbow, tip]))
    n = int(np.linalg.norm(px[1] - px[0]))
    if n < 40:
        return None
    ts = np.linspace(0.3, end, int((end - 0.3) * n))
    pts = elbow + ts[:, None] * axis
    pix = camera.project(pts)
    x0, y0, _, _ = region.bbox
    h, w = dist.shape
    ix = np.rint(pix[:, 0]).astype(int) - x0
    iy = np.rint(pix[:, 1]).astype(int) - y0
    inside = (ix >= 1) & (ix < w - 1) & (iy >= 1) & (iy < h - 1)
    if inside.mean() < 0.9:
        return None
    ix, iy, ts, pts = ix[inside], iy[inside], ts[inside], pts[inside]
    d = np.max([dist[iy + dy, ix + dx] for dy in (-1, 0, 1) for dx in (-1, 0, 1)], axis=0)
    if np.mean(d < 1.0) > 0.1:
        return None
    scale = np.array([_across(camera, p, axis) for p in pts])
    keep = (d >= 1.0) & np.isfinite(scale)
    return ts[keep], (d[keep] - 0.5) / scale[keep]


# -- the shoulders: where the straight arms' lines meet -----------------------------------------------------
STRAIGHT_DEG = 6.0  # an arm region whose halves run within this of each other is a line through its shoulder


def shoulder_points(frames: list):
    """Each shoulder's image point (view 0's pixels) where the lines of the straight arms meet over
    ``frames`` (FitFrames), by least squares: ``({side: (point (2,), lines)}, rms distance of the
    lines from their points, px)``.

    A straight arm's skin (below the sleeve to the hand's end, 50-60 cm) is a long thin region whose
    principal axis runs through its shoulder whatever the body model says: the line is the image's,
    not the pose's (a pose's upper arm always runs through the model's shoulder). Sides with fewer
    than 3 lines, or lines within 20 degrees of one direction, give no point."""
    lines = {0: [], 1: []}
    for frame in frames:
        for s in (0, 1):
            if not frame.sees[0, s] or frame.arms[0][s].region is None:
                continue
            got = _arm_line(frame.arms[0][s].region)
            if got is not None:
                lines[s].append(got)
    out, residuals = {}, []
    for s, got in lines.items():
        if len(got) < 3:
            continue
        d = np.array([g[1] for g in got])
        angles = np.degrees(np.arctan2(d[:, 1], d[:, 0])) % 180
        gaps = np.diff(np.sort(np.concatenate([angles, angles[:1] + 180])))
        if 180 - gaps.max() < 20:  # the directions' spread, on the circle of line directions
            continue
        n = np.stack([-d[:, 1], d[:, 0]], axis=1)
        w = np.array([g[2] for g in got])
        c = np.sum(n * np.array([g[0] for g in got]), axis=1)
        p = np.linalg.solve((n * w[:, None]).T @ n, (n * w[:, None]).T @ c)
        residuals += list(n @ p - c)
        out[s] = (p, len(got))
    rms = float(np.sqrt(np.mean(np.square(residuals)))) if residuals else float("nan")
    return out, rms


def _arm_line(region):
    """(centroid (2,), unit direction (2,), weight) of a long thin region's principal axis, or None."""
    pts = region.points()
    if len(pts) < 50:
        return None
    centre = pts.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((pts - centre).T))
    if evals[1] < 12 * max(evals[0], 1e-9):
        return None  # not an arm seen whole along its length
    axis = evecs[:, 1]
    # straight: the halves on either side of the centre run the same way (the image's test, not the
    # pose's, whose elbow a wrong body bends)
    t = (pts - centre) @ axis
    halves = []
    for part in (pts[t < 0], pts[t >= 0]):
        if len(part) < 20:
            return None
        _, v = np.linalg.eigh(np.cov((part - part.mean(axis=0)).T))
        halves.append(v[:, 1])
    if np.degrees(np.arccos(min(abs(float(halves[0] @ halves[1])), 1.0))) > STRAIGHT_DEG:
        return None
    return centre, axis, float(np.sqrt(evals[1]))


# the reach: how far the straight arms' silhouettes end from their shoulders ------------------------------
REACH_OUTLIER = 0.015  # a farthest end this far beyond the next one is a blob on the hand: take the next
MIN_REACH_LINES = 3  # straight arms a side needs


def reach_from_lines(cameras, frames: list, shoulders: dict):
    """The arms' reach, shoulder joint to the hand's end (metres), from the straight arms of ``frames``
    (FitFrames) in each view of ``cameras`` (a working camera per view, or one camera for view 0) and the
    shoulders' world points ``shoulders`` ({side: (3,)}): ``(reach, its standard error, {side: lines})``,
    or None where a side has fewer than MIN_REACH_LINES straight arms.

    A straight arm's silhouette ends at its fingertips. The ray through that end passes the shoulder at
    no less than the reach projected across the ray: the arm tilted toward or away from the camera
    only brings it nearer. Over the sequence's straight arms (down, sideways, up: the guided sequence
    holds them in the frontal plane) the largest of these distances is the reach. The bone score
    cannot tell it: a longer arm tilted a little in depth draws the same skeleton (one view: the fit
    of the lengths by the score alone came out 1-4 cm long). A slightly bent elbow or an arm a few
    degrees out of plane makes the measure a little short (0.5-0.8 cm in the benchmark's sequence).
    Each view's silhouette end bounds the reach in its own camera, so with several views the largest
    bound is taken over the views too: an arm tilted toward one camera is less so toward another."""
    cameras = list(cameras) if isinstance(cameras, (list, tuple)) else [cameras]
    camera = cameras[0]
    per_side = {}
    for s, shoulder in shoulders.items():
        sh = np.asarray(shoulder, dtype=np.float64)
        got = []
        for v, cam in enumerate(cameras):
            sh_px = cam.project(sh[None])[0]
            for frame in frames:
                if not frame.sees[v, s] or frame.arms[v][s].region is None:
                    continue
                region = frame.arms[v][s].region
                line = _arm_line(region)
                if line is None:
                    continue
                centre, axis, _ = line
                if (centre - sh_px) @ axis < 0:
                    axis = -axis  # from the shoulder toward the hand
                pts = region.points()
                # the last pixel's centre lies half a pixel inside the silhouette's edge
                end = cam.undistort_points(pts[np.argmax((pts - centre) @ axis)] + 0.5 * axis)
                got.append(_ray_distance(cam, end, sh))
        if len(got) >= MIN_REACH_LINES:
            per_side[s] = got
    if not per_side or len(per_side) < len(shoulders):
        return None
    largest = [_largest(v) for v in per_side.values()]
    # the standard error: how far the next straight arm fell short, and a pixel at the hand
    spread = np.median([gap for _, gap in largest])
    se = float(np.hypot(spread / 2, _pixel_metres(camera, shoulders)) / np.sqrt(len(largest)))
    return float(np.mean([v for v, _ in largest])), se, {s: len(v) for s, v in per_side.items()}


MIN_BEND_DEG = 40.0  # an elbow bent this far shows where it is: its two links' lines cross there
MIN_BENDS = 2  # bent arms, of either side, it needs (the guided sequence raises its forearms about 0.4 s)
MIN_ELONGATION = 6.0  # the forearm-and-hand part of a bent arm's region must be this long for its width


def upper_arm_from_bends(camera, frames: list, body: BodyModel, shoulders: dict):
    """The upper arm's length (metres), shoulder joint to elbow joint, from the bent arms of ``frames``
    (FitFrames, view 0, each at its matched pose under ``body``) and the shoulders' world points:
    ``(length, its standard error, {side: elbows})``, or None where fewer than MIN_BENDS bent arms
    show their elbow.

    A bent arm's region is an L: the links' axes run through the elbow joint, so the forearm-and-hand
    part's principal axis and the line from the shoulder through the upper arm's skin cross at the
    elbow, whatever the body model says (the pose only splits the region's pixels between the two
    links, away from the bend). As for the reach, the ray through that point passes the shoulder at
    no less than the upper arm's length across the ray, and the largest over the sequence's bends
    (the forearms raised with the upper arms sideways) is the length."""
    joints = forward_kinematics(body, np.array([f.pose for f in frames])) if frames else None
    got, sides = [], {}
    for s, shoulder in shoulders.items():
        sh = np.asarray(shoulder, dtype=np.float64)
        sh_px = camera.project(sh[None])[0]
        for k, frame in enumerate(frames):
            straight = frame.pose[ELBOW[s]] < np.radians(MIN_BEND_DEG)
            if straight or not frame.sees[0, s] or frame.arms[0][s].region is None:
                continue
            elbow = _bend_point(camera, frame.arms[0][s].region, joints[k, s], sh_px, body)
            if elbow is not None:
                got.append(_ray_distance(camera, camera.undistort_points(elbow), sh))
                sides[s] = sides.get(s, 0) + 1
    if len(got) < MIN_BENDS:
        return None
    # both sides pooled (the body model has one upper arm length)
    length, gap = _largest(got)
    return length, float(np.hypot(gap / 2, _pixel_metres(camera, shoulders))), sides


def _bend_point(camera, region, joints: np.ndarray, sh_px: np.ndarray, body: BodyModel):
    """Where the lines of a bent arm's two parts cross (pixels), or None: the pixels nearer the pose's
    forearm-and-hand than its upper arm, less those within two forearm radii of its elbow, give the
    forearm's principal axis; those nearer the upper arm, as far from the elbow, its centroid, which
    with the shoulder's image point gives the upper arm's line."""
    px = camera.project(joints)  # shoulder, elbow, wrist, tip
    pts = region.points()
    if len(pts) < 100:
        return None
    d_up = segment_distance(pts, px[0], px[1])
    d_low = segment_distance(pts, px[1], px[3])
    r_px = body.forearm_radius * _across(camera, joints[1], joints[2] - joints[1])
    if not np.isfinite(r_px):
        return None
    away = np.linalg.norm(pts - px[1], axis=1) > 2.0 * r_px
    upper, lower = pts[(d_up < d_low) & away], pts[(d_low <= d_up) & away]
    if len(upper) < 30 or len(lower) < 50:
        return None
    centre = lower.mean(axis=0)
    evals, evecs = np.linalg.eigh(np.cov((lower - centre).T))
    if evals[1] < MIN_ELONGATION * max(evals[0], 1e-9):
        return None
    a_dir = evecs[:, 1]
    b_dir = upper.mean(axis=0) - sh_px
    if np.linalg.norm(b_dir) < 1.0:
        return None
    b_dir /= np.linalg.norm(b_dir)
    if abs(float(a_dir @ b_dir)) > np.cos(np.radians(MIN_BEND_DEG * 0.8)):
        return None  # too shallow a bend for the crossing to be sharp
    # centre + t a = sh_px + u b
    t, _ = np.linalg.solve(np.stack([a_dir, -b_dir], axis=1), sh_px - centre)
    return centre + t * a_dir


def _largest(values) -> tuple[float, float]:
    """The largest of the lower bounds ``values`` (at least 2), and how far the next one fell short of it. A
    largest one beyond the next by more than REACH_OUTLIER, where a third confirms the next, is taken for a
    blob on the region and passed over."""
    top = np.sort(np.asarray(values, dtype=np.float64))[::-1]
    first = 1 if len(top) > 2 and top[0] - top[1] > REACH_OUTLIER else 0
    return float(top[first]), float(top[first] - top[first + 1])


def _pixel_metres(camera, shoulders: dict) -> float:
    """Metres a pixel spans sideways at a shoulder: the measures' resolution."""
    point = np.asarray(next(iter(shoulders.values())), dtype=np.float64)
    return 1.0 / max(_across(camera, point, np.array([1.0, 0.0, 0.0])), 1e-9)


def _ray_distance(camera, pixel: np.ndarray, point: np.ndarray) -> float:
    """The distance (metres) of world ``point`` from the ray through ideal ``pixel``."""
    c = np.asarray(camera.C, dtype=np.float64)
    d = np.linalg.solve(c[:, :3], np.array([pixel[0], pixel[1], 1.0]))
    d /= np.linalg.norm(d)
    w = point - camera.center
    return float(np.linalg.norm(w - (w @ d) * d))


def shoulders_from_points(camera, points: dict) -> dict:
    """``shoulder_width`` and ``shoulder_height`` (metres) of the shoulders' image points, back-projected onto
    the shoulders' plane (world Z = 0): the mean of the two sides' heights, and their X apart (one side:
    twice its X)."""
    xs, ys = {}, []
    c = np.asarray(camera.C, dtype=np.float64)
    for s, (p, _) in points.items():
        # C @ [X, Y, 0, 1] ~ (u, v, 1): two linear equations in X, Y
        u, v = p
        m = np.array([c[0] - u * c[2], c[1] - v * c[2]])
        sol = np.linalg.solve(m[:, [0, 1]], -m[:, 3])
        xs[s] = sol[0]
        ys.append(sol[1])
    out = {}
    if ys:
        out["shoulder_height"] = float(np.mean(ys))
    if 0 in xs and 1 in xs:
        out["shoulder_width"] = float(xs[0] - xs[1])
    elif xs:
        out["shoulder_width"] = float(2 * abs(next(iter(xs.values()))))
    return out
