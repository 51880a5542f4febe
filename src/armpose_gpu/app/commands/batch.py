"""`armpose-gpu batch`: every session of a manifest, matched in chunks on Ray workers (docs/batch.md)."""

from __future__ import annotations

import sys
from pathlib import Path

from .common import (
    CliError,
    add_command,
    allow_partial_option,
    count,
    matcher_options,
    matching_options,
    positive_int,
    smoothing_options,
)


def cmd_batch(args) -> int:
    from ...batch.chunks import STATE_DIR
    from ...batch.manifest import ManifestError, load_manifest

    try:
        import ray  # noqa: F401
    except ImportError:
        raise CliError(
            "armpose-gpu batch runs on Ray, which is not installed: pip install 'armpose-gpu[batch]' (or ray)"
        ) from None
    try:
        sessions = load_manifest(args.manifest)
    except ManifestError as exc:
        raise CliError(str(exc)) from None
    out = Path(args.out)
    _check_out(out, sessions, args.force, STATE_DIR)
    from ...batch.job import BatchJob
    from ..progress import ProgressBar, end_line

    smooth = {"min_cutoff": args.smooth_cutoff, "beta": args.smooth_beta} if args.smooth else None
    job = BatchJob(
        sessions,
        out,
        matcher_options(args),
        chunk_frames=args.chunk_frames,
        warmup=args.warmup,
        retries=args.retries,
        smooth=smooth,
        allow_partial=args.allow_partial,
        progress=ProgressBar("batch", "frames"),
        log=lambda text: (end_line(), print(text, file=sys.stderr)),
    )
    try:
        report = job.run(workers=args.workers, address=args.address)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    end_line()
    return _print_report(report, out)


def _check_out(out: Path, sessions: list, force: bool, state_dir: str) -> None:
    """OUT: a folder of an earlier batch job (resumed), a new or empty one, or, with --force, any folder.
    No session's input may be one of the files the job writes."""
    from ...batch.job import OUTPUT_FILES

    if out.exists() and not out.is_dir():
        raise CliError(f"-o {out} exists and is not a folder; choose another -o")
    if out.exists() and any(out.iterdir()) and not (out / state_dir).is_dir() and not force:
        raise CliError(
            f"-o {out} is not empty and holds no earlier batch job to resume; choose another -o, or pass --force "
            "to write the sessions' outputs there (replacing only the files a batch job writes)"
        )
    written = {(out / s.name / f).resolve() for s in sessions for f in OUTPUT_FILES.values()}
    for s in sessions:
        for p in [*s.videos, *s.cameras, *s.backgrounds, s.body, *([s.poses] if s.poses else [])]:
            if Path(p).resolve() in written:
                raise CliError(f"session {s.name!r}: its input {p} is a file the job writes; choose another -o")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create the output folder {out}: {exc.strerror}") from None


def _print_report(report: dict, out: Path) -> int:
    failed = [s for s in report["sessions"] if s["status"] == "failed"]
    for s in report["sessions"]:
        how = {"done": "written", "done before": "written by an earlier run", "failed": "FAILED"}.get(
            s["status"], s["status"]
        )
        line = (
            f"  {s['name']}: {how}, {s['frames']} frames; chunks: {s['chunks']} "
            f"({s['computed']} matched now, {s['reused']} done before, {s['fixups']} joined by a fix-up)"
        )
        if s["error"]:
            line += f"\n    error: {s['error']}"
        if s["warning"]:
            line += f"\n    warning: {s['warning']}"
        print(line)
    rate = report["frames_per_second"]
    lost = report["workers_lost"]
    print(
        f"{len(report['sessions']) - len(failed)} of {len(report['sessions'])} sessions written to {out} in "
        f"{report['seconds']:.1f} s"
        + (f" ({rate:.1f} frames/s)" if rate else "")
        + (f"; {lost} worker{'s' * (lost != 1)} lost and replaced, their chunks redone" if lost else "")
    )
    print(f"report: {out / 'batch-report.json'}")
    if failed:
        print(
            f"armpose-gpu batch: error: {len(failed)} session{'s' * (len(failed) != 1)} failed "
            f"({', '.join(s['name'] for s in failed)}); rerun the same command to retry them, the finished chunks "
            "are kept",
            file=sys.stderr,
        )
        return 1
    return 0


def add_batch(sub) -> None:
    c = add_command(
        sub,
        "batch",
        "estimate arm poses in an archive of recordings, on a local Ray or a cluster",
        "Matches every session of a manifest (JSON or CSV: each session's videos, one per camera, their camera\n"
        "files, backgrounds and body file; see docs/batch.md) and writes OUT/<session>/poses.jsonl, angles.csv\n"
        "and arms.bvh, as `armpose-gpu run` writes them. Videos are cut into chunks with a warm-up before each,\n"
        "matched on Ray workers (one Matcher each) and joined so that the results are exactly those of one run\n"
        "through each video. A rerun with the same -o skips the chunks already done; a worker that dies is\n"
        "replaced and its chunk redone; a chunk that fails is retried, then its session is reported.",
        "  armpose-gpu batch sessions.json -o results/\n"
        "  armpose-gpu batch sessions.csv -o results/ --workers 2 --chunk-frames 300\n"
        "  ray start --head && armpose-gpu batch sessions.json -o results/ --address auto",
    )
    c.add_argument("manifest", help="sessions.json or sessions.csv (schema in docs/batch.md)")
    c.add_argument("-o", "--out", required=True, help="output folder (resumed when it holds an earlier job)")
    c.add_argument(
        "--address",
        help="join a running Ray cluster (ray start --head prints its address; 'auto' finds a local one); "
        "default: start a local Ray for this job",
    )
    c.add_argument(
        "--workers", type=positive_int, help="Ray workers, each with one Matcher (default: one per CPU of the cluster)"
    )
    c.add_argument("--chunk-frames", type=positive_int, default=600, help="frames per chunk")
    c.add_argument(
        "--warmup", type=count, default=30, help="frames matched before each chunk so that tracking is under way"
    )
    c.add_argument("--retries", type=count, default=2, help="times a chunk that fails is tried again")
    smoothing_options(c, "One Euro filter the estimates before writing them (as run)")
    allow_partial_option(c)
    c.add_argument("--force", action="store_true", help="write into an -o folder that holds other files")
    matching_options(c)
    c.set_defaults(func=cmd_batch)
