"""`armpose-gpu fit-body`: the subject's body (shoulders, link lengths, radii, head) fitted to a video."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from .common import FORCE_HELP, CliError, add_command, library_options, output_paths, positive_int


def cmd_fit_body(args) -> int:
    from ...bodyfit import BodyFitter
    from ...camera.camera import Camera
    from ...model.body import BodyModel
    from ..outputs import OutputFile
    from ..progress import ProgressBar
    from ..video import FrameSource, read_image
    from .common import no_repeats
    from .run import _open_paired, _view_sizes

    videos, camera_paths, background_paths = args.video, args.camera, args.background
    if not len(videos) == len(camera_paths) == len(background_paths):
        raise CliError(
            "the videos, --camera and --background pair up in order, one of each per camera: got "
            f"{len(videos)} video{'s' * (len(videos) != 1)}, {len(camera_paths)} --camera and "
            f"{len(background_paths)} --background; pass as many of each"
        )
    no_repeats("video", videos)
    no_repeats("--camera", camera_paths)
    if Path(args.out).suffix.lower() != ".json":
        raise CliError(f"-o {args.out}: the body is written as JSON; give a name such as body.json")
    inputs = [*videos, *camera_paths, *background_paths, args.initial]
    out = output_paths(args, {"-o": args.out, "--report": args.report}, inputs=inputs)
    cameras = [Camera.load(p) for p in camera_paths]
    initial = BodyModel.load(args.initial) if args.initial else BodyModel()
    backgrounds = [read_image(p) for p in background_paths]
    sizes = _view_sizes(cameras, camera_paths, backgrounds, background_paths)
    if len(videos) == 1:
        source = FrameSource(videos[0])
    else:
        source = _open_paired(videos, None, sizes, camera_paths)
    bars = {}

    def progress(stage: str, done: int, total: int) -> None:
        if stage not in bars:
            bars[stage] = ProgressBar(stage, "frames" if stage == "matching" else "rounds")
        bars[stage](done, total)

    one = len(cameras) == 1
    fitter = BodyFitter(
        cameras[0] if one else cameras,
        backgrounds[0] if one else backgrounds,
        initial,
        frames=args.frames,
        progress=progress,
        working_width=args.width,
        cache_dir=args.cache_dir,
    )
    try:
        report = fitter.fit(source)
    finally:
        source.close()
    print(report.table())
    print(
        f"{len(report.frames_used)} of {report.frames_given} frames used "
        f"(frames {', '.join(map(str, report.frames_used))}); "
        f"mean eq.(2) per arm {report.score_before:.3f} with the initial body, {report.score_after:.3f} fitted; "
        f"{report.seconds['total']:.1f} s"
    )
    with OutputFile(out["-o"]) as temp:
        report.body.save(temp)
    print(f"body: {out['-o']}")
    if out["--report"] is not None:
        with OutputFile(out["--report"]) as temp:
            Path(temp).write_text(json.dumps(report.to_dict(), indent=2) + "\n")
        print(f"report: {out['--report']}")
    print(
        "the first run with this body builds its template library (about 15 s at 640x480); "
        "`armpose-gpu build-library --body " + str(out["-o"]) + "` does it ahead",
        file=sys.stderr,
    )
    return 0


def add_fit_body(sub) -> None:
    c = add_command(
        sub,
        "fit-body",
        "fit the subject's body (shoulders, arm lengths, radii) to a video",
        "Matches the video with the initial body, picks the most varied frames where an arm is seen whole,\n"
        "and fits the shoulders' width and height, the upper-arm, forearm, hand and sleeve lengths (by the\n"
        "eq.(2) score), the radii and the head (by the regions' widths). Record the guided sequence of\n"
        "docs/body-fit.md: about 5 s of T-pose, forearms up, arms forward, elbows bent, arms up.\n"
        "With several cameras pass one video, --camera and --background per camera, in order.",
        "  armpose-gpu fit-body moves.mp4 --camera camera.json --background bg.png -o body.json\n"
        "  armpose-gpu fit-body a.mp4 b.mp4 --camera a.json --camera b.json --background a.png --background b.png "
        "-o body.json --report fit.json",
    )
    c.add_argument("video", nargs="+", help="the guided sequence: a video file (one per camera)")
    c.add_argument("--camera", action="append", required=True, help="camera.json (one per video, in order)")
    c.add_argument("--background", action="append", required=True, help="the scene without the subject (one per video)")
    c.add_argument("-o", "--out", required=True, help="the fitted body.json")
    c.add_argument("--initial", help="body.json to start from (default: adult defaults)")
    c.add_argument("--report", help="also write the fit's report (each parameter, its change and uncertainty) as JSON")
    c.add_argument("--frames", type=positive_int, default=16, help="frames the fit uses, chosen by diversity (>= 4)")
    library_options(c)
    c.add_argument("--force", action="store_true", help=FORCE_HELP)
    c.set_defaults(func=cmd_fit_body)
