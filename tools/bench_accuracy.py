#!/usr/bin/env python3
"""Accuracy benchmark on real motion the pose set has never seen.

    python tools/bench_accuracy.py [--windows 4] [--frames-per-clip 12] [--step 2]
                                   [--scenarios clean,noisy,radii,mesh]
                                   [--modes template,refine,track,silhouette] [--json out.json]

Plays the held-out CMU clips (see the default pose set's provenance:
"held_out"): from each, ``--windows`` stretches spread over the whole clip,
each ``--frames-per-clip`` frames long at every ``--step``-th frame of the
30 fps clip (tracking restarts at each stretch). Renders each frame with the
synthetic scene (clean: noise 2; noisy: noise 8 with false-foreground blobs
and holes; radii: a subject whose radii are 25 % larger than the model's) or
with an independent renderer (mesh: tools/mesh_scene.py, a tapered
triangle-mesh body with a longer sleeve, other light and colours; mesh_slim:
the same with its radii and head x0.8), and runs
match_frame with the best template alone, with refinement (drawn bones, the
default), with refinement and tracking, and with refinement on rendered
silhouettes. Reports per arm the found rate, 2D elbow/wrist errors (px,
median and p90), 3D errors (cm), the elbow-angle error (degrees), the frame
rate; the pose-set floor (the nearest library pose to the truth); and, with
refinement, the depth-branch oracle: the refined estimate's depth branch
nearest to the truth (armpose_gpu.eval.depth_branches), the error left if the
depth a silhouette cannot see were known.

``--rig NAME`` (armpose_gpu.eval.rigs: front, front+45, three, stereo) renders
every frame in each camera of the rig (armpose_gpu.eval.multiview: each view its
own background and noise) and matches them with ``ap.Matcher(cameras, body)``;
the 2D figures above are then view 0's, and each mode adds "views": per view
and arm the elbow and wrist 2D errors of ``joints2d_views`` (px, where that
view sees the arm). An arm counts where any view sees it. The default, front,
runs exactly what one camera always did (the depth-branch oracle is one view's,
so it is left out for more views). ``--touching`` also runs each scenario on
the held-out frames where the forearms or hands touch ("<scenario>_touching").
Each mode also gives ("wrist_seen") the wrist 2D error per arm apart for the
frames whose true wrist shows in view 0 (the renderer's label at the projected
wrist is the arm's) and for those where the torso, the head or the other arm
hides it: no silhouette shows a hidden wrist, so the second is a guess's error.
``--face N`` also runs each scenario on N poses with one hand on the face
("<scenario>_face", armpose_gpu.eval.contact: inverse kinematics, the other
arm from the held-out frames, within 5 cm of the pose set as held-out motion is),
each alone, and reports ("on_face") the wrist 2D error of the arm on the face.
``--contact N`` adds N poses each of a hand on the front of the other shoulder
("<scenario>_shoulder"), a forearm across the torso ("_across") and both
forearms across it, folded or crossed ("_crossed"), made and kept as the face's,
and reports ("on_contact") the wrist 2D error of the arm in contact (both arms
where they cross).
Each mode also counts ("lr_swaps") the arm-frames whose estimate lies on the
other arm (its elbow and wrist nearer the other arm's, and more than 15 px from
its own), and the longest run of frames an arm stayed there.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

import armpose_gpu as ap
from armpose_gpu.eval.contact import (
    crossed_arms_poses,
    forearm_across_poses,
    hand_on_face_poses,
    hand_on_shoulder_poses,
)
from armpose_gpu.eval.depth_branches import depth_branches
from armpose_gpu.eval.metrics import ArmErrors, arm_errors, pose_set_floor, summarise
from armpose_gpu.eval.multiview import MultiViewScene
from armpose_gpu.eval.rigs import RIG_NAMES, rig
from armpose_gpu.eval.scene import SceneRenderer
from armpose_gpu.model.pose import ELBOW, JOINTS, SHOULDER, forward_kinematics
from armpose_gpu.model.solids import Label
from armpose_gpu.poses.mocap import read_bvh, retarget

sys.path.insert(0, str(Path(__file__).resolve().parent))
from mesh_scene import MeshScene, MeshShape  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
CLIPS = ROOT / "data" / "mocap" / "train"  # the project's copy (.bvh.gz), see data/mocap/SOURCES.md
MODES = {
    "template": dict(refine=False, track=False),
    "refine": dict(refine=True, track=False),
    "track": dict(refine=True, track=True),
    # the refinement with rendered silhouettes instead of drawn bones (MatchConfig.refine_model)
    "silhouette": dict(refine=True, track=False, config=ap.MatchConfig(refine_model="silhouette")),
    # each arm matched alone on its part of a region both arms share, or of a region it shares with the
    # face (before MatchConfig.joint and MatchConfig.face: issue 16)
    "per_arm": dict(refine=True, track=False, config=ap.MatchConfig(joint=False, face=False)),
    "per_arm_track": dict(refine=True, track=True, config=ap.MatchConfig(joint=False, face=False)),
}


def held_out_sequences(frames_per_clip: int, step: int, windows: int = 1) -> list[np.ndarray]:
    """Stretches of the held-out clips: ``windows`` per clip, evenly spread from its start to its end."""
    names = ap.PoseSet.default().provenance.get("held_out", [])
    seqs = []
    for n in names:
        path = CLIPS / (n + ".gz")
        if not path.exists():
            raise SystemExit(
                f"bench_accuracy: held-out clip {path} is missing (the project keeps it in data/mocap/train)"
            )
        clip = retarget(read_bvh(path))
        span = frames_per_clip * step
        last = max(len(clip) - span, 0)
        starts = np.unique(np.linspace(0, last, max(int(windows), 1)).astype(int))
        seqs += [clip[a : a + span : step] for a in starts]
    return seqs


def touching_frames(body, clip: np.ndarray, gap: float = 0.01) -> np.ndarray:
    """Indices of the frames of ``clip`` (N, 10) where the forearms or hands of the two arms touch:
    their axes (elbow to wrist to hand tip) closer than the two radii plus ``gap`` metres."""
    j = forward_kinematics(body, clip)  # (N, 2, 4, 3)
    t = np.linspace(0.0, 1.0, 9)[None, :, None]
    segs = []
    for s in (0, 1):
        fore = j[:, s, 1, None] + t * (j[:, s, 2] - j[:, s, 1])[:, None]
        hand = j[:, s, 2, None] + t * (j[:, s, 3] - j[:, s, 2])[:, None]
        segs.append(np.concatenate([fore, hand], axis=1))
    d = np.linalg.norm(segs[0][:, :, None] - segs[1][:, None, :], axis=-1).min(axis=(1, 2))
    return np.flatnonzero(d < body.forearm_radius + body.hand_radius + gap)


def touching_sequences(body, frames_per_clip: int, step: int, windows: int = 1) -> list[np.ndarray]:
    """The held-out frames where the arms touch (few: every one of them), at most ``windows *
    frames_per_clip`` per clip spread over it, in stretches of frames at most ``step`` apart."""
    seqs = []
    for n in ap.PoseSet.default().provenance.get("held_out", []):
        clip = retarget(read_bvh(CLIPS / (n + ".gz")))
        idx = touching_frames(body, clip)
        cap = max(int(windows), 1) * frames_per_clip
        if len(idx) > cap:
            idx = idx[np.unique(np.linspace(0, len(idx) - 1, cap).astype(int))]
        if len(idx):
            seqs += [clip[part] for part in np.split(idx, np.flatnonzero(np.diff(idx) > step) + 1)]
    return seqs


def visible(labels) -> tuple[bool, bool]:
    return tuple(bool((labels == lab).sum() >= 30) for lab in (Label.LEFT, Label.RIGHT))


def wrist_seen(labels: np.ndarray, truth2d: np.ndarray) -> tuple[bool, bool]:
    """Per arm: its true wrist shows in the image (``truth2d`` (2, 4, 2) the true joints): the renderer's
    label within a pixel of the projected wrist is the arm's, not the torso's, the head's or the other
    arm's in front of it (hands behind the back hide it from a frontal camera)."""
    h, w = labels.shape
    out = []
    for s, lab in enumerate((Label.LEFT, Label.RIGHT)):
        x, y = (int(v) for v in np.rint(truth2d[s, JOINTS.index("wrist")]))
        win = labels[max(y - 1, 0) : y + 2, max(x - 1, 0) : x + 2]
        out.append(bool(0 <= x < w and 0 <= y < h and (win == int(lab)).any()))
    return out[0], out[1]


def error_stats(errors: list) -> dict:
    """How many errors (px; NaN where the arm was not found), and the median and p90 of those found."""
    e = np.asarray(errors, dtype=np.float64)
    e = e[~np.isnan(e)]
    return {
        "n": int(len(errors)),
        "median": float(np.median(e)) if len(e) else None,
        "p90": float(np.percentile(e, 90)) if len(e) else None,
    }


def seen_summary(rows: list) -> dict:
    """The wrist 2D error (px, median and p90; NaN where the arm was not found) of each arm's frames whose
    true wrist shows in view 0 and of those where it is hidden: ``rows`` per arm, (seen, error) pairs."""
    return {
        side: {
            kind: error_stats([err for seen, err in rows[s] if seen == want])
            for kind, want in (("seen", True), ("hidden", False))
        }
        for s, side in enumerate(("left", "right"))
    }


SWAP_PX = 15.0  # an arm that far from its own forearm is a gross error (issue 16's measure)


def swapped(est2d: np.ndarray, truth2d: np.ndarray, found) -> list[bool]:
    """Per arm: its estimate lies on the other arm (a left/right exchange): the estimated elbow and wrist
    (``est2d`` (2, 2, 2), per arm) lie nearer the other arm's true elbow and wrist than its own, and
    more than SWAP_PX from its own (mean of the two joints); ``truth2d`` (2, 4, 2) the true joints."""
    out = []
    for s in (0, 1):
        if not found[s]:
            out.append(False)
            continue
        own = np.linalg.norm(est2d[s] - truth2d[s, 1:3], axis=-1).mean()
        other = np.linalg.norm(est2d[s] - truth2d[1 - s, 1:3], axis=-1).mean()
        out.append(bool(other < own and own > SWAP_PX))
    return out


def swap_summary(rows: list) -> dict:
    """``rows``: per stretch, per frame the two arms' :func:`swapped`. The frames, how many of them each
    arm was exchanged in, and the longest run of frames one arm stayed so (tracking can hold a wrong arm)."""
    count, longest = [0, 0], [0, 0]
    for stretch in rows:
        run = [0, 0]
        for frame in stretch:
            for s in (0, 1):
                run[s] = run[s] + 1 if frame[s] else 0
                count[s] += int(frame[s])
                longest[s] = max(longest[s], run[s])
    return {
        "frames": int(sum(len(st) for st in rows)),
        "left": count[0],
        "right": count[1],
        "longest_run": {"left": longest[0], "right": longest[1]},
    }


def on_face_summary(errors: list) -> dict:
    """The wrist 2D error (px) of the arm on the face (or of the arms in contact), one per arm-frame (NaN
    where it was not found): how many, the share found, the median and p90 of those found."""
    found = int(np.count_nonzero(~np.isnan(np.asarray(errors, dtype=np.float64))))
    return {**error_stats(errors), "found_rate": found / len(errors) if len(errors) else 0.0}


def view_errors(errs, r, fr) -> None:
    """Append to ``errs[v][s]`` the elbow and wrist 2D errors of ``r.<arm>.joints2d_views[v]`` against
    view v's truth, for every view that sees the arm (NaN where the arm was not found)."""
    for v, per_arm in enumerate(errs):
        vis = fr.visible(v)
        for s, a in enumerate(r.arms):
            if not vis[s]:
                continue
            e = per_arm[s]
            e.found.append(bool(a.found))
            for lst, joint in ((e.elbow2d, "elbow"), (e.wrist2d, "wrist")):
                if not a.found:
                    lst.append(np.nan)
                    continue
                truth = fr.joints2d[v][s, JOINTS.index(joint)]
                lst.append(float(np.linalg.norm(np.asarray(a.joints2d_views[v][joint]) - truth)))


def view_summary(e: ArmErrors) -> dict:
    full = summarise(e)
    return {k: full[k] for k in ("frames", "found_rate", "elbow_2d_px", "wrist_2d_px")}


def run(args) -> dict:
    size = (640, 480)
    cameras = list(rig(args.rig, size).cameras)
    cam = cameras[0]  # rig("front") is default_camera(size)
    multi = len(cameras) > 1
    model = ap.BodyModel()
    scenarios = {
        "clean": dict(body=model, noise_sigma=2.0),
        "noisy": dict(body=model, noise_sigma=8.0, blobs=12, holes=12),
        "radii": dict(body=model.scaled_radii(1.25), noise_sigma=2.0),
        # an independent renderer: a tapered triangle-mesh body, painted with OpenCV (tools/mesh_scene.py)
        "mesh": dict(renderer="mesh", noise_sigma=3.0),
        "mesh_slim": dict(renderer="mesh", noise_sigma=3.0, shape=0.8),  # its radii and head x0.8
    }

    def renderer(sc, camera, seed):
        if sc.get("renderer") == "mesh":
            return MeshScene(
                camera, model, MeshShape().scaled(sc.get("shape", 1.0)), noise_sigma=sc["noise_sigma"], seed=seed
            )
        return SceneRenderer(
            camera,
            sc["body"],
            noise_sigma=sc["noise_sigma"],
            seed=seed,
            blobs=sc.get("blobs", 0),
            holes=sc.get("holes", 0),
        )

    seqs = held_out_sequences(args.frames_per_clip, args.step, args.windows)
    jobs = [(name, name, seqs) for name in args.scenarios]
    if args.touching:
        touching = touching_sequences(model, args.frames_per_clip, args.step, args.windows)
        jobs += [(name + "_touching", name, touching) for name in args.scenarios]
    out = {"frames": int(sum(len(s) for s in seqs)), "stretches": len(seqs), "scenarios": {}}
    out["rig"] = args.rig
    if multi:
        out["cameras"] = [[float(x) + 0.0 for x in c.center.round(4)] for c in cameras]
    if args.touching:
        out["touching_frames"] = int(sum(len(s) for s in touching))
        out["touching_stretches"] = len(touching)
    contact = {}  # job name -> (its summary's key, the arms in contact in each one-frame stretch)
    base = np.concatenate(seqs)[::7]
    library_poses = ap.PoseSet.default().poses
    made = []
    if args.face:
        made.append(
            ("face", "on_face", hand_on_face_poses(model, args.face, seed=5, base=base, library_poses=library_poses))
        )
    if args.contact:
        n = args.contact
        made += [
            (
                "shoulder",
                "on_contact",
                hand_on_shoulder_poses(model, n, seed=6, base=base, library_poses=library_poses),
            ),
            ("across", "on_contact", forearm_across_poses(model, n, seed=7, base=base, library_poses=library_poses)),
            ("crossed", "on_contact", crossed_arms_poses(model, n, seed=8, library_poses=library_poses)),
        ]
    for kind, key, (poses, sides) in made:
        arms = [(0, 1) if kind == "crossed" else (int(s),) for s in sides]
        for name in args.scenarios:
            jobs.append((f"{name}_{kind}", name, [p[None] for p in poses]))
            contact[f"{name}_{kind}"] = (key, arms)
        out[f"{kind}_frames"] = len(poses)
    matchers = {m: ap.Matcher(cameras if multi else cam, model, **MODES[m]) for m in args.modes}
    first = next(iter(matchers.values()))
    lib_poses = first.poses.poses if multi else first.library.poses
    for job_name, sc_name, job_seqs in jobs:
        sc = scenarios[sc_name]
        if multi:
            scene = MultiViewScene.of(lambda c, seed, sc=sc: renderer(sc, c, seed), cameras, seed=11, body=model)
        else:
            scene = renderer(sc, cam, 11)
        rendered = [[scene.render(p) for p in seq] for seq in job_seqs]
        res = {}
        floor_err = [ArmErrors(), ArmErrors()]
        for seq, frames in zip(job_seqs, rendered):
            floor = pose_set_floor(lib_poses, seq)
            for truth, est, fr in zip(seq, floor, frames):
                vis = fr.visible_any() if multi else visible(fr.labels)
                arm_errors(floor_err, truth, est, model, cam, vis)
        res["pose_set_floor"] = {side: summarise(floor_err[s]) for s, side in enumerate(("left", "right"))}
        for mode, m in matchers.items():
            m.set_background(scene.backgrounds if multi else scene.background)
            errs = [ArmErrors(), ArmErrors()]
            oracle = [ArmErrors(), ArmErrors()]
            per_view = [[ArmErrors(), ArmErrors()] for _ in cameras]
            trust = []  # (confidence, wrist 2D error in view 0) per found arm
            seen_rows = [[], []]  # per arm (its true wrist shows in view 0, wrist 2D error there)
            contact_rows = []  # the wrist 2D error of the arms in contact (the contact stretches)
            swap_rows = []  # per stretch, per frame: each arm's estimate on the other arm
            times = []
            for k, (seq, frames) in enumerate(zip(job_seqs, rendered)):
                m.reset_tracking()
                swap_rows.append([])
                for truth, fr in zip(seq, frames):
                    t = time.perf_counter()
                    r = m.match_frame(fr.frames if multi else fr.frame)
                    times.append(time.perf_counter() - t)
                    vis = fr.visible_any() if multi else visible(fr.labels)
                    est = r.pose_array()
                    arm_errors(errs, truth, est, model, cam, vis)
                    truth2d = cam.project(forward_kinematics(model, truth)[0])  # as arm_errors measures
                    seen = wrist_seen(fr.labels[0] if multi else fr.labels, truth2d)
                    est2d = np.array(
                        [[a.joints2d[j] if a.found else (np.nan, np.nan) for j in ("elbow", "wrist")] for a in r.arms]
                    )
                    swap_rows[-1].append(swapped(est2d, truth2d, [a.found and v for a, v in zip(r.arms, vis)]))
                    for s_, a in enumerate(r.arms):
                        if vis[s_]:
                            err = (
                                np.linalg.norm(np.asarray(a.joints2d["wrist"]) - truth2d[s_, 2]) if a.found else np.nan
                            )
                            seen_rows[s_].append((seen[s_], float(err)))
                        if a.found and vis[s_]:
                            trust.append((a.confidence, float(err)))
                        if job_name in contact and s_ in contact[job_name][1][k]:
                            contact_rows.append(
                                float(np.linalg.norm(np.asarray(a.joints2d["wrist"]) - truth2d[s_, 2]))
                                if a.found
                                else np.nan
                            )
                    if multi:
                        view_errors(per_view, r, fr)
                    elif mode == "refine":
                        arm_errors(oracle, truth, nearest_branch(model, cam, est, truth), model, cam, vis)
            res[mode] = {side: summarise(errs[s]) for s, side in enumerate(("left", "right"))}
            res[mode]["confidence"] = confidence_summary(trust)
            res[mode]["wrist_seen"] = seen_summary(seen_rows)
            if contact_rows:
                res[mode][contact[job_name][0]] = on_face_summary(contact_rows)
            res[mode]["lr_swaps"] = swap_summary(swap_rows)
            res[mode]["fps"] = float(1.0 / np.median(times))
            res[mode]["ms_median"] = float(np.median(times) * 1e3)
            if multi:
                res[mode]["views"] = [
                    {side: view_summary(pv[s]) for s, side in enumerate(("left", "right"))} for pv in per_view
                ]
            elif mode == "refine":
                res["branch_oracle"] = {side: summarise(oracle[s]) for s, side in enumerate(("left", "right"))}
        out["scenarios"][job_name] = res
    return out


def confidence_summary(rows: list, cut: float = 0.5) -> dict:
    """How ArmResult.confidence sorts the found arms: the share below ``cut`` and the wrist 2D error (px,
    median and p90) of the arms at or above it and below it."""
    if not rows:
        return {}
    c, e = np.array(rows).T

    def stats(sel):
        return {
            "n": int(sel.sum()),
            "median": float(np.median(e[sel])) if sel.any() else None,
            "p90": float(np.percentile(e[sel], 90)) if sel.any() else None,
        }

    return {"cut": cut, "doubtful_share": float(np.mean(c < cut)), "kept": stats(c >= cut), "doubtful": stats(c < cut)}


def nearest_branch(body, camera, est: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per found arm of ``est``, its depth branch (same 2D joints) nearest to the truth."""
    out = est.copy()
    for s in (0, 1):
        if np.isnan(est[ELBOW[s]]):
            continue
        branches = depth_branches(body, camera, est, s)
        jt = forward_kinematics(body, truth)[0, s]
        jb = forward_kinematics(body, branches)[:, s]
        k = int(np.argmin(np.linalg.norm(jb[:, 1:3] - jt[1:3], axis=-1).sum(axis=1)))
        out[SHOULDER[s]], out[ELBOW[s]] = branches[k, SHOULDER[s]], branches[k, ELBOW[s]]
    return out


def fmt(v):
    return "  -  " if v is None else f"{v:5.1f}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--windows", type=int, default=4, help="stretches per clip, spread over it")
    p.add_argument("--frames-per-clip", type=int, default=12, help="frames per stretch")
    p.add_argument("--step", type=int, default=2, help="take every step-th frame (30 fps clips)")
    p.add_argument("--scenarios", default="clean,noisy,radii,mesh,mesh_slim")
    p.add_argument("--modes", default="template,refine,track,silhouette")
    p.add_argument("--rig", default="front", choices=RIG_NAMES, help="cameras (armpose_gpu.eval.rigs)")
    p.add_argument("--touching", action="store_true", help="also the held-out frames where the arms touch")
    p.add_argument("--face", type=int, default=0, metavar="N", help="also N poses with a hand on the face")
    p.add_argument(
        "--contact",
        type=int,
        default=0,
        metavar="N",
        help="also N poses each with a hand on the other shoulder, a forearm across the torso, the arms crossed",
    )
    p.add_argument("--json", type=Path)
    args = p.parse_args()
    args.scenarios = args.scenarios.split(",")
    args.modes = args.modes.split(",")
    res = run(args)
    print(f"{res['frames']} held-out frames in {res['stretches']} stretches of the held-out clips, 640x480")
    if "cameras" in res:
        eyes = ", ".join("(" + ", ".join(f"{x:.2f}" for x in c) + ")" for c in res["cameras"])
        print(f"rig {res['rig']}: {len(res['cameras'])} views, cameras at {eyes} m; 2D columns: view 0")
    if "touching_frames" in res:
        print(f"*_touching: {res['touching_frames']} held-out frames where the arms touch")
    if "face_frames" in res:
        print(f"*_face: {res['face_frames']} poses with one hand on the face (inverse kinematics)")
    if "shoulder_frames" in res:
        print(
            f"*_shoulder, *_across, *_crossed: {res['shoulder_frames']}, {res['across_frames']}, "
            f"{res['crossed_frames']} poses with a hand on the other shoulder, a forearm across the torso, "
            "both forearms across it (inverse kinematics)"
        )
    for sc, rows in res["scenarios"].items():
        print(
            f"\n[{sc}]  {'mode':15s} arm    found  elbow2d med/p90  wrist2d med/p90  "
            "elbow3d cm  wrist3d cm  elbow-angle deg   fps"
        )
        for mode, r in rows.items():
            for side in ("left", "right"):
                a = r[side]
                print(
                    f"      {mode:15s} {side:5s}  {a['found_rate']:5.2f}  "
                    f"{fmt(a['elbow_2d_px']['median'])}/{fmt(a['elbow_2d_px']['p90'])}    "
                    f"{fmt(a['wrist_2d_px']['median'])}/{fmt(a['wrist_2d_px']['p90'])}    "
                    f"{fmt(a['elbow_3d_cm']['median'])}      {fmt(a['wrist_3d_cm']['median'])}      "
                    f"{fmt(a['elbow_angle_deg']['median'])}/{fmt(a['elbow_angle_deg']['p90'])}"
                    + (f"   {r['fps']:5.1f}" if "fps" in r else "")
                )
                if side == "right" and r.get("confidence"):
                    c = r["confidence"]
                    print(
                        f"      {'':15s} confidence < {c['cut']}: {c['doubtful_share']:.0%} of the arms, wrist2d "
                        f"{fmt(c['doubtful']['median'])}/{fmt(c['doubtful']['p90'])}; the others "
                        f"{fmt(c['kept']['median'])}/{fmt(c['kept']['p90'])}"
                    )
                ws = r.get("wrist_seen", {}).get(side)
                if ws and ws["hidden"]["n"]:
                    print(
                        f"      {'':15s} {side:5s}  wrist2d med/p90 where the true wrist shows in view 0: "
                        f"{fmt(ws['seen']['median'])}/{fmt(ws['seen']['p90'])} ({ws['seen']['n']} frames); "
                        f"hidden: {fmt(ws['hidden']['median'])}/{fmt(ws['hidden']['p90'])} ({ws['hidden']['n']})"
                    )
                if side == "right" and r.get("lr_swaps"):
                    w = r["lr_swaps"]
                    print(
                        f"      {'':15s} on the other arm (left/right exchanged): left {w['left']}, right "
                        f"{w['right']} of {w['frames']} frames; longest run {w['longest_run']['left']}, "
                        f"{w['longest_run']['right']}"
                    )
                for key, what in (("on_face", "the arm on the face"), ("on_contact", "the arms in contact")):
                    if side == "right" and r.get(key):
                        f = r[key]
                        print(
                            f"      {'':15s} {what}: found {f['found_rate']:.2f}, wrist2d med/p90 "
                            f"{fmt(f['median'])}/{fmt(f['p90'])} ({f['n']} arm-frames)"
                        )
                if "views" in r:
                    per_view = "  ".join(
                        f"v{v} {fmt(pv[side]['wrist_2d_px']['median'])}/{fmt(pv[side]['wrist_2d_px']['p90'])}"
                        for v, pv in enumerate(r["views"])
                    )
                    print(f"      {'':15s} {side:5s}  wrist2d per view med/p90: {per_view}")
    if args.json:
        args.json.write_text(json.dumps(res, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
