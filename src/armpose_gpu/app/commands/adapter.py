"""`armpose-gpu info` and `armpose-gpu bench`: the wgpu adapter in use, and how fast the kernels run on it."""

from __future__ import annotations

import json
import sys

from .common import FORCE_HELP, add_command, frame_size, number, output_paths, positive_int


def cmd_bench(args) -> int:
    from ...eval.bench import compare, print_report, run
    from ..outputs import write_text_atomic

    if args.compare:
        compare(*args.compare)
        return 0
    out = output_paths(args, {"--json": args.json})["--json"]
    res = run(
        size=args.size,
        poses=args.batch,
        candidates=args.candidates,
        frames=args.frames,
        repeat=args.repeat,
        quick=args.quick,
        views=args.views,
        progress=lambda m: print(m, file=sys.stderr),
    )
    print_report(res)
    if out:
        write_text_atomic(out, json.dumps(res, indent=2) + "\n")
        print(f"json: {out}")
    return 0


def add_bench(sub) -> None:
    c = add_command(
        sub,
        "bench",
        "time every kernel and match_frame against NumPy and the adapter's ceilings",
        "Times each WGSL kernel against its NumPy reference and match_frame per mode, with the adapter's\n"
        "copy and arithmetic ceilings; medians of --repeat runs after a warm-up (docs/benchmarks.md).",
        "  armpose-gpu bench --quick\n  armpose-gpu bench --json today.json\n  armpose-gpu bench --views 2\n"
        "  armpose-gpu bench --compare before.json today.json",
    )
    c.add_argument("--size", type=frame_size, default="640x480", help="working resolution WIDTHxHEIGHT")
    c.add_argument("--batch", type=positive_int, default=64, help="poses per batch for the render and chain kernels")
    c.add_argument("--candidates", type=positive_int, default=512, help="candidates for the eq.(2) kernel")
    c.add_argument("--frames", type=positive_int, default=20, help="frames for match_frame")
    c.add_argument("--repeat", type=positive_int, default=5, help="timed repetitions per kernel (after one warm-up)")
    c.add_argument("--quick", action="store_true", help="tiny sizes: a smoke test (seconds)")
    c.add_argument(
        "--views",
        type=number(int, low=1, high=3),
        default=1,
        help="also time match_frame on 2 or 3 cameras (rigs front+45, three), beside one view of the same run",
    )
    c.add_argument("--json", help="also write the results as JSON")
    c.add_argument(
        "--compare", nargs=2, metavar=("A.json", "B.json"), help="print the ratios between two runs (runs nothing)"
    )
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    c.set_defaults(func=cmd_bench)


def cmd_info(args) -> int:
    from ...gpu.device import print_info

    print_info()
    return 0


def add_info(sub) -> None:
    c = add_command(
        sub,
        "info",
        "print the wgpu adapter in use",
        "Prints the wgpu adapter the kernels run on (ARMPOSE_GPU_ADAPTER picks one by name), or how to\n"
        "install Mesa's software Vulkan driver when there is none.",
        "  armpose-gpu info\n  ARMPOSE_GPU_ADAPTER=llvmpipe armpose-gpu info",
    )
    c.set_defaults(func=cmd_info)
