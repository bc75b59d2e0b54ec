"""PNG plots of an evaluation: success rate against agents (with the published baselines
beside ours) and SoC-ratio box plots, one figure per suite.

Figures are built with matplotlib's object API (no pyplot state), so plotting works headless
and inside Ray workers alike.
"""

from __future__ import annotations

import textwrap
from pathlib import Path
from typing import Any, Sequence

from matplotlib import colormaps
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

from mapf.io_util import atomic_path

from evaluation.baselines import PublishedResults
from evaluation.summary import SUCCESS_METRIC, variant_label

RATIO_METRICS = (("soc_ratio_expert", "our expert"), ("soc_ratio_lacam", "published LaCAM"))
# What the terms of a variant's name mean (evaluation.summary.variant_label), by how each starts.
VARIANT_TERMS = (
    ("R=", "R: communication rounds"), ("p=", "p: message failure probability"), ("k=", "k: neighbours heard"),
    ("argmax", "argmax: the most likely action"), ("sample", "sample: actions drawn from the policy's "
                                                            "probabilities (T: their temperature)"),
    ("+", "+cs-pibt: the CS-PIBT collision shield"),
)


def _colour(variant_index: int) -> str:
    """A variant's colour (tab10 by its position among the suite's variants), the same in
    every figure."""
    return f"C{variant_index % 10}"


def variant_key(variants: Sequence[str]) -> str:
    """What the terms in these variant names mean, those that occur only (empty: none does)."""
    terms = {term for variant in variants for term in variant.split()[1:]}
    return "; ".join(meaning for start, meaning in VARIANT_TERMS if any(t.startswith(start) for t in terms))


def _add_key(figure: Figure, variants: Sequence[str]) -> None:
    """The variants' key under everything else (the tight bounding box takes it in)."""
    key = "\n".join(textwrap.wrap(variant_key(variants), 110))
    figure.text(0.01, -0.01, key, fontsize=7, color="dimgrey", va="top")


def _save(figure: Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as partial:
        figure.savefig(partial, format="png", dpi=120, bbox_inches="tight")
    return path


def success_rate_plot(
    summary: Sequence[dict[str, Any]], published: PublishedResults, suite: str, path: Path
) -> Path:
    """Success rate against agents: each of our variants with its 95% interval, each published
    algorithm as a thin dashed line."""
    figure = Figure(figsize=(6, 4))
    axes = figure.add_subplot()
    entries = [e for e in summary if e["suite"] == suite]
    variants = list(dict.fromkeys(e["variant"] for e in entries))
    for v, variant in enumerate(variants):
        points = [e for e in entries if e["variant"] == variant]
        agents = [e["agents"] for e in points]
        rates = [e[SUCCESS_METRIC]["mean"] for e in points]
        errors = [
            [r - e[SUCCESS_METRIC]["ci95"][0] for r, e in zip(rates, points)],
            [e[SUCCESS_METRIC]["ci95"][1] - r for r, e in zip(rates, points)],
        ]
        axes.errorbar(agents, rates, yerr=errors, marker="o", linewidth=2, capsize=3, color=_colour(v), label=variant)
    palette = colormaps["Dark2"]  # published lines: colours apart from ours (tab10)
    for i, algorithm in enumerate(published.algorithms):
        curve = published.mean_by_agents(algorithm, SUCCESS_METRIC)
        axes.plot(list(curve), list(curve.values()), linestyle="--", linewidth=1, alpha=0.8,
                  color=palette(i % palette.N), label=algorithm)
    axes.set_title(f"{suite}: success rate")
    axes.set_xlabel("agents")
    axes.set_ylabel("success rate (CSR)")
    axes.set_ylim(-0.02, 1.02)
    axes.grid(alpha=0.3)
    axes.legend(fontsize=7, loc="center left", bbox_to_anchor=(1.01, 0.5))
    _add_key(figure, variants)
    return _save(figure, path)


def soc_ratio_plot(rows: Sequence[dict[str, Any]], suite: str, path: Path) -> Path | None:
    """Box plots of SoC over the reference's (our expert, published LaCAM) per agent count and
    variant, on the instances both solved; None when no instance has a ratio."""
    rows = [r for r in rows if r["suite"] == suite]
    variants = list(dict.fromkeys(variant_label(r) for r in rows))
    agent_counts = sorted({r["agents"] for r in rows})
    figure = Figure(figsize=(6, 3.2 * len(RATIO_METRICS)))
    drawn = False
    for panel, (metric, reference) in enumerate(RATIO_METRICS):
        axes = figure.add_subplot(len(RATIO_METRICS), 1, panel + 1)
        width = 0.8 / max(1, len(variants))
        labelled = False
        for v, variant in enumerate(variants):
            data, positions = [], []
            if metric == "soc_ratio_expert" and variant == "expert":
                continue  # the expert against itself: 1 by definition
            for a, agents in enumerate(agent_counts):
                values = [r[metric] for r in rows if r["agents"] == agents and variant_label(r) == variant
                          and r.get(metric) is not None]
                if values:
                    data.append(values)
                    positions.append(a + (v - (len(variants) - 1) / 2) * width)
            if data:
                drawn = labelled = True
                colour = _colour(v)
                # A light box with the median, edges and whiskers in the variant's full colour
                # (matplotlib's default orange median would read as another variant).
                axes.boxplot(data, positions=positions, widths=width * 0.9, patch_artist=True, manage_ticks=False,
                             boxprops=dict(facecolor=to_rgba(colour, 0.35), edgecolor=colour),
                             medianprops=dict(color=colour, linewidth=2), whiskerprops=dict(color=colour),
                             capprops=dict(color=colour), flierprops=dict(markeredgecolor=colour))
                axes.plot([], [], color=colour, linewidth=6, alpha=0.6, label=variant)
        axes.axhline(1.0, color="grey", linewidth=0.8)
        axes.set_xticks(range(len(agent_counts)), [str(a) for a in agent_counts])
        axes.set_xlim(-0.6, len(agent_counts) - 0.4)
        axes.set_xlabel("agents")
        axes.set_ylabel(f"SoC / {reference}")
        axes.grid(alpha=0.3, axis="y")
        if labelled:
            axes.legend(fontsize=7, loc="best")
        else:
            axes.text(0.5, 0.5, no_ratio_reason(rows, metric), ha="center", va="center", transform=axes.transAxes)
    if not drawn:
        return None
    figure.suptitle(f"{suite}: SoC ratio on instances both solved")
    _add_key(figure, variants)
    return _save(figure, path)


def no_ratio_reason(rows: Sequence[dict[str, Any]], metric: str) -> str:
    """Why a SoC-ratio panel has no box: the reference expert never played (`--reference none`),
    it is the only policy (not compared with itself), or no instance was solved by both."""
    if metric == "soc_ratio_expert":
        if not any(r["policy"] == "expert" for r in rows):
            return "the expert reference did not run (--reference none)"
        if all(r["policy"] == "expert" for r in rows):
            return "only the expert played: it is the reference"
    return "no instance solved by both"
