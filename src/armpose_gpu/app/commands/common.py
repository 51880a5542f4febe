"""What the commands share: the user error, the parser and its help formatter, the argument types, the options
several commands take, and the check of a command's outputs before it starts."""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np


class CliError(Exception):
    """A user error: printed as one line, exit status 2."""


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Descriptions and examples as written; every option's default shown (unless its help says it)."""

    def _get_help_string(self, action):
        text = action.help or ""
        if "default" in text or action.default in (None, False, argparse.SUPPRESS) or not action.option_strings:
            return text
        return text + " (default: %(default)s)"


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage error on one line (with where to look) and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def add_command(sub, name: str, help: str, description: str, examples: str) -> argparse.ArgumentParser:
    """A subcommand with its description, examples and --debug."""
    c = sub.add_parser(
        name, help=help, description=description, epilog="examples:\n" + examples, formatter_class=HelpFormatter
    )
    c.add_argument(
        "--debug", action="store_true", help="show the Python traceback of an error (also ARMPOSE_GPU_DEBUG=1)"
    )
    return c


# -- argument types: each refuses a bad value with a message that names the range ----------------------------------
def number(kind, *, low=None, high=None, low_open=False, what=""):
    """An argparse type: a finite ``kind`` (int or float) in [low, high] (``low_open``: above low)."""

    def parse(text: str):
        try:
            v = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"expected {'an integer' if kind is int else 'a number'}{what}, got {text!r}"
            ) from None
        if kind is float and not np.isfinite(v):
            raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
        if low is not None and (v <= low if low_open else v < low):
            raise argparse.ArgumentTypeError(f"must be {'above' if low_open else 'at least'} {low}{what}, got {text!r}")
        if high is not None and v > high:
            raise argparse.ArgumentTypeError(f"must be at most {high}{what}, got {text!r}")
        return v

    parse.__name__ = kind.__name__  # argparse names the type in its messages
    return parse


positive_int = number(int, low=1)
count = number(int, low=0)
positive_float = number(float, low=0, low_open=True)
nonnegative_float = number(float, low=0)
width_px = number(int, low=64, high=8192, what=" pixels")
port_number = number(int, low=0, high=65535)
frame_rate = number(float, low=0, low_open=True, high=1000.0, what=" frames/s")
cutoff_hz = number(float, low=0, low_open=True, high=1000.0, what=" Hz")
beta = number(float, low=0, high=1000.0)


def frame_size(text: str) -> tuple[int, int]:
    """An argparse type: WIDTHxHEIGHT, from 128x96 to 8192x8192."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    if w < 128 or h < 96 or w > 8192 or h > 8192:
        raise argparse.ArgumentTypeError(f"size must be from 128x96 to 8192x8192, got {text!r}")
    return w, h


# -- options several commands take ----------------------------------------------------------------------------------
FORCE_HELP = "replace existing output files (only when the command succeeds; never one of its inputs)"
WIDTH_HELP = (
    "working width in pixels: frames, templates and the template library are processed at this width, "
    "or at the frame's own width if it is smaller (default: 640)"
)


def matching_options(p) -> None:
    """The options of the commands that match frames (run, demo, serve)."""
    p.add_argument("--no-refine", action="store_true", help="best template only (no section-2.6 refinement)")
    p.add_argument("--no-track", action="store_true", help="full search on every frame")
    p.add_argument(
        "--refine-model",
        choices=("bone", "silhouette"),
        default="bone",
        help="refinement's model images: drawn bones (fast) or rendered silhouettes (6x slower)",
    )
    p.add_argument(
        "--skin-model",
        choices=("colour", "brightness"),
        default="colour",
        help="skin told from the clothes by colour (any shirt, any skin tone), or the paper's brightness "
        "threshold (a black shirt and light skin; 3 ms faster); docs/segmentation.md",
    )
    library_options(p)


def smoothing_options(p, smooth_help: str) -> None:
    """--smooth (with ``smooth_help``) and the One Euro filter's --smooth-cutoff and --smooth-beta."""
    p.add_argument("--smooth", action="store_true", help=smooth_help)
    p.add_argument("--smooth-cutoff", type=cutoff_hz, default=1.0, help="One Euro min cut-off in Hz")
    p.add_argument("--smooth-beta", type=beta, default=0.05, help="One Euro speed coefficient")


def allow_partial_option(p) -> None:
    """--allow-partial: keep the frames of a video that decodes to fewer than its container lists."""
    p.add_argument(
        "--allow-partial",
        action="store_true",
        help="keep the results of a video that decodes to fewer frames than its container lists",
    )


def library_options(p) -> None:
    """Where the template library is built and kept (build-library and every command that matches)."""
    p.add_argument("--width", type=width_px, default=640, help=WIDTH_HELP)
    p.add_argument(
        "--cache-dir", help="where template libraries are kept (default: ~/.cache/armpose-gpu or $ARMPOSE_GPU_CACHE)"
    )


def match_config(args):
    """The :class:`MatchConfig` of :func:`matching_options`' options."""
    from ...matching.config import MatchConfig

    return MatchConfig(refine_model=args.refine_model)


def matcher_options(args) -> dict:
    """The Matcher's keyword arguments that :func:`matching_options`' options describe."""
    from ...segmentation import SegmentationConfig

    return {
        "refine": not args.no_refine,
        "track": not args.no_track,
        "config": match_config(args),
        "segmentation": SegmentationConfig.paper() if args.skin_model == "brightness" else SegmentationConfig(),
        "working_width": args.width,
        "cache_dir": args.cache_dir,
    }


def matcher_of(args, camera, body, poses=None, progress=None):
    """The Matcher that :func:`matching_options`' options describe, for ``camera`` (a Camera, or a
    list with one per view): what ``run``, ``demo``, ``serve`` and ``batch``'s workers match with."""
    from ...matching.matcher import Matcher

    return Matcher(camera, body, poses=poses, progress=progress, **matcher_options(args))


# -- outputs, checked before any work --------------------------------------------------------------------------------
def prepare_output_dir(path: Path, force: bool, command: str = "the command") -> None:
    """An output folder: created if missing; refused if it is a file, not writable, or not empty without ``force``."""
    if path.exists() and not path.is_dir():
        raise CliError(f"{path} exists and is not a folder; choose another --out")
    if path.exists() and any(path.iterdir()) and not force:
        raise CliError(
            f"{path} is not empty; choose another --out, or pass --force to overwrite the files {command} writes there"
        )
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CliError(f"cannot create the output folder {path}: {exc.strerror}") from None
    if not os.access(path, os.W_OK):
        raise CliError(f"the output folder {path} is not writable; choose another --out")


def no_repeats(option: str, paths) -> None:
    """Refuse the same input file given twice (it would count twice: frames of a clip, photos of a placement)."""
    seen = {}
    for p in paths:
        key = Path(p).resolve()
        if key in seen:
            raise CliError(f"{option}: {p} is given twice (also as {seen[key]}); give each file once")
        seen[key] = p


def output_paths(args, outputs: dict, inputs=(), videos=()) -> dict:
    """The command's outputs checked before any work (see :mod:`armpose_gpu.app.outputs`): option -> Path or None."""
    from ..outputs import plan_outputs

    planned = plan_outputs(outputs, inputs=inputs, force=getattr(args, "force", False), videos=videos)
    return {k: (v.path if v is not None else None) for k, v in planned.items()}
