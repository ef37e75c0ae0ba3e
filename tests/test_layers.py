"""The package's import structure: no cycles, no import that climbs a layer (issue 17).

The figures (modules, arrows, cycles, climbing imports) print with
``python -m torchrl_warmstart.infra.layers --verbose``.
"""
from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

from torchrl_warmstart.infra.layers import LAYERS, check, import_graph, layer_of

PACKAGE = Path(__file__).resolve().parents[1] / "torchrl_warmstart"


@pytest.fixture(scope="module")
def report():
    return check(import_graph(PACKAGE))


def test_no_import_cycles(report):
    assert report["cycles"] == [], report["cycles"]


def test_no_import_climbs_a_layer(report):
    assert report["climbing"] == [], report["climbing"]


def test_every_top_level_folder_is_one_layer():
    """Each subpackage directly under the package holds modules of one layer only, so that,
    folder by folder, imports point down too (``config/`` once held the bottom-layer config
    files and schema beside the top-layer builders: ``learning`` and ``problems`` imported
    it while its builders imported them)."""
    names = [n for n, _ in LAYERS]
    folders = sorted(p.name for p in PACKAGE.iterdir() if (p / "__init__.py").is_file())
    assert "config" in folders and "infra" in folders
    modules = import_graph(PACKAGE)
    mixed = {}
    for folder in folders:
        prefix = f"torchrl_warmstart.{folder}"
        inside = [m for m in modules if m == prefix or m.startswith(prefix + ".")]
        assert inside, folder
        layers = {names[layer_of(m)] for m in inside}
        if len(layers) > 1:
            mixed[folder] = {m: names[layer_of(m)] for m in sorted(inside)}
    assert mixed == {}, mixed


def test_problem_packages_do_not_import_each_other(report):
    assert report["cross_problem"] == [], report["cross_problem"]


def test_the_report_package_imports_no_domain():
    """``report/`` reaches a problem only through the registry and the reporting half of the
    problem interface (its report spec names the figure functions); no problem package, and
    not the defining half, is imported."""
    allowed = {"torchrl_warmstart.problems", "torchrl_warmstart.problems.reporting",
               "torchrl_warmstart.problems.registry"}
    bad = {m: sorted(d for d in deps if d.startswith("torchrl_warmstart.problems")
                     and d not in allowed)
           for m, deps in import_graph(PACKAGE).items() if m.startswith("torchrl_warmstart.report")}
    assert {m: d for m, d in bad.items() if d} == {}


def _runtime_imports(path: Path) -> set[str]:
    """The top-level names of what ``path`` imports at run time (an ``if TYPE_CHECKING:``
    block, annotations only, is not)."""
    tree = ast.parse(path.read_text())
    hidden = {id(n) for b in ast.walk(tree) if isinstance(b, ast.If)
              and "TYPE_CHECKING" in ast.unparse(b.test) for s in b.body for n in ast.walk(s)}
    out: set[str] = set()
    for n in ast.walk(tree):
        if id(n) in hidden:
            continue
        if isinstance(n, ast.Import):
            out |= {a.name for a in n.names}
        elif isinstance(n, ast.ImportFrom) and n.module and not n.level:
            out.add(n.module)
    return out


def test_the_reporting_half_imports_no_torchrl_solver_or_env():
    """``problems/reporting.py`` (records, summary rows, report spec) imports neither torch,
    TorchRL nor tensordict at run time, nor a solver, an env, the defining half or a problem
    package: only the infra layer. So what only reports cannot come to depend on MPC, and
    importing it (with ``report.tables``) loads no torch."""
    imports = _runtime_imports(PACKAGE / "problems" / "reporting.py")
    assert imports, "reporting.py imports something (numpy, the scene column)"
    heavy = sorted(m for m in imports if m.split(".")[0] in ("torch", "torchrl", "tensordict"))
    assert heavy == [], heavy
    ours = sorted(m for m in imports if m.startswith("torchrl_warmstart.")
                  and not m.startswith("torchrl_warmstart.infra."))
    assert ours == [], ours
    graph = import_graph(PACKAGE)
    assert all(d.startswith("torchrl_warmstart.infra.")
               for d in graph["torchrl_warmstart.problems.reporting"])
    code = ("import sys, torchrl_warmstart.problems.reporting, torchrl_warmstart.report.tables\n"
            "print(sorted(m for m in ('torch', 'torchrl', 'tensordict') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=PACKAGE.parent, timeout=120, check=True)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def test_the_defining_half_imports_no_report():
    """``problems/definition.py`` (scenes, plant, solver, expert) reaches the reporting half
    only for :class:`Episode` (what ``controller_episode`` returns) and never ``report/``."""
    deps = import_graph(PACKAGE)["torchrl_warmstart.problems.definition"]
    assert not [d for d in deps if d.startswith("torchrl_warmstart.report")], deps
    assert not [d for d in deps if d.startswith("torchrl_warmstart.problems.")
                and d != "torchrl_warmstart.problems.reporting"], deps


def test_every_module_has_a_layer():
    for module in import_graph(PACKAGE):
        layer_of(module)  # raises KeyError naming the module otherwise


def test_the_generic_layers_name_no_domain():
    """mpc/, envs/ and learning/ import no problem's package (the Problem interface and its
    runner are fine for learning/) and use no domain keys in code."""
    graph = import_graph(PACKAGE)
    generic = [m for m in graph if m.split(".")[1:2] in (["mpc"], ["envs"], ["learning"])]
    assert generic
    for m in generic:
        domains = [d for d in graph[m] if d.split(".")[1:2] == ["problems"]
                   and d.split(".")[2:3] not in ([], ["base"], ["registry"], ["runner"],
                                                ["calibration"], ["definition"], ["reporting"])]
        assert not domains, (m, domains)
    words = {"xte", "steer", "throttle", "track", "tracks", "map", "maps", "plan_xte",
             "guess_xte", "lap", "laps"}
    for sub in ("mpc", "envs", "learning"):
        for path in (PACKAGE / sub).rglob("*.py"):
            tree = ast.parse(path.read_text())
            docs = {id(n.body[0].value) for n in ast.walk(tree)
                    if isinstance(n, (ast.Module, ast.ClassDef, ast.FunctionDef))
                    and n.body and isinstance(n.body[0], ast.Expr)}
            keys = [n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)
                    and isinstance(n.value, str) and id(n) not in docs and n.value in words]
            assert not keys, (path, keys)


def _write(root: Path, files: dict[str, str]) -> Path:
    pkg = root / "torchrl_warmstart"
    for name, src in files.items():
        p = pkg / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(src)
    return pkg


def test_the_checker_finds_a_cycle_and_a_climbing_import(tmp_path):
    pkg = _write(tmp_path, {
        "__init__.py": "",
        "mpc/__init__.py": "",
        "mpc/a.py": "from torchrl_warmstart.mpc import b\n",
        "mpc/b.py": "def f():\n    from torchrl_warmstart.mpc.a import x\n",  # hidden in a function
        "mpc/c.py": "import torchrl_warmstart.learning.d\n",
        "learning/__init__.py": "",
        "learning/d.py": "from torchrl_warmstart.mpc.c import y\n",
        "problems/__init__.py": "",
        "problems/p/__init__.py": "",
        "problems/q/__init__.py": "from torchrl_warmstart.problems.p import z\n",
    })
    r = check(import_graph(pkg), LAYERS)
    assert ["torchrl_warmstart.mpc.a", "torchrl_warmstart.mpc.b"] in r["cycles"]
    assert any(c.startswith("torchrl_warmstart.mpc.c -> torchrl_warmstart.learning.d")
               for c in r["climbing"])
    assert r["cross_problem"] == ["torchrl_warmstart.problems.q -> torchrl_warmstart.problems.p"]
