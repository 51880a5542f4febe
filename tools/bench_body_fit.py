#!/usr/bin/env python3
"""Body-fit benchmark: fit bodies that differ from the defaults, then match motion the fit never saw.

    python tools/bench_body_fit.py [--bodies 4] [--mesh] [--rig front+45] [--frames-per-clip 12] [--json out.json]

For each test subject: a body drawn at random within +-10 % of each adult
default length, +-3 cm at each shoulder (width and height) and +-25 % in
the radii (the capsule scene, armpose_gpu.eval.scene), and with ``--mesh``
one more body of those lengths rendered by the independent mesh renderer
(tools/mesh_scene.py: its own tapered shape, sleeve and hand). Each subject
moves through the guided sequence (armpose_gpu.bodyfit.guided_sequence, 5 s
at 30 frames/s, 640x480, front camera), ``fit_body`` starts from the adult
defaults (with ``--rig``, fitted in all the rig's views, armpose_gpu.eval.rigs), and
reports:

* each fitted length against the truth (cm);
* the fit's time (the default body's library cached, as a user who has run
  the matcher once has it);
* the wrist 2D error (px) on held-out mocap frames (the held-out CMU clips,
  ``--windows`` stretches per clip, never in the fit) matched with the true
  body, the fitted body and the default body, in the same run (each body's
  library built or loaded from the cache first, outside the timings).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np

import armpose_gpu as ap
from armpose_gpu.bodyfit import BodyFitter, guided_sequence
from armpose_gpu.camera import default_camera
from armpose_gpu.eval.multiview import MultiViewScene
from armpose_gpu.eval.rigs import RIG_NAMES, rig
from armpose_gpu.eval.scene import SceneRenderer

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_accuracy import held_out_sequences  # noqa: E402
from mesh_scene import MeshScene, MeshShape  # noqa: E402

LENGTHS = ("shoulder_width", "shoulder_height", "upper_arm_length", "forearm_length", "hand_length", "sleeve_length")
RADII = ("upper_arm_radius", "forearm_radius", "hand_radius")


def random_body(rng: np.random.Generator, name: str) -> ap.BodyModel:
    """A body within the issue's ranges of the adult defaults (each radius on its own)."""
    d = ap.BodyModel()
    values = {
        n: getattr(d, n) * (1 + rng.uniform(-0.1, 0.1))
        for n in ("upper_arm_length", "forearm_length", "hand_length", "sleeve_length")
    }
    values["shoulder_width"] = d.shoulder_width + 2 * rng.uniform(-0.03, 0.03)
    values["shoulder_height"] = d.shoulder_height + rng.uniform(-0.03, 0.03)
    values["torso_width"] = d.torso_width * values["shoulder_width"] / d.shoulder_width
    for n in RADII:
        values[n] = getattr(d, n) * (1 + rng.uniform(-0.25, 0.25))
    return dataclasses.replace(d, **values, name=name)


def scene(kind: str, camera, body, seed: int):
    """The subject drawn by the capsule scene or by the mesh renderer."""
    if kind == "mesh":
        return MeshScene(camera, body, seed=seed)
    return SceneRenderer(camera, body, seed=seed)


def rig_scene(kind: str, cameras, body, seed: int) -> MultiViewScene:
    """The subject seen by every camera of a rig, drawn by the capsule scene or by the mesh renderer."""
    return MultiViewScene.of(lambda cam, s: scene(kind, cam, body, s), cameras, seed=seed, body=body)


def wrist_errors(matcher, renderer, body, camera, seqs) -> list[float]:
    """Wrist 2D errors (px) of both arms over ``seqs`` (NaN where an arm was not found)."""
    errs = []
    for seq in seqs:
        matcher.reset_tracking()
        for pose in seq:
            fr = renderer.render(pose)
            r = matcher.match_frame(fr.frame)
            truth = camera.project(ap.forward_kinematics(body, pose)[0, :, 2])
            for s, arm in enumerate((r.left, r.right)):
                if arm.found:
                    errs.append(float(np.linalg.norm(np.asarray(arm.joints2d["wrist"]) - truth[s])))
                else:
                    errs.append(float("nan"))
    return errs


def main(argv=None) -> int:
    ap_ = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap_.add_argument("--bodies", type=int, default=4, help="random capsule-scene bodies")
    ap_.add_argument("--mesh", action="store_true", help="also one body drawn by tools/mesh_scene.py")
    ap_.add_argument("--seed", type=int, default=1)
    ap_.add_argument("--windows", type=int, default=2)
    ap_.add_argument("--frames-per-clip", type=int, default=12)
    ap_.add_argument("--rig", choices=RIG_NAMES, help="fit in every view of this rig (the wrist is measured in view 0)")
    ap_.add_argument("--json", type=Path)
    args = ap_.parse_args(argv)
    camera = default_camera((640, 480))
    fit_cameras = list(rig(args.rig).cameras) if args.rig else [camera]
    if args.rig:
        camera = fit_cameras[0]
    rng = np.random.default_rng(args.seed)
    subjects = [("capsule", random_body(rng, f"capsule {i + 1}")) for i in range(args.bodies)]
    if args.mesh:
        subjects.append(("mesh", random_body(rng, "mesh")))
    seqs = held_out_sequences(args.frames_per_clip, 2, args.windows)
    guided = guided_sequence()
    default = ap.BodyModel()
    ap.Matcher(fit_cameras if args.rig else camera, default)  # the default body's libraries, outside the timings
    out = []
    for kind, truth in subjects:
        if args.rig:
            fit_scene = rig_scene(kind, fit_cameras, truth, 11)
            frames = [fit_scene.render(p).frames for p in guided]
            backgrounds = fit_scene.backgrounds
        else:
            fit_scene = scene(kind, camera, truth, 11)
            frames = [fit_scene.render(p).frame for p in guided]
            backgrounds = fit_scene.background
        t0 = time.perf_counter()
        fitter = BodyFitter(fit_cameras if args.rig else camera, backgrounds, default)
        report = fitter.fit(frames)
        seconds = time.perf_counter() - t0
        fitted = report.body
        # the mesh's own shape has its own sleeve (MeshShape.sleeve_length) and tapered limbs (no one radius)
        true_values = {n: getattr(truth, n) for n in LENGTHS + RADII}
        if kind == "mesh":
            true_values["sleeve_length"] = MeshShape().sleeve_length
            for n in RADII:
                true_values.pop(n)
        errors = {n: 100 * (getattr(fitted, n) - v) for n, v in true_values.items()}
        test_scene = scene(kind, camera, truth, 23)
        wrist = {}
        for label, body in (("true", truth), ("fitted", fitted), ("default", default)):
            m = ap.Matcher(camera, body)
            m.set_background(test_scene.background)
            e = wrist_errors(m, test_scene, truth, camera, seqs)
            wrist[label] = {
                "median": float(np.nanmedian(e)),
                "p90": float(np.nanpercentile(e, 90)),
                "found": float(np.mean(np.isfinite(e))),
            }
        row = {
            "subject": truth.name,
            "views": len(fit_cameras),
            "renderer": kind,
            "truth": truth.to_dict(),
            "fitted": fitted.to_dict(),
            "error_cm": errors,
            "max_length_error_cm": max(abs(errors[n]) for n in LENGTHS[:5]),
            "reach_error_cm": sum(errors[n] for n in LENGTHS[2:5]),
            "fit_seconds": seconds,
            "fit_stages": report.seconds,
            "wrist_px": wrist,
            "ratio_fitted_to_true": wrist["fitted"]["median"] / wrist["true"]["median"],
            "report": report.to_dict(),
        }
        out.append(row)
        print(
            f"\n{truth.name} ({kind}): reach {row['reach_error_cm']:+.2f} cm; fit {seconds:.1f} s "
            f"(matching {report.seconds['matching']:.1f} s), "
            f"{len(report.frames_used)} frames, mean eq.(2) {report.score_before:.3f} -> {report.score_after:.3f}"
        )
        print("  error cm: " + ", ".join(f"{n} {e:+.2f}" for n, e in errors.items()))
        print(
            "  wrist px median (p90): "
            + ", ".join(f"{k} {v['median']:.2f} ({v['p90']:.1f})" for k, v in wrist.items())
            + f"; fitted / true {row['ratio_fitted_to_true']:.2f}",
            flush=True,
        )
    if args.json:
        args.json.write_text(json.dumps(out, indent=2) + "\n")
    worst = max(r["max_length_error_cm"] for r in out)
    ratio = max(r["ratio_fitted_to_true"] for r in out)
    slowest = max(r["fit_seconds"] for r in out)
    print(
        f"\nworst length error {worst:.2f} cm (aim <= 1.5), worst wrist ratio {ratio:.2f} (aim <= 1.15), "
        f"slowest fit {slowest:.1f} s (aim <= 30)"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
