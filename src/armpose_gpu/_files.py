"""Files written whole or not at all: a temporary file beside the target, renamed into place on success.

The library (the template cache) and the commands (``app/outputs.py``) write
through :class:`OutputFile`, so a failed or interrupted write leaves the
previous file as it was and no partial file behind.
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

__all__ = ["OutputFile", "write_text_atomic"]


@dataclass
class OutputFile:
    """A file to write: ``path`` is the target, :attr:`temp` is where it is written until :meth:`commit`.

    As a context manager it yields the temporary path, commits when the block
    ends normally and discards the temporary file when it raises::

        with OutputFile(path) as temp:
            np.savez_compressed(temp, ...)
    """

    path: Path
    option: str = "output"
    temp: Path | None = None

    def open_temp(self) -> Path:
        """Create the temporary file beside the target (same suffix, so writers pick the same format)."""
        if self.temp is None:
            fd, name = tempfile.mkstemp(
                prefix=f".{self.path.name}.", suffix=f".partial{self.path.suffix}", dir=self.path.parent
            )
            os.close(fd)
            self.temp = Path(name)
        return self.temp

    def commit(self) -> None:
        """Move the finished temporary file onto the target (replacing it)."""
        if self.temp is not None and self.temp.exists():
            # mkstemp makes the file private (0600): give it the mode the target had, or the umask's default
            try:
                mode = self.path.stat().st_mode & 0o7777
            except FileNotFoundError:
                umask = os.umask(0)
                os.umask(umask)
                mode = 0o666 & ~umask
            os.chmod(self.temp, mode)
            os.replace(self.temp, self.path)
        self.temp = None

    def __enter__(self) -> Path:
        return self.open_temp()

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.commit()
        self.discard()

    def discard(self) -> None:
        """Remove the temporary file: the target keeps what it held before."""
        if self.temp is not None:
            self.temp.unlink(missing_ok=True)
        self.temp = None


def write_text_atomic(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file beside it and a rename."""
    with OutputFile(Path(path)) as temp:
        temp.write_text(text)
