"""The ``armpose-gpu`` command line: the parser of every sub-command, and how an error ends a command.

Each sub-command's options and work live in :mod:`.commands` (a module per
thing the user does); this module lists them in the order ``--help`` shows,
and turns what a command raises into one line and an exit status.
"""

from __future__ import annotations

import argparse
import sys

from .commands import adapter, batch, body, calibrate, library, run, serve
from .commands.common import CliError, HelpFormatter, Parser

__all__ = ["main"]

# in the order of `armpose-gpu --help`
COMMANDS = (
    run.add_demo,
    run.add_run,
    batch.add_batch,
    library.add_poses,
    library.add_build_library,
    body.add_fit_body,
    calibrate.add_calibration_target,
    calibrate.add_calibrate,
    calibrate.add_cameras,
    adapter.add_bench,
    serve.add_serve,
    adapter.add_info,
)


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="armpose-gpu",
        description="Arm pose estimation by GPU template matching.",
        formatter_class=HelpFormatter,
        epilog="Run `armpose-gpu COMMAND --help` for a command's options and examples.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)
    for add in COMMANDS:
        add(sub)
    return p


class _Terminated(KeyboardInterrupt):
    """SIGTERM, raised like Ctrl-C so that every ``finally`` runs: a run discards its temporary outputs,
    serve stops as on Ctrl-C and keeps its recordings."""


def _on_sigterm(signum, frame):
    raise _Terminated()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text


def main(argv: list[str] | None = None) -> int:
    """The command line; returns the exit status: 0 done, 2 a user error (one line on stderr), 1 an internal error."""
    import os

    from ..camera.calibration import CalibrationError
    from ..gpu.device import GPUUnavailableError
    from .progress import end_line

    try:
        args = build_parser().parse_args(argv)
    except SystemExit as exc:  # --help (0) or a usage error, already printed on one line (2)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    debug = getattr(args, "debug", False) or os.environ.get("ARMPOSE_GPU_DEBUG") == "1"
    import signal
    import threading

    previous = None
    if threading.current_thread() is threading.main_thread() and signal.getsignal(signal.SIGTERM) == signal.SIG_DFL:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    try:
        return args.func(args)
    except (CliError, ValueError, CalibrationError, GPUUnavailableError, OSError) as exc:
        end_line()
        if debug:
            raise
        if isinstance(exc, OSError) and exc.filename is not None:
            msg = f"{exc.filename}: {exc.strerror or _one_line(exc)}"
        else:
            msg = _one_line(exc)
        print(f"armpose-gpu: error: {msg}", file=sys.stderr)
        return 2
    except _Terminated:
        end_line()
        print("armpose-gpu: terminated (SIGTERM)", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        end_line()
        print("armpose-gpu: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a bug: one line, the traceback with --debug
        end_line()
        if debug:
            raise
        print(
            f"armpose-gpu: internal error: {type(exc).__name__}: {_one_line(exc)} "
            "(rerun with --debug for the traceback, and please report it)",
            file=sys.stderr,
        )
        return 1
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
