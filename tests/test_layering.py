"""The package layering of docs/architecture.md, checked on every import the source makes.

Each package may import only the packages below it:

    mapf <- expert, tokenizer <- storage <- evaluation <- training <- pipeline

An import inside a function counts as much as one at the top of a file (a lazy import still
makes the package depend on the other). Some packages use another only through its public
names, the ones its `__init__` exports (PUBLIC_ONLY: `pipeline` drives the trainer through
`training.fit`, `training.Policy`, ..., never a module of it). bench/ and tests/ may import
anything.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

ALLOWED: dict[str, set[str]] = {
    "mapf": set(),
    "expert": {"mapf"},
    "tokenizer": {"mapf"},
    "storage": {"mapf", "expert", "tokenizer"},
    "evaluation": {"mapf", "expert", "tokenizer", "storage"},
    "training": {"mapf", "expert", "tokenizer", "storage", "evaluation"},
    "pipeline": {"mapf", "expert", "tokenizer", "storage", "evaluation", "training"},
}
# (importer, imported): the importer may import only the package itself, not its modules.
PUBLIC_ONLY: set[tuple[str, str]] = {("pipeline", "training")}


def imported_modules(source: str) -> list[tuple[int, str]]:
    """(line, module) of every absolute import in a module's source (`from a.b import c`: a.b)."""
    found = []
    for node in ast.walk(ast.parse(source)):
        if isinstance(node, ast.Import):
            found += [(node.lineno, alias.name) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
    return found


def forbidden_imports(root: Path) -> list[str]:
    """`path:line: package imports other` for every import that breaks the layering, and
    `path:line: package imports other.module (...)` for one past a public-only package's API."""
    problems = []
    for package, allowed in ALLOWED.items():
        for path in sorted((root / package).rglob("*.py")):
            for line, module in imported_modules(path.read_text()):
                imported = module.split(".")[0]
                where = f"{path.relative_to(root)}:{line}: {package} imports"
                if imported in ALLOWED and imported != package and imported not in allowed:
                    problems.append(f"{where} {imported}")
                elif (package, imported) in PUBLIC_ONLY and module != imported:
                    problems.append(f"{where} {module} (only {imported}'s public names: `from {imported} import ...`)")
    return problems


def test_every_package_imports_only_the_layers_below_it() -> None:
    assert forbidden_imports(REPO) == []


@pytest.mark.parametrize("statement, imported", [("import training", "training"),
                                                 ("from pipeline.cli import main", "pipeline"),
                                                 ("def f():\n    from evaluation import episode", "evaluation")])
def test_a_forbidden_import_is_reported(tmp_path: Path, statement: str, imported: str) -> None:
    (tmp_path / "storage").mkdir()
    (tmp_path / "storage" / "bad.py").write_text("import numpy\nimport mapf\n" + statement + "\n")
    problems = forbidden_imports(tmp_path)
    assert len(problems) == 1 and problems[0].endswith(f": storage imports {imported}")


@pytest.mark.parametrize("statement", ["from training.policy import Policy", "import training.fitting",
                                       "def f():\n    from training.support import checkpoint_file"])
def test_pipeline_reaching_into_a_training_module_is_reported(tmp_path: Path, statement: str) -> None:
    (tmp_path / "pipeline").mkdir()
    (tmp_path / "pipeline" / "loop.py").write_text("import training\nfrom training import fit, Policy\n" + statement + "\n")
    problems = forbidden_imports(tmp_path)
    assert len(problems) == 1 and "pipeline imports training." in problems[0] and "public names" in problems[0]


def test_training_exports_every_name_pipeline_uses() -> None:
    import training

    used = set()
    for path in (REPO / "pipeline").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module == "training":
                used |= {alias.name for alias in node.names}
    assert used and used <= set(training.__all__)


def test_relative_and_third_party_imports_are_not_layers(tmp_path: Path) -> None:
    (tmp_path / "mapf").mkdir()
    (tmp_path / "mapf" / "ok.py").write_text("import numpy\nfrom . import grid\nfrom .grid import Grid\n")
    assert forbidden_imports(tmp_path) == []
