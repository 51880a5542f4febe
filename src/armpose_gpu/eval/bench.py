"""The shader benchmark (``armpose-gpu bench``, ``tools/bench_shaders.py``).

Times every kernel and the whole ``match_frame`` on the adapter in use, each
against its NumPy reference in the same process, and relates the kernels to
the adapter's measured ceilings (an f32 FMA microkernel and a storage-buffer
copy). Methodology (docs/benchmarks.md): a warm-up call first (lavapipe
compiles a pipeline on its first dispatch), then ``repeat`` timed calls,
each ending in a readback so the GPU work is inside the timed region;
median and 10-90 % spread; fixed seeds; the run's metadata.
"""

from __future__ import annotations

import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import wgpu

import armpose_gpu as ap

from .._checks import read_json
from ..camera import default_camera
from ..gpu import get_gpu
from ..gpu.ceiling import CopyKernel, FlopsKernel
from ..gpu.morphology import GradedChain
from ..gpu.score import ScoreKernel
from ..gpu.silhouette import SilhouetteKernel
from ..gpu.timing import GpuTimer
from ..matching.refinement import perturbations
from ..matching.scorers import BoneScorer, PoseScorer
from ..reference import morphology as M
from ..reference.score import score_library
from ..reference.silhouette import render_labels
from ..segmentation import ArmInput, Status
from ..templates import ChainParams, ModelImageRenderer
from ..templates.library import TemplateLibrary
from .scene import SceneRenderer, procedural_motion

__all__ = ["run", "print_report", "compare", "timeit"]

# rough operation counts per unit of work, for the fraction of the ceiling
FLOPS_PER_RAY = 9 * 40  # 9 solids, ~40 flops per ray-solid test
OPS_PER_THIN_WORD_PASS = 100  # bit-sliced Zhang-Suen: ~100 integer ops decide 32 pixels
OPS_PER_GRADE_PIXEL = 2 * 10 + 21 * 5  # row distances, then the vertical minimum
OPS_PER_MAC = 2


def timeit(fn, *, warmup: int = 1, repeat: int = 5) -> dict:
    for _ in range(warmup):
        fn()
    t = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    t = np.array(t) * 1e3
    return {
        "median_ms": float(np.median(t)),
        "p10_ms": float(np.percentile(t, 10)),
        "p90_ms": float(np.percentile(t, 90)),
        "runs": len(t),
    }


def _cpu_name() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def metadata(gpu) -> dict:
    info = gpu.info
    return {
        "adapter": info.get("device"),
        "driver": info.get("description"),
        "backend": info.get("backend_type"),
        "adapter_type": info.get("adapter_type"),
        "timestamp_query": "timestamp-query" in gpu.adapter.features,
        "cpu": _cpu_name(),
        "threads": os.cpu_count(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "wgpu": wgpu.__version__,
        "opencv": cv2.__version__,
        "time": time.strftime("%Y-%m-%dT%H:%M:%S"),
    }


def run(
    *,
    size=(640, 480),
    poses: int = 64,
    candidates: int = 512,
    frames: int = 20,
    repeat: int = 5,
    quick: bool = False,
    views: int = 1,
    progress=print,
) -> dict:
    """Run every benchmark; returns the JSON-serialisable result.

    ``views`` > 1 also times ``match_frame`` on that many cameras (the rig ``RIG_OF_VIEWS[views]``, view 0 the
    one-view benchmark's camera and frames), under the result's ``views`` key, beside the one-view figures
    of the same run."""
    if quick:
        size, poses, candidates, frames, repeat = (160, 120), 8, 64, 3, 2
    gpu = get_gpu()
    rng = np.random.default_rng(0)  # drawn from in this order: the poses, the copy's data, the candidates
    out = {
        "meta": metadata(gpu),
        "params": {
            "size": list(size),
            "poses": poses,
            "candidates": candidates,
            "frames": frames,
            "repeat": repeat,
            "quick": quick,
        },
        "kernels": {},
    }
    cam = default_camera(size)
    body = ap.BodyModel()
    pose_rows = ap.PoseSet.default().poses[rng.choice(4796, poses, replace=False)]

    progress("ceilings...")
    out["ceiling"] = _ceilings(gpu, rng, repeat=repeat, quick=quick)
    table = _KernelTable(out["kernels"], out["ceiling"], GpuTimer(gpu) if gpu.has_timestamps else None, progress)
    progress("kernels...")
    _silhouette(table, gpu, cam, body, pose_rows, size, repeat=repeat)
    params, renderer = _thin_and_grade(table, gpu, cam, body, pose_rows, size, repeat=repeat)
    kern, inp = _score(table, gpu, cam, body, pose_rows, rng, candidates, repeat=repeat)
    _refinement_step(table, cam, body, params, renderer, kern, inp, pose_rows[0], repeat=repeat)
    progress("match_frame...")
    out["frame"] = _match_frame(cam, body, frames, table.timer, quick=quick, progress=progress)
    if views > 1:
        progress(f"match_frame, {views} views...")
        out["views"] = _match_frame_views(size, body, views, frames, out["frame"], progress=progress)
    return out


def _ceilings(gpu, rng, *, repeat: int, quick: bool) -> dict:
    """The adapter's f32 FMA rate (GFLOP/s) and storage-buffer copy bandwidth (GB/s), with their timings."""
    fk = FlopsKernel(gpu)
    n, iters = (4096, 64) if quick else (65536, 512)
    t = timeit(lambda: fk.run(n, iters), repeat=repeat)
    gflops = FlopsKernel.flops(n, iters) / (t["median_ms"] * 1e6)
    ck = CopyKernel(gpu)
    nv = (1 << 14) if quick else (1 << 22)  # 64 MiB
    ck.upload(rng.random((nv, 4), np.float32))
    tc = timeit(lambda: ck.run(nv, read=False), repeat=repeat)
    gbs = 2 * 16 * nv / (tc["median_ms"] * 1e6)
    return {"gflops": gflops, "bandwidth_gbs": gbs, "flops_timing": t, "copy_timing": tc}


def _ref_rate(fn, units) -> dict:
    """One timed call of a NumPy reference on ``units`` units of work."""
    t0 = time.perf_counter()
    fn()
    dt = time.perf_counter() - t0
    return {"seconds": dt, "units": units, "units_per_s": units / dt}


class _KernelTable:
    """The ``kernels`` rows of the result: each kernel's rate beside its NumPy reference's and the ceilings."""

    def __init__(self, rows: dict, ceiling: dict, timer: GpuTimer | None, progress: Callable[[str], None]) -> None:
        self.rows, self.timer, self.progress = rows, timer, progress
        self.gflops, self.gbs = ceiling["gflops"], ceiling["bandwidth_gbs"]

    def gpu_time(self, fn) -> dict | None:
        """GPU milliseconds per shader of one more call, from timestamp queries."""
        if self.timer is None:
            return None
        with self.timer:
            fn()
        return self.timer.milliseconds()

    def record(self, name, gpu_t, ref_t, units, unit, ops=None, bytes_=None, fn=None) -> None:
        row = {
            "gpu": gpu_t,
            "numpy": ref_t,
            "unit": unit,
            "units": units,
            "timestamps_ms": self.gpu_time(fn) if fn else None,
            "gpu_rate": units / (gpu_t["median_ms"] / 1e3),
            "numpy_rate": ref_t["units_per_s"],
            "speedup": (units / (gpu_t["median_ms"] / 1e3)) / ref_t["units_per_s"],
        }
        if ops is not None:
            row["fraction_of_flops_ceiling"] = ops / (gpu_t["median_ms"] / 1e3) / (self.gflops * 1e9)
        if bytes_ is not None:
            row["fraction_of_bandwidth"] = bytes_ / (gpu_t["median_ms"] / 1e3) / (self.gbs * 1e9)
        self.rows[name] = row
        self.progress(f"  {name}: {row['gpu_rate']:.4g} {unit}/s, {row['speedup']:.1f}x NumPy")


def _silhouette(table: _KernelTable, gpu, cam, body, pose_rows, size, *, repeat: int) -> None:
    """The silhouette kernel on full frames."""
    sk = SilhouetteKernel(gpu)
    w, h = size
    poses = len(pose_rows)
    sil = lambda: sk.render(cam, body, pose_rows, size=size)  # noqa: E731
    ts = timeit(sil, repeat=repeat)
    k_ref = max(1, poses // 16)
    table.record(
        "silhouette",
        ts,
        _ref_rate(lambda: render_labels(cam, body, pose_rows[:k_ref], size=size), k_ref * w * h),
        poses * w * h,
        "pixels",
        ops=poses * w * h * FLOPS_PER_RAY,
        fn=sil,
    )


def _thin_and_grade(table: _KernelTable, gpu, cam, body, pose_rows, size, *, repeat: int):
    """Dilate+thin, then grade, on rendered arm windows; returns the chain's parameters and the renderer."""
    w = size[0]
    poses = len(pose_rows)
    params = ChainParams.for_width(w)
    renderer = ModelImageRenderer(cam, body, params, gpu=gpu)
    win = renderer.windows(pose_rows, 0)
    ww, wh = (win[:, 2:] - win[:, :2]).max(axis=0)
    lab = render_labels(cam, body, pose_rows, size=(int(ww), int(wh)), offsets=win[:, :2]) == 1
    chain = GradedChain(gpu)
    t_thin = timeit(
        lambda: chain.run(lab, dilate_radius=params.dilate_radius, grade_radius=params.grade_radius, stop_after="thin"),
        repeat=repeat,
    )
    t_all = timeit(
        lambda: chain.run(lab, dilate_radius=params.dilate_radius, grade_radius=params.grade_radius), repeat=repeat
    )
    words = -(-int(ww) // 32) * int(wh) * poses
    skel = M.thin(M.dilate(lab, params.dilate_radius))
    k_ref = max(1, poses // 8)
    iters = 2 * 14  # sub-iterations to converge on arm windows (typical)
    table.record(
        "dilate+thin",
        t_thin,
        _ref_rate(lambda: M.thin(M.dilate(lab[:k_ref], params.dilate_radius)), k_ref),
        poses,
        "windows",
        ops=words * OPS_PER_THIN_WORD_PASS * iters,
        fn=lambda: chain.run(lab, dilate_radius=params.dilate_radius, grade_radius=params.grade_radius),
    )
    # grade alone: the whole chain minus dilate+thin (both end in a readback)
    t_grade = {k: max(t_all[k] - t_thin[k], 1e-6) if k.endswith("_ms") else t_all[k] for k in t_all}
    t_grade["p10_ms"], t_grade["p90_ms"] = sorted((t_grade["p10_ms"], t_grade["p90_ms"]))
    px = int(ww) * int(wh) * poses
    table.record(
        "grade",
        t_grade,
        _ref_rate(lambda: M.grade(skel[:k_ref], params.grade_radius), k_ref * int(ww) * int(wh)),
        px,
        "pixels",
        ops=px * OPS_PER_GRADE_PIXEL,
    )
    return params, renderer


def _score(table: _KernelTable, gpu, cam, body, pose_rows, rng, candidates: int, *, repeat: int):
    """Eq.(2) against a library of the poses, the input one of its own templates; returns the kernel and that input."""
    lib = TemplateLibrary.build(cam, body, ap.PoseSet(pose_rows), gpu=gpu)
    kern = ScoreKernel(lib, gpu)
    valid = np.flatnonzero(lib.valid & (lib.arm == 0))
    t0 = valid[0]
    inp = ArmInput(
        side=0,
        status=Status.FOUND,
        graded=lib.template(t0).copy(),
        bbox=tuple(int(v) for v in lib.bbox[t0]),
        sum_p2=float(lib.sum_m2[t0]),
    )
    kern.set_inputs([inp, None])
    cand = valid[rng.integers(0, len(valid), candidates)]
    x0 = np.maximum(lib.bbox[cand, 0], inp.bbox[0])
    x1 = np.minimum(lib.bbox[cand, 2], inp.bbox[2])
    y0 = np.maximum(lib.bbox[cand, 1], inp.bbox[1])
    y1 = np.minimum(lib.bbox[cand, 3], inp.bbox[3])
    macs = int(np.sum(np.clip(x1 - x0, 0, None) * np.clip(y1 - y0, 0, None)))
    tsc = timeit(lambda: kern.score(cand), repeat=repeat)
    k_ref = max(1, candidates // 8)
    table.record(
        "score eq.(2)",
        tsc,
        _ref_rate(lambda: score_library(inp.graded, inp.bbox, inp.sum_p2, lib, cand[:k_ref]), k_ref),
        candidates,
        "candidates",
        ops=macs * OPS_PER_MAC,
        bytes_=2 * macs,
        fn=lambda: kern.score(cand),
    )
    table.rows["score eq.(2)"]["macs_per_s"] = macs / (tsc["median_ms"] / 1e3)
    return kern, inp


def _refinement_step(table: _KernelTable, cam, body, params, renderer, kern, inp, p, *, repeat: int) -> None:
    """A refinement step: 32 perturbed poses of ``p`` rendered, graded and scored in one submit, then the same 32 as
    drawn bones (the default refinement model) in one dispatch."""
    scorer = PoseScorer(renderer, kern)
    scorer.set_inputs([inp, inp])
    batch = np.concatenate([perturbations(p, s, 0.1, 0.05, ap.JointLimits()) for s in (0, 1)])
    sides = np.repeat([0, 1], 16)
    trs = timeit(lambda: scorer.score(batch, sides), repeat=repeat)
    ref_scorer = PoseScorer(ModelImageRenderer(cam, body, params, backend="numpy"), None)
    ref_scorer.set_inputs([inp, inp])
    table.record(
        "refinement step (32 silhouettes)",
        trs,
        _ref_rate(lambda: ref_scorer.score(batch[:4], sides[:4]), 4 / 32),
        1,
        "steps",
        fn=lambda: scorer.score(batch, sides),
    )
    bones = BoneScorer(cam, body, params.grade_radius, kernel=kern)
    bones.set_inputs([inp, inp])
    ref_bones = BoneScorer(cam, body, params.grade_radius, backend="numpy")
    ref_bones.set_inputs([inp, inp])
    trb = timeit(lambda: bones.score(batch, sides), repeat=repeat)
    table.record(
        "refinement step (32 bones)",
        trb,
        _ref_rate(lambda: ref_bones.score(batch, sides), 1),
        1,
        "steps",
        fn=lambda: bones.score(batch, sides),
    )
    # the whole refinement of both arms (up to 5 iterations) in one submit (refine_loop.wgsl), against
    # the host's loop on the NumPy bones (refinement.refine)
    from ..matching import MatchConfig
    from ..matching.refinement import refine_bones

    cfg, limits = MatchConfig(), ap.JointLimits()
    start = p.copy()
    start[8:10] += 0.1  # off the input's pose: the loop has steps to take
    host_loop = lambda: refine_bones(ref_bones, start, [True, True], cfg, limits)  # noqa: E731
    loop = lambda: bones.refine_on_gpu(start, [True, True], cfg, limits)  # noqa: E731
    table.record("refinement loop (bones)", timeit(loop, repeat=repeat), _ref_rate(host_loop, 1), 1, "loops", fn=loop)


def _match_frame(cam, body, frames: int, timer: GpuTimer | None, *, quick: bool, progress) -> dict:
    """The whole ``match_frame`` per mode on a rendered clip: wgpu timed per frame (with the GPU's share where there
    are timestamps), NumPy over one or two frames."""
    scene = SceneRenderer(cam, body, noise_sigma=2.0, seed=1)
    imgs = [scene.render(q).frame for q in procedural_motion(frames, seed=3)]
    out = {}
    for name, kw in MODES.items():
        m = ap.Matcher(cam, body, **kw)
        m.set_background(scene.background)
        m.match_frame(imgs[0])
        out[name] = _frame_times(m, imgs)
        if timer is not None:
            out[name].update(_frame_gpu_share(m, imgs, timer))
        progress(f"  match_frame {name}: {out[name]['fps']:.1f} fps")
    n_np = 2 if not quick else 1
    for name, kw in {
        "numpy, refine+track": dict(refine=True, track=True),
        "numpy, no refinement": dict(refine=False, track=False),
    }.items():
        m = ap.Matcher(cam, body, backend="numpy", **kw)
        m.set_background(scene.background)
        t1 = time.perf_counter()
        for im in imgs[:n_np]:
            m.match_frame(im)
        out[name] = {"fps": n_np / (time.perf_counter() - t1)}
    return out


def _match_frame_views(size, body, views: int, frames: int, one_view: dict, *, progress) -> dict:
    """``match_frame`` on ``views`` cameras of a rig, per mode as :func:`_match_frame` times one camera: the same
    motion and seeds, so that view 0 sees the one-view benchmark's frames; each mode beside the one-view frame
    rate of the same run (``one_view_fps``) and their ratio."""
    from .multiview import MultiViewScene
    from .rigs import RIG_OF_VIEWS, rig

    the_rig = rig(RIG_OF_VIEWS[views], size)
    scene = MultiViewScene.capsules(the_rig.cameras, body, noise_sigma=2.0, seed=1)
    imgs = [scene.render(q).frames for q in procedural_motion(frames, seed=3)]
    out = {"rig": the_rig.name, "views": views, "cameras": np.round(the_rig.eyes, 3).tolist()}
    for name, kw in MODES.items():
        m = ap.Matcher(list(the_rig.cameras), body, **kw)
        m.set_background(scene.backgrounds)
        m.match_frame(imgs[0])
        out[name] = _frame_times(m, imgs)
        one = one_view[name]["fps"]
        out[name].update(one_view_fps=one, ratio_to_one_view=out[name]["fps"] / one)
        progress(f"  match_frame {name}, {views} views: {out[name]['fps']:.1f} fps (one view {one:.1f})")
    return out


# the modes match_frame is timed in: the default (refinement and tracking), refinement from the templates
# every frame (track=False, whose frame time varies most: issue 19 counts it on the mean), the best template
MODES = {
    "refine+track": dict(refine=True, track=True),
    "refine, no tracking": dict(refine=True, track=False),
    "no refinement": dict(refine=False, track=False),
}


def _frame_times(m, imgs) -> dict:
    """Wall-clock milliseconds per frame over ``imgs`` (median, mean, spread), the median of each stage the result
    times, and the GPU submits per frame (:func:`armpose_gpu.gpu.kernel.submits`: median and most)."""
    from ..gpu.kernel import submits

    times, stages, subs = [], {}, []
    for im in imgs:
        n0 = submits()
        t1 = time.perf_counter()
        r = m.match_frame(im)
        times.append((time.perf_counter() - t1) * 1e3)
        subs.append(submits() - n0)
        for k, v in r.timings.items():
            stages.setdefault(k, []).append(v)
    return {
        "fps": 1e3 / float(np.median(times)),
        "median_ms": float(np.median(times)),
        "mean_ms": float(np.mean(times)),
        "fps_of_mean": 1e3 / float(np.mean(times)),
        "p10_ms": float(np.percentile(times, 10)),
        "p90_ms": float(np.percentile(times, 90)),
        "submits_per_frame": {"median": float(np.median(subs)), "mean": float(np.mean(subs)), "max": int(max(subs))},
        "stages_ms": {k: float(np.median(v)) for k, v in stages.items()},
    }


def _frame_gpu_share(m, imgs, timer: GpuTimer) -> dict:
    """Frames with every dispatch timestamped: GPU time per shader; the rest is host work (segmentation on the CPU,
    packing, uploads, submits, readbacks, Python)."""
    per = []
    for im in imgs[: min(5, len(imgs))]:
        with timer:
            t1 = time.perf_counter()
            m.match_frame(im)
            wall = (time.perf_counter() - t1) * 1e3
        per.append((wall, timer.milliseconds(), len(timer.labels)))
    gpu_ms = {k: float(np.median([p[1].get(k, 0.0) for p in per])) for k in set().union(*[p[1] for p in per])}
    wall = float(np.median([p[0] for p in per]))
    return {
        "gpu_ms_per_shader": gpu_ms,
        "dispatches": int(np.median([p[2] for p in per])),
        "host_and_overhead_ms": max(wall - sum(gpu_ms.values()), 0.0),
    }


def print_report(res: dict) -> None:
    m = res["meta"]
    c = res["ceiling"]
    print(
        f"adapter {m['adapter']} ({m['driver']}, {m['backend']}); CPU {m['cpu']}, {m['threads']} threads; "
        f"timestamp queries: {'yes' if m['timestamp_query'] else 'no (wall clock only)'}"
    )
    print(f"ceiling: {c['gflops']:.1f} GFLOP/s (f32 FMA), {c['bandwidth_gbs']:.1f} GB/s (storage copy)")
    print(
        f"{'kernel':28s} {'GPU median':>11s} {'p10-p90':>15s} {'rate':>14s} {'NumPy rate':>12s} {'speed-up':>8s} "
        f"{'of FLOP/s':>9s} {'of GB/s':>8s}"
    )
    for name, k in res["kernels"].items():
        g = k["gpu"]
        frac = k.get("fraction_of_flops_ceiling")
        bw = k.get("fraction_of_bandwidth")
        print(
            f"{name:28s} {g['median_ms']:9.2f} ms {g['p10_ms']:6.2f}-{g['p90_ms']:6.2f} ms "
            f"{k['gpu_rate']:10.4g} {k['unit'][:3]}/s {k['numpy_rate']:10.4g}/s {k['speedup']:7.1f}x "
            f"{'' if frac is None else f'{frac:8.1%}':>9s} {'' if bw is None else f'{bw:7.1%}':>8s}"
        )
    stamps = {name: k["timestamps_ms"] for name, k in res["kernels"].items() if k.get("timestamps_ms")}
    if stamps:
        print("GPU time from timestamp queries (one call, ms per shader):")
        for name, d in stamps.items():
            print(f"  {name:26s} " + ", ".join(f"{s} {v:.2f}" for s, v in d.items()))
    print("match_frame:")
    for name, f in res["frame"].items():
        line = f"  {name:24s} {f['fps']:6.1f} fps"
        if "median_ms" in f:
            line += f"  ({f['median_ms']:.1f} ms median, p10-p90 {f['p10_ms']:.1f}-{f['p90_ms']:.1f}"
            if "mean_ms" in f:
                sub = f["submits_per_frame"]
                line += (
                    f"; mean {f['mean_ms']:.1f} ms = {f['fps_of_mean']:.1f} fps; "
                    f"submits per frame {sub['median']:.0f} median, {sub['max']} at most"
                )
            line += ")"
        print(line)
    mv = res.get("views")
    if mv:
        print(f"match_frame, {mv['views']} views (rig {mv['rig']}), beside one view of this run:")
        for name in MODES:
            f = mv[name]
            print(
                f"  {name:24s} {f['fps']:6.1f} fps  ({f['median_ms']:.1f} ms median, p10-p90 "
                f"{f['p10_ms']:.1f}-{f['p90_ms']:.1f}; submits per frame {f['submits_per_frame']['median']:.0f} "
                f"median); one view {f['one_view_fps']:.1f} fps: {f['ratio_to_one_view']:.2f}x"
            )
    for name, f in res["frame"].items():
        if "stages_ms" not in f:
            continue
        print(f"frame budget ({name}, median ms): " + ", ".join(f"{k[:-3]} {v:.1f}" for k, v in f["stages_ms"].items()))
        if "gpu_ms_per_shader" in f:
            gpu = ", ".join(f"{k} {v:.1f}" for k, v in sorted(f["gpu_ms_per_shader"].items(), key=lambda kv: -kv[1]))
            print(
                f"  GPU by timestamps ({f['dispatches']} dispatches): {gpu}; "
                f"host, uploads, submits, readbacks and Python: {f['host_and_overhead_ms']:.1f}"
            )


def _read_run(path: str) -> dict:
    data = read_json(path, "benchmark result", "; write one with `armpose-gpu bench --json FILE`")
    if not isinstance(data, dict) or not {"meta", "kernels", "frame"} <= set(data):
        raise ValueError(f"{path} is not a result of `armpose-gpu bench --json` (it needs meta, kernels and frame)")
    return data


def compare(a_path: str, b_path: str) -> None:
    a = _read_run(a_path)
    b = _read_run(b_path)
    try:
        _print_comparison(a, b)
    except (KeyError, TypeError, ValueError, ZeroDivisionError, AttributeError) as exc:
        raise ValueError(
            f"{a_path} and {b_path} are not two results of `armpose-gpu bench --json` ({type(exc).__name__}: {exc})"
        ) from None


def _print_comparison(a: dict, b: dict) -> None:
    lines = [
        f"A: {a['meta']['adapter']} {a['meta']['time']}   B: {b['meta']['adapter']} {b['meta']['time']}",
        f"{'':28s} {'A':>12s} {'B':>12s} {'B/A':>7s}",
    ]
    for name in a["kernels"]:
        if name in b["kernels"]:
            ra, rb = float(a["kernels"][name]["gpu_rate"]), float(b["kernels"][name]["gpu_rate"])
            lines.append(f"{name:28s} {ra:12.4g} {rb:12.4g} {rb / ra:6.2f}x")
    for name in a["frame"]:
        if name in b["frame"]:
            fa, fb = float(a["frame"][name]["fps"]), float(b["frame"][name]["fps"])
            lines.append(f"match_frame {name:16s} {fa:9.1f} fps {fb:9.1f} fps {fb / fa:6.2f}x")
    va, vb = a.get("views"), b.get("views")
    if va and vb and va.get("views") == vb.get("views"):
        for name in [m for m in MODES if m in va and m in vb]:  # a run before a mode was added lacks it
            fa, fb = float(va[name]["fps"]), float(vb[name]["fps"])
            label = f"{va['views']} views {name}"
            lines.append(f"match_frame {label:16s} {fa:9.1f} fps {fb:9.1f} fps {fb / fa:6.2f}x")
    print("\n".join(lines))  # printed once every number has been read
