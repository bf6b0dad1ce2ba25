"""Files written so that an interruption never leaves one half-written under its name.

Each file goes to a temporary file in its target folder (so that the final
rename stays on one file system and is atomic), is flushed and fsync'ed, and
only then is renamed into place; on any failure, KeyboardInterrupt included,
the temporary files are removed and the files already in place are untouched.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

__all__ = ["TempFile", "atomic_write_bytes", "atomic_write_files", "renamed_into_place"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


class TempFile:
    """A temporary file beside ``path`` with the usual mode, fsync'ed when done; unlinked on failure."""

    def __init__(self, path: Path):
        self.path = path
        fd, self.name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
        self.file = os.fdopen(fd, "wb")

    def finish(self) -> None:
        os.fchmod(self.file.fileno(), 0o666 & ~_umask())  # mkstemp makes 0600; give the usual mode
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()

    def discard(self) -> None:
        self.file.close()
        try:
            os.unlink(self.name)
        except FileNotFoundError:  # already renamed into place
            pass


@contextlib.contextmanager
def renamed_into_place() -> Iterator[list[TempFile]]:
    """Collect complete temporary files; rename them into place in order, or discard them all."""
    temps: list[TempFile] = []
    try:
        yield temps
        for temp in temps:
            os.replace(temp.name, temp.path)
    except BaseException:
        for temp in temps:
            temp.discard()
        raise


def atomic_write_files(files: dict[Path, bytes]) -> None:
    """Write several files so that an interruption leaves none of them half-written.

    Every file goes to a temporary file in its target folder first; only when
    all are complete are they renamed into place, in the order given.
    """
    with renamed_into_place() as temps:
        for path, data in files.items():
            temps.append(TempFile(Path(path)))
            temps[-1].file.write(data)
            temps[-1].finish()


def atomic_write_bytes(path: str | Path, data: bytes) -> Path:
    """Write data to path through a temporary file in the same folder and a rename."""
    path = Path(path)
    atomic_write_files({path: data})
    return path
