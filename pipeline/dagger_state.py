"""A DAgger loop's state file, OUT/dagger.json: its identity, every finished stage, and the config
each stage started with (written atomically after each change), and how a loop stops.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mapf.interrupts import Interrupted
from mapf.io_util import atomic_write_text

__all__ = ["STATE", "DaggerError", "Interrupted", "State", "read_state"]

STATE = "dagger.json"


class DaggerError(RuntimeError):
    """A stage failed (its own message says how); the loop stops, finished stages stay."""


def read_state(out: Path) -> dict[str, Any] | None:
    try:
        return json.loads((out / STATE).read_text())
    except FileNotFoundError:
        return None


class State:
    """The loop's record in OUT/dagger.json; `settings` are this run's (run settings may differ
    from an earlier run's), `identity` the loop's (a state written by older code takes today's)."""

    def __init__(self, out: Path, identity: str, settings: dict[str, Any]) -> None:
        self.out = out
        self.data = read_state(out) or {"stages": {}}
        self.data.update(identity=identity, settings=settings)

    @property
    def stages(self) -> dict[str, Any]:
        return self.data["stages"]

    def finish(self, name: str, result: dict[str, Any]) -> None:
        self.stages[name] = result
        self.save()

    def pinned(self, name: str, resolved: dict[str, Any]) -> dict[str, Any]:
        """The config stage `name` runs with: the one recorded when it first started, else
        `resolved`, recorded now. A stage in progress thus resumes as it began even when the
        installed code resolves other defaults since (an upgrade between two sessions)."""
        configs = self.data.setdefault("configs", {})
        if name not in configs:
            configs[name] = resolved
            self.save()
        return configs[name]

    def save(self) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        atomic_write_text(self.out / STATE, json.dumps(self.data, indent=1) + "\n")
