"""Writing output files safely: atomically, never through a link, never beside a user's files.

Every file pbds writes (figures, trajectories, pages, JSON, videos) goes through
:func:`atomic_path`: the content is written to a fresh temporary file in the target's folder
(created with ``O_EXCL`` by :func:`tempfile.mkstemp`, so it can never be a user's file or a
link), then renamed over the target with :func:`os.replace`, which replaces the directory
entry and never follows a link. A failed or interrupted write removes its temporary file and
leaves the target as it was: no half-written file ever carries an output's name.

A target that is a symbolic link, or exists and is not a regular file, is refused with
:class:`pbds.OutputError` (pbds does not replace what it did not create as a file).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from pbds.errors import OutputError

__all__ = ["atomic_path", "check_output_dir", "check_output_file"]

PARTIAL_TAG = ".pbds-partial"
"""Part of the name of every temporary file (``.<name>.<random>.pbds-partial<suffix>``)."""


def _umask() -> int:
    """The process's umask, read without changing it (Linux ``/proc``; else 0o022)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


def check_output_file(path: str | os.PathLike[str]) -> Path:
    """Raise :class:`OutputError` unless ``path`` can be written by :func:`atomic_path`:
    not empty, not a link, not an existing non-file, in a folder that exists (or can be made
    below an existing one) and is writable (see :func:`check_output_dir`)."""
    if not str(path):
        raise OutputError("an output file name must not be empty")
    p = Path(path)
    if p.is_symlink():
        raise OutputError(f"{str(p)!r} is a symbolic link; pbds does not write through links")
    if p.exists() and not p.is_file():
        raise OutputError(f"{str(p)!r} exists and is not a regular file")
    check_output_dir(p.parent if str(p.parent) else ".")
    return p


def check_output_dir(path: str | os.PathLike[str]) -> Path:
    """Raise :class:`OutputError` unless ``path`` is, or can be made as, a writable folder:
    its nearest existing ancestor must be a folder this process may write, which is tried by
    making and removing a fresh folder of a random name there (``mkdtemp``: it can never be
    a user's). Leaves nothing behind (the output folders are made by the first write)."""
    if not str(path):
        raise OutputError("an output folder name must not be empty")
    p = Path(path)
    probe = p
    while not os.path.lexists(probe) and probe != probe.parent:
        probe = probe.parent
    if not probe.is_dir():
        what = "is not a folder" if probe == p else f"is in {str(probe)!r}, which is not a folder"
        raise OutputError(f"output folder {str(p)!r} {what}")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(f"cannot write to output folder {str(p)!r} ({str(probe)!r} is read-only)")
    try:  # the real test (permissions lie for root and special file systems): a fresh folder
        os.rmdir(tempfile.mkdtemp(prefix=".pbds-probe-", dir=probe))
    except OSError as e:
        raise OutputError(f"cannot write to output folder {str(p)!r}: {e.strerror or e}") from e
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path (same folder, same suffix) to write; on success it is renamed
    to ``path``, on any exception (Ctrl-C included) it is removed and ``path`` is untouched.

        with atomic_path(out / "fig.png") as tmp:
            fig.savefig(tmp)

    The target's folders are created as needed. The file gets the usual permissions
    (0o666 less the umask), not ``mkstemp``'s 0o600.
    """
    target = check_output_file(path)
    try:
        target.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(
            prefix=f".{target.name}.", suffix=f"{PARTIAL_TAG}{target.suffix}", dir=target.parent
        )
    except OSError as e:
        raise OutputError(f"cannot write {str(target)!r}: {e.strerror or e}") from e
    os.close(fd)
    tmp = Path(name)
    try:
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
