"""Crash-safe file writing (a temporary name beside the target, then a rename), and the
package version that every file the project writes records."""

from __future__ import annotations

import contextlib
import os
import subprocess
from importlib import metadata
from pathlib import Path
from typing import Iterator

from mapf import faults

TMP_MARK = ".tmp-"  # in the name of every unfinished file or folder: `.NAME.tmp-PID`


def temporary_name(path: str | os.PathLike, tag: str | int | None = None) -> Path:
    """`.NAME.tmp-TAG` beside `path` (TAG: this process's id by default)."""
    path = Path(path)
    return path.with_name(f".{path.name}{TMP_MARK}{os.getpid() if tag is None else tag}")


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path to write; it replaces `path` only if the block succeeds (a file is
    flushed to disk first, so a crash leaves the old content or the new, never a torn one)."""
    path = Path(path)
    tmp = temporary_name(path)
    try:
        yield tmp
        if tmp.is_file():
            with open(tmp, "rb") as written:
                os.fsync(written.fileno())
        faults.reached(f"replace:{path.name}")  # tests: a kill between the whole new file and the rename
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def atomic_write_text(path: str | os.PathLike, text: str) -> None:
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def _git(root: Path, *args: str) -> str | None:
    """`git ARGS` run at `root`: its output, or None (no git, not a checkout)."""
    try:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True,
                              cwd=root).stdout.strip() or None
    except (OSError, subprocess.CalledProcessError):
        return None


def source_commit(root: Path) -> str:
    """Short hash of the commit checked out at `root`, or "unknown" outside a git checkout."""
    return _git(root, "rev-parse", "--short", "HEAD") or "unknown"


def package_commit() -> str | None:
    """Short hash of the checkout these packages are imported from (an editable install), or None
    for an installed wheel, also one in a virtualenv inside some other checkout."""
    root = Path(__file__).resolve().parents[1]  # above mapf/: a checkout's top, or site-packages
    top = _git(root, "rev-parse", "--show-toplevel")
    return _git(root, "rev-parse", "--short", "HEAD") if top and Path(top).resolve() == root else None


def package_version() -> str:
    """The installed lcmapf's version ("unknown" when run from a source tree not installed)."""
    try:
        return metadata.version("lcmapf")
    except metadata.PackageNotFoundError:
        return "unknown"


def output_folder_problem(path: str | os.PathLike, flag: str, markers: str | tuple[str, ...] = ()) -> str | None:
    """Why a command may not write its output into `path` (None: it may), one line naming `flag`:
    it must be a folder, or creatable, and writable; with `markers` (the files a run of the same
    command leaves there, e.g. a manifest) an existing folder must be empty or hold one of them,
    so that a run never writes into an unrelated folder."""
    path = Path(path)
    markers = (markers,) if isinstance(markers, str) else markers
    if path.exists():
        if not path.is_dir():
            return f"{flag} {path}: exists and is not a folder"
        if markers and not any((path / marker).exists() for marker in markers) and any(path.iterdir()):
            return (f"{flag} {path}: folder is not empty and holds no {' or '.join(markers)} of an earlier run; "
                    "choose a new or empty folder")
        folder = path
    else:
        folder = path.absolute().parent
        while not folder.exists():
            folder = folder.parent
        if not folder.is_dir():
            return f"{flag} {path}: cannot be created, {folder} is not a folder"
    # os.access does not see read-only mounts for every user (root): try, and leave nothing.
    import tempfile

    try:
        os.rmdir(tempfile.mkdtemp(prefix=".lcmapf-write-check-", dir=folder))
    except OSError as error:
        return f"{flag} {path}: cannot write in {folder}: {error.strerror or error}"
    return None
