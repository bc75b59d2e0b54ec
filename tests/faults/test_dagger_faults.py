"""`pipeline dagger` SIGKILLed inside each kind of stage, one after the other in one loop
folder: a fit mid-checkpoint, a selection with its scores measured but not recorded, and a
relabel run while it saves its manifest. Each re-run goes on from what was kept; the last
ends with the undisturbed loop's rounds table and the same exported policy. (The expert data
stage is `pipeline generate`, whose faults are test_generate_faults.py.)"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pipeline_helpers import kill_session, run_main, start_cli
from test_pipeline_dagger import TINY, expert_data  # noqa: F401 (a fixture)
from mapf.faults import ENV_VAR

pytestmark = pytest.mark.heavy

# One fault per run, in the order the loop reaches them (TINY: fits of 4 and 2 steps, a
# checkpoint every 2, one relabel shard): each run resumes the previous one's work and dies
# one stage further on.
FAULTS = [
    "checkpoint#4=kill@20000",  # round 0's fit, writing its final last.ckpt (after step-2, last, step-4)
    "dagger:round_0/select=kill",  # both candidates scored, the pick not yet recorded
    "replace:manifest.json#2=kill",  # round 1's relabel: its shard made, the manifest save cut
]


def loop_args(out: Path, expert: Path) -> list[str]:
    return ["dagger", "--out", str(out), "--set", f"expert.data={expert}", *TINY]


def rounds_table(out: Path) -> list[dict]:
    """The rounds table with this loop's folder written as OUT."""
    text = json.dumps(json.loads((out / "dagger.json").read_text())["result"]["rounds"])
    return json.loads(text.replace(str(out), "OUT"))


def test_a_loop_killed_in_each_stage_kind_ends_as_an_undisturbed_one(expert_data, tmp_path):  # noqa: F811
    import torch

    from training.policy import Policy

    undisturbed = tmp_path / "undisturbed"
    assert run_main(loop_args(undisturbed, expert_data)) == 0

    out = tmp_path / "loop"
    for number, fault in enumerate(FAULTS):
        log = tmp_path / f"killed-{number}.log"
        process = start_cli(loop_args(out, expert_data), log, env={ENV_VAR: fault})
        try:
            assert process.wait(timeout=600) < 0, f"{fault}: {log.read_text()[-3000:]}"
        finally:
            kill_session(process.pid)  # its Ray, should any of it outlive the loop
    stages = json.loads((out / "dagger.json").read_text())["stages"]
    assert sorted(stages) == ["expert", "round_0/fit", "round_0/select"]  # round 1's relabel was cut

    assert run_main(loop_args(out, expert_data)) == 0
    assert rounds_table(out) == rounds_table(undisturbed)
    exported, expected = (Policy.load(folder / "policy.ckpt").model.state_dict() for folder in (out, undisturbed))
    assert all(torch.equal(exported[key], expected[key]) for key in expected)
    fits = out / "round_0" / "fit"
    # The fit was killed writing its final last.ckpt: its step-4.ckpt, whole, is the finished
    # run's checkpoint, so the next run neither trained it again nor started a version_1.
    assert sorted(p.name for p in fits.iterdir()) == ["version_0"]
    assert "[dagger] training" not in (tmp_path / "killed-1.log").read_text()
