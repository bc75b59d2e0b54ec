"""The per-(suite, agents, variant) summary and its table."""

from __future__ import annotations

import pytest

from evaluation.summary import format_table, summarize, variant_label


def _row(suite: str, agents: int, csr: int, soc: float, ratio: float | None, policy: str = "greedy", **extra):
    return {"suite": suite, "agents": agents, "policy": policy, "CSR": csr, "ISR": 0.5 + 0.5 * csr, "SoC": soc,
            "makespan": soc / 4, "ep_length": 10, "a_collisions": 1, "o_collisions": 0, "runtime": 0.1,
            "soc_ratio_expert": ratio, "soc_ratio_lacam": None, **extra}


def test_summary_groups_and_averages() -> None:
    rows = [
        _row("random", 16, 1, 100, 1.1), _row("random", 8, 1, 40, 1.0), _row("random", 16, 0, 140, None),
        _row("random", 8, 1, 44, 1.2), _row("mazes", 8, 0, 90, None),
    ]
    summary = summarize(rows)
    assert [(e["suite"], e["agents"]) for e in summary] == [("random", 8), ("random", 16), ("mazes", 8)]
    r8, r16, m8 = summary
    assert r8["episodes"] == 2 and r8["CSR"]["mean"] == 1.0 and r8["CSR"]["ci95"][1] == 1.0
    assert r8["SoC"]["mean"] == 42 and r8["SoC"]["ci95"][0] < 42 < r8["SoC"]["ci95"][1]
    assert r16["CSR"]["mean"] == 0.5 and r16["SoC"]["n"] == 2
    assert r16["soc_ratio_expert"] == {"mean": 1.1, "ci95": None, "n": 1}  # only the solved one: no interval
    assert m8["soc_ratio_expert"] == {"mean": None, "ci95": None, "n": 0}
    assert m8["soc_ratio_lacam"]["n"] == 0


def test_variants_are_kept_apart_and_labelled() -> None:
    base = dict(comm_rounds=4, message_failure=0.0, neighbor_limit=None, shield=None, sampling="argmax")
    rows = [
        _row("warehouse", 32, 1, 900, 1.05, policy="model", **base),
        _row("warehouse", 32, 0, 990, None, policy="model", **{**base, "comm_rounds": 1}),
        _row("warehouse", 32, 1, 880, 1.0, policy="expert"),
    ]
    summary = summarize(rows)
    assert [e["variant"] for e in summary] == ["model R=4 p=0.0 argmax", "model R=1 p=0.0 argmax", "expert"]
    assert variant_label({"policy": "model", "comm_rounds": None, "message_failure": 0.5, "neighbor_limit": 2,
                          "shield": "cs-pibt", "sampling": "sample"}) == "model p=0.5 k=2 +cs-pibt sample"
    table = format_table(summary).splitlines()
    assert table[0].split()[:4] == ["suite", "agents", "variant", "n"]
    assert "model R=1 p=0.0 argmax" in table[2] and "0.000 [0.000,0.793]" in table[2]  # Wilson, n = 1
    assert "990.0 [n/a]" in table[2] and "±" not in "".join(table)  # one SoC: no interval
    assert len(table) == 4


def test_summary_of_nothing_is_empty() -> None:
    assert summarize([]) == []
    with pytest.raises(KeyError):
        summarize([{"suite": "random", "agents": 8, "policy": "greedy"}])  # a row without CSR


def test_summary_intervals_stay_inside_the_metrics_bounds() -> None:
    # One deadlocked episode among nine easy ones: Student-t gave ISR above 1 and SoC below 0.
    rows = [_row("random", 8, 1, 20, 1.0) for _ in range(9)] + [_row("random", 8, 0, 1000, None)]
    rows[-1]["ISR"] = 0.1
    (entry,) = summarize(rows)
    low, high = entry["ISR"]["ci95"]
    assert 0.1 <= low <= entry["ISR"]["mean"] <= high <= 1.0
    low, high = entry["SoC"]["ci95"]
    assert 20 <= low <= entry["SoC"]["mean"] <= high <= 1000
    assert summarize(rows) == [entry]  # seeded: the same rows, the same intervals


def test_an_empty_ratio_panel_says_why():
    from evaluation.plots import no_ratio_reason

    model = {"policy": "model", "soc_ratio_expert": None}
    assert no_ratio_reason([model], "soc_ratio_expert") == "the expert reference did not run (--reference none)"
    assert no_ratio_reason([model, {"policy": "expert", "soc_ratio_expert": None}], "soc_ratio_expert") \
        == "no instance solved by both"
    assert no_ratio_reason([model], "soc_ratio_lacam") == "no instance solved by both"
    assert no_ratio_reason([{"policy": "expert"}], "soc_ratio_expert") == "only the expert played: it is the reference"


def test_a_legend_says_what_its_variant_names_mean():
    from evaluation.plots import variant_key

    assert variant_label({"policy": "model", "message_failure": 0.0, "sampling": "sample"}) == "model p=0.0 sample"
    assert variant_key(["model p=0.0 sample"]) == ("p: message failure probability; sample: actions drawn from the "
                                                   "policy's probabilities (T: their temperature)")
    assert variant_key(["greedy +cs-pibt", "model R=2 k=4 argmax"]) == (
        "R: communication rounds; k: neighbours heard; argmax: the most likely action; "
        "+cs-pibt: the CS-PIBT collision shield")
    assert variant_key(["greedy", "expert"]) == ""
