"""The layering rule, read from the source: a level never imports another
level; what every level may use is the messaging (bridge/), the shared
helpers (common/) and the run folder's log writers (run/runlog.py); running a
mission (run/) sits above the levels and the messaging below them.

Every ``import`` and ``from ... import`` of every Python file of a package is
checked against `ALLOWED` (relative imports stay inside their package). The
levels' micro-benchmarks (``*/bench.py``) are harnesses that feed a level
with the world's own inputs, not part of the level; `test_no_level_imports_its_bench`
checks that the level itself never uses them.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
#: The project's top-level Python packages.
PACKAGES = ("sim", "tactical", "execution", "strategic", "bridge", "common", "run", "engine", "tools", "view")
#: The levels (the strategic level is Prolog; its Python is a test helper).
LEVELS = ("sim", "tactical", "execution", "strategic")
#: What every level may import besides itself.
LEVEL_MAY_USE = ("bridge", "common", "run.runlog")
#: Per package, the project modules (dotted prefixes) of other packages it may import.
ALLOWED = {
    **{level: LEVEL_MAY_USE for level in LEVELS},
    "common": (),
    "bridge": ("common",),
    # run/ starts the levels: it reads the scenario, the levels' parameter
    # fields (paper mode) and the tank's walls the way the tactical level
    # does; its summary (run/report.py) draws the keep-out circle the view
    # draws, and why.json (run/why.py) reruns the tactical level's
    # segmentation and cylinder test on the logged pings; it serves the live view;
    # its preflight (run/preflight.py) checks the held poses against the
    # scenario's hull outline with the world's geometry (sim/hull.py), and
    # the move into each with the guidance's own planner and the limits the
    # tactical level builds (tactical/guidance.py, tactical/navigator.py)
    "run": ("bridge", "common", "sim.scenario", "sim.hull", "tactical.params", "tactical.service", "execution.params",
            "tactical.guidance", "tactical.navigator",
            "tactical.cylinder", "tactical.segmentation", "tactical.sonar_manager",
            "view.launch", "view.progress", "view.scene"),
}
#: run/ modules that import nothing of the project: the levels import run.runlog,
#: every process the launcher starts runs run.children, and a RunSpec is plain data.
RUN_LEAVES = ("runlog", "children", "spec", "__init__")


def project_imports(path: Path) -> list[tuple[int, str]]:
    """(line, dotted module) of every absolute import of a project module in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            # ``from run import batch`` imports run.batch
            names = [node.module] + [f"{node.module}.{a.name}" for a in node.names
                                     if node.module in PACKAGES]
        else:
            continue
        out += [(node.lineno, n) for n in names if n.split(".")[0] in PACKAGES]
    return out


def files_of(package: str) -> list[Path]:
    return sorted(p for p in (ROOT / package).rglob("*.py") if ".venv" not in p.parts)


def allowed(package: str, module: str) -> bool:
    top = module.split(".")[0]
    if top == package:
        return True
    if module in PACKAGES:          # ``from run import batch``: judged by the submodule's own name
        return True
    return any(module == a or module.startswith(a + ".") for a in ALLOWED[package])


@pytest.mark.parametrize("package", sorted(ALLOWED))
def test_every_package_imports_only_what_its_layer_may(package):
    bad = []
    for path in files_of(package):
        if package in LEVELS and path.name == "bench.py":
            continue
        bad += [f"{path.relative_to(ROOT)}:{line}: {mod}" for line, mod in project_imports(path)
                if not allowed(package, mod)]
    assert not bad, "layering broken:\n" + "\n".join(bad)


def test_no_level_imports_its_bench():
    bad = [f"{p.relative_to(ROOT)}:{line}: {mod}" for level in LEVELS for p in files_of(level)
           if p.name != "bench.py" for line, mod in project_imports(p) if mod.endswith(".bench")]
    assert not bad, bad


@pytest.mark.parametrize("leaf", RUN_LEAVES)
def test_the_run_leaves_import_nothing_of_the_project(leaf):
    assert project_imports(ROOT / "run" / f"{leaf}.py") == []


def test_nothing_outside_sim_starts_the_world_to_parse_overrides():
    """Override parsing lives with the scenario (sim.scenario.parse_overrides):
    outside sim/ only the in-process engine (which hosts the world service,
    and whose compiled tick, `engine.fused`, reads its log columns and cost
    clock), the profiler that times a run's ticks (which hosts it too, for the
    benchmark's tick runs as well: `engine.tickprof.world_with_services`) and
    the services as threads of one process that the ring's tests and
    ``tools.ringcount`` run (`engine.threaded`) import sim.service."""
    users = sorted(str(p.relative_to(ROOT)) for pkg in PACKAGES if pkg != "sim" for p in files_of(pkg)
                   if any(m == "sim.service" for _, m in project_imports(p)))
    assert users == ["engine/fused.py", "engine/inproc.py", "engine/threaded.py", "engine/tickprof.py"], users


def test_the_checker_sees_a_forbidden_import(tmp_path):
    """The reader finds absolute imports, both forms, and skips relative ones."""
    p = tmp_path / "m.py"
    p.write_text("import os\nfrom sim.world import World\nimport tactical.params as tp\nfrom . import x\n"
                 "def f():\n    from run import batch\n", encoding="utf-8")
    assert sorted(m for _, m in project_imports(p)) == ["run", "run.batch", "sim.world", "tactical.params"]
    assert not allowed("execution", "sim.world") and allowed("execution", "run.runlog")
    assert not allowed("execution", "run.supervisor") and not allowed("bridge", "run.launcher")
    assert not allowed("run", "tools.report") and allowed("run", "run.report")


def test_an_unmarked_test_cannot_start_a_process():
    """The conftest guard: this test has no ``process`` marker, so starting a
    process fails (`make test-fast` stays the unit tiers)."""
    import subprocess
    import sys
    with pytest.raises(AssertionError, match="no process marker"):
        subprocess.run([sys.executable, "-c", "pass"], timeout=30)
