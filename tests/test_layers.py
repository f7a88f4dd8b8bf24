"""The package's stages import only downwards: metrics and per-file evaluation are a floor that training may use;
the report writers sit above them, and the experiments (data generation, rollouts, benchmarks) above those.

Imports are read from the source (every ``import`` statement, also those inside functions), not by importing.
"""

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "fluidmanip"
# The entry points that drive the stages; they may import anything.
ENTRY = ("fluidmanip.cli", "fluidmanip.demo")


def _module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path) -> set[str]:
    """Fully qualified fluidmanip modules (or packages) that the file at ``path`` imports."""
    name = _module_name(path)
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([base] if base else []))
            found.add(base)
            found.update(f"{base}.{a.name}" for a in node.names)
    return {m for m in found if m == "fluidmanip" or m.startswith("fluidmanip.")}


def _graph() -> dict[str, set[str]]:
    return {_module_name(p): _imports(p) for p in sorted(ROOT.rglob("*.py"))}


def _within(module: str, stage: str) -> bool:
    return module == stage or module.startswith(stage + ".")


def _in_any(module: str, stages: tuple[str, ...]) -> bool:
    return any(_within(module, s) for s in stages)


def _offending(importer, forbidden: tuple[str, ...]) -> list[str]:
    """``"A imports B"`` for every module A with ``importer(A)`` that imports a module B of a ``forbidden`` stage."""
    return sorted(f"{m} imports {i}" for m, imports in _graph().items() if importer(m)
                  for i in imports if _in_any(i, forbidden))


def test_the_graph_sees_the_stages():
    graph = _graph()
    assert "fluidmanip.experiments.suite" in graph and "fluidmanip.reports.suite_tables" in graph
    assert "fluidmanip.evaluation.metrics" in graph["fluidmanip.training.train"]
    assert "fluidmanip.reports.suite_tables" in graph["fluidmanip.experiments.suite"]


def test_evaluation_and_training_do_not_reach_up():
    upper = ("fluidmanip.experiments", "fluidmanip.reports", *ENTRY)
    assert _offending(lambda m: _in_any(m, ("fluidmanip.evaluation", "fluidmanip.training")), upper) == []


def test_reports_run_no_experiments():
    assert _offending(lambda m: _in_any(m, ("fluidmanip.reports",)), ("fluidmanip.experiments", *ENTRY)) == []


def test_only_the_entry_points_drive_experiments():
    drivers = ("fluidmanip.experiments", *ENTRY)
    assert _offending(lambda m: not _in_any(m, drivers), ("fluidmanip.experiments",)) == []


def test_only_experiments_and_entry_points_write_reports():
    writers = ("fluidmanip.experiments", "fluidmanip.reports", *ENTRY)
    assert _offending(lambda m: not _in_any(m, writers), ("fluidmanip.reports",)) == []
