"""The expert's settings, one `expert:` section wherever a command runs it (`pipeline generate`,
`relabel` and `dagger`'s stages, `training evaluate`): the search mode and its budget per
instance. Each command gives the section its own defaults (`mapf.config.section(ExpertSettings,
max_iterations=10000)`): generate a deterministic iteration budget, evaluate one second.
"""

from __future__ import annotations

from dataclasses import dataclass

from expert.solver import MODES
from mapf.config import checked, choice, integer, number


@dataclass(frozen=True)
class ExpertSettings:
    """`expert.mode`, and the budget: planner iterations (deterministic: the same plans on any
    machine, under any load) and/or wall-clock seconds per instance."""

    mode: str = checked("lacam*", choice(MODES, what="expert"))
    max_iterations: int | None = checked(None, integer(minimum=1, optional=True))
    time_limit: float | None = checked(None, number(0.0, low_open=True, optional=True))
