"""`pipeline relabel`'s own settings (`relabel:` in its config, `relabel.*` in a DAgger loop's).

    pipeline relabel --checkpoint CKPT --out DIR --set relabel.every=8      # or --every 8
    relabel: {every: 8, horizon: 4}                                         # in --config

They join generate's settings (the instances, the expert, the shards): `SCHEMA` is both, with
`relabel.checkpoint`, the policy that plays (a DAgger loop sets it each round). What each one
does: pipeline/relabel.py.
"""

from __future__ import annotations

from dataclasses import dataclass

from mapf.config import Setting, boolean, checked, choice, dataclass_schema, integer, number, text
from pipeline import config as generate
from tokenizer.vocab import HISTORY_LENGTH

MODES = ("periodic", "ddg")
POSITIVE = integer(minimum=1)


@dataclass(frozen=True)
class RelabelSettings:
    """How the policy plays and when the expert takes over."""

    every: int = checked(4, POSITIVE)  # periodic: policy steps between relabel points
    horizon: int = checked(4, POSITIVE)  # periodic: expert steps kept (and played) from each point
    # periodic, > 0: a relabel point also as soon as an agent off its goal has not moved this
    # long (at most the steps a move history holds)
    stuck: int = checked(0, integer(minimum=0, maximum=HISTORY_LENGTH))
    sample: bool = checked(True, boolean())  # the policy samples its actions (else argmax)
    mode: str = checked("periodic", choice(MODES, what="relabel mode"))
    window: int = checked(16, POSITIVE)  # ddg: steps between the fast expert's solves (the authors' steps_delta)
    jump: int = checked(3, integer(minimum=0))  # ddg: a window is relabelled when its makespan jump exceeds this
    expert_steps: int = checked(32, POSITIVE)  # ddg: expert steps kept (and played) from the window's start
    fast_iterations: int = checked(400, POSITIVE)  # ddg: the fast expert's budget in planner iterations
    # Of every training batch, beside datasets without a share (the authors' DDG: 0.25); None:
    # one stream with the others.
    share: float | None = checked(None, number(0.0, 1.0, low_open=True, high_open=True, optional=True))


SECTION = "relabel."
SCHEMA: dict[str, Setting] = {**generate.SCHEMA, **dataclass_schema(RelabelSettings, SECTION),
                              "relabel.checkpoint": Setting(None, text(optional=True))}
