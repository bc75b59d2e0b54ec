"""The token format and the actions are defined once (tokenizer, mapf.grid): evaluation imports
them and writes none of them again."""

from __future__ import annotations

import ast
from pathlib import Path

import mapf.grid
import tokenizer.history
import tokenizer.vocab

EVALUATION = Path(__file__).resolve().parents[2] / "evaluation"


def _constants(*modules: object) -> set[str]:
    return {name for module in modules for name in vars(module) if name.isupper()}


def test_no_evaluation_module_restates_a_format_constant() -> None:
    owned = _constants(tokenizer.vocab, tokenizer.history, mapf.grid)
    assert {"NUM_SLOTS", "HISTORY_LENGTH", "NO_MOVE", "NOT_YET", "ACTION_NAMES", "NUM_ACTIONS"} <= owned
    restated = []
    for path in sorted(EVALUATION.glob("*.py")):
        for node in ast.parse(path.read_text()).body:
            targets = node.targets if isinstance(node, ast.Assign) else [node.target] if isinstance(
                node, ast.AnnAssign) else []
            restated += [f"{path.name}: {t.id}" for t in targets if isinstance(t, ast.Name) and t.id in owned]
    assert restated == []
