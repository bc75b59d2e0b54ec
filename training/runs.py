"""Run folders `RUN_DIR/<name>/version_<k>/` (TensorBoard logs + `checkpoints/`) and which
checkpoint `--resume` continues from: the newest of a version that loads (checkpoints are
written atomically, `training.checkpoint_io`, but a copy, a sync or a disk may still damage one)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

_VERSION = re.compile(r"version_(\d+)")
_PERIODIC = re.compile(r"step-(\d+)\.ckpt")  # ModelCheckpoint's `step-{step:08d}` files
LAST = "last.ckpt"

# What `--resume auto` learns of one checkpoint file: its optimizer step (None: it does not
# load) and why the run must not continue from it (None: it may), or why it does not load.
Examined = tuple[int | None, str | None]


@dataclass(frozen=True)
class RunTarget:
    """Where a `training fit` writes, and the checkpoint it resumes from (None: fresh start)."""

    version: int
    version_dir: Path
    resume_from: Path | None
    reason: str = ""  # why --resume auto chose this target

    @property
    def checkpoint_dir(self) -> Path:
        return self.version_dir / "checkpoints"

    @property
    def last_checkpoint(self) -> Path:
        return self.checkpoint_dir / LAST


def _versions(name_dir: Path) -> list[int]:
    if not name_dir.is_dir():
        return []
    found = (_VERSION.fullmatch(entry.name) for entry in name_dir.iterdir() if entry.is_dir())
    return sorted(int(match.group(1)) for match in found if match)


def version_dirs(run_dir: str | Path, name: str) -> list[Path]:
    """Every `version_<k>` folder of `name`, newest first."""
    name_dir = Path(run_dir) / name
    return [name_dir / f"version_{v}" for v in reversed(_versions(name_dir))]


def newest_checkpoint(checkpoint_dir: Path, examine: Callable[[Path], Examined]
                      ) -> tuple[Path | None, str | None, list[str]]:
    """(the checkpoint of the highest step in `checkpoint_dir` that loads, what `examine` said
    against continuing from it, the files passed over and why). last.ckpt is read first; a
    `step-N.ckpt` only when N is above every step read so far, so a healthy run costs one read."""
    periodic = sorted(((int(m.group(1)), p) for p in checkpoint_dir.glob("step-*.ckpt")
                       if (m := _PERIODIC.fullmatch(p.name))), reverse=True)
    last = checkpoint_dir / LAST
    candidates: list[tuple[int | None, Path]] = [(None, last)] if last.is_file() else []
    candidates += periodic
    best: tuple[Path, int, str | None] | None = None
    skipped = []
    for named_step, path in candidates:
        if best is not None and named_step is not None and named_step <= best[1]:
            break
        step, problem = examine(path)
        if step is None:
            skipped.append(f"{path.name}: {problem}")
            continue
        if best is not None:
            skipped.append(f"{best[0].name}: step {best[1]}, {path.name} is newer")
        best = (path, step, problem)
    return (best[0], best[2], skipped) if best else (None, None, skipped)


def resolve_run(run_dir: str | Path, name: str, resume: str | None,
                examine: Callable[[Path], Examined] = lambda _: (0, None)) -> RunTarget:
    """`resume`: None = new version; a path = that checkpoint (its own version folder when it
    lies in one of this run's, else a new version); "auto" = the newest version of `name` whose
    newest checkpoint that loads `examine` accepts (no problem: not finished, same config), else
    a new version. The target's `reason` says which runs and files auto passed over and why."""
    name_dir = Path(run_dir) / name
    versions = _versions(name_dir)

    def target(version: int, resume_from: Path | None, reason: str = "") -> RunTarget:
        return RunTarget(version, name_dir / f"version_{version}", resume_from, reason)

    fresh = target(versions[-1] + 1 if versions else 0, None)
    if resume is None:
        return fresh
    if resume == "auto":
        passed_over = []
        for version in reversed(versions):
            found, problem, skipped = newest_checkpoint(target(version, None).checkpoint_dir, examine)
            if found is not None and problem is None:
                reason = f"the newest unfinished run of {name!r} with this config"
                return target(version, found, "; ".join([reason, *(f"skipped {s}" for s in skipped)]))
            if found is None:
                problem = (f"has no checkpoint that loads ({'; '.join(skipped)})" if skipped
                           else "was stopped before its first checkpoint")
            passed_over.append(f"version_{version} {problem}")
        return target(fresh.version, None, "; ".join(passed_over) or f"no earlier run of {name!r}")
    path = Path(resume)
    if not path.is_file():
        raise FileNotFoundError(f"--resume: checkpoint {path} does not exist")
    version_dir = path.resolve().parent.parent
    match = _VERSION.fullmatch(version_dir.name)
    if path.resolve().parent.name == "checkpoints" and match and version_dir.parent == name_dir.resolve():
        return target(int(match.group(1)), path)
    return target(fresh.version, path)
