"""The package's import structure: modules, arrows, cycles and imports that climb a layer.

Reads every module's imports with :mod:`ast` (imports inside functions included: hiding
an import in a function does not remove the dependency) and checks them against
:data:`LAYERS`, the declared order of the package's layers, lowest first. A module may
import its own layer and the layers below it; an import of a higher layer "climbs".
Problem packages (``problems.<name>``) may not import each other, except the shared
vehicle model (:data:`SHARED_PROBLEM_PACKAGES`).

Command line (prints the figures; ``--verbose`` lists every cycle and climbing import)::

    python -m torchrl_warmstart.infra.layers [--root PATH] [--verbose]

Examples:
    >>> g = import_graph()
    >>> report = check(g)
    >>> report["modules"] > 50
    True
    >>> layer_of("torchrl_warmstart.mpc.cobyla") < layer_of("torchrl_warmstart.train")
    True
"""
from __future__ import annotations

import argparse
import ast
import json
import sys
from pathlib import Path
from typing import Mapping, Sequence

__all__ = ["LAYERS", "SHARED_PROBLEM_PACKAGES", "import_graph", "layer_of", "check", "main"]

PACKAGE = "torchrl_warmstart"

#: The layers, lowest first: each entry is ``(layer name, module prefixes)``; a module
#: belongs to the layer of its longest matching prefix.
LAYERS: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("infra", ("infra",)),
    ("mpc", ("mpc",)),
    ("envs", ("envs",)),
    ("problems", ("problems",)),
    ("learning", ("learning",)),
    ("report", ("report",)),
    ("entry points", ("", "__main__", "cli", "train", "evaluate", "frontier", "mppi_frontier", "reproduce", "export", "calibrate",
                      "tracks", "maps", "testing", "fit_value_head", "config")),
)
#: problem packages every problem may import (the shared kinematic bicycle)
SHARED_PROBLEM_PACKAGES: tuple[str, ...] = ("vehicle",)
#: the generic modules of problems/ (beside the problem packages): the interface's two halves
#: and what joins them, the registry, the runner, the calibration, the callables base
_GENERIC_PROBLEM_MODULES: tuple[str, ...] = ("base", "definition", "reporting", "registry",
                                             "runner", "calibration", "state_space")


def _module_name(path: Path, root: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def import_graph(root: str | Path | None = None) -> dict[str, set[str]]:
    """``module -> the package modules it imports``, read from the source under ``root``.

    ``from a.b import c`` counts as importing ``a.b.c`` when that is a module, else ``a.b``.
    The implicit import of a module's parent packages is not an arrow.

    Args:
        root: the package directory (default: this installed package).
    """
    root = Path(root) if root is not None else Path(__file__).resolve().parents[1]
    files = sorted(p for p in root.rglob("*.py") if "__pycache__" not in p.parts)
    modules = {_module_name(p, root): p for p in files}
    graph: dict[str, set[str]] = {}
    for name, path in modules.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_pkg = path.name == "__init__.py"
        deps: set[str] = set()
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    pkg = name.split(".") if is_pkg else name.split(".")[:-1]
                    pkg = pkg[:len(pkg) - node.level + 1]
                    base = ".".join(pkg + ([base] if base else []))
                for a in node.names:
                    sub = f"{base}.{a.name}"
                    targets.append(sub if sub in modules else base)
            for t in targets:
                while t and t not in modules:  # `import a.b.c` of a non-module attribute path
                    t = t.rpartition(".")[0]
                if t and t != name and t.split(".")[0] == PACKAGE:
                    deps.add(t)
        graph[name] = deps
    return graph


def layer_of(module: str, layers: Sequence[tuple[str, Sequence[str]]] = LAYERS) -> int:
    """The index in ``layers`` of ``module`` (its longest matching prefix)."""
    rel = module[len(PACKAGE) + 1:] if module.startswith(PACKAGE + ".") else ""
    best, best_len = None, -1
    for i, (_, prefixes) in enumerate(layers):
        for p in prefixes:
            if (p == "" and rel == "") or (p and (rel == p or rel.startswith(p + "."))):
                if len(p) > best_len:
                    best, best_len = i, len(p)
    if best is None:
        raise KeyError(f"{module} is in no layer of {[n for n, _ in layers]}; add its prefix")
    return best


def _cycles(graph: Mapping[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10_000))
    for v in sorted(graph):
        if v not in index:
            visit(v)
    return sorted(out)


def _problem_package(module: str) -> str | None:
    parts = module.split(".")
    # the generic modules of problems/ (files beside the problem packages)
    if len(parts) >= 3 and parts[1] == "problems" and parts[2] not in _GENERIC_PROBLEM_MODULES:
        return parts[2]
    return None


def check(graph: Mapping[str, set[str]],
          layers: Sequence[tuple[str, Sequence[str]]] = LAYERS) -> dict:
    """The figures of ``graph``: modules, top-level rooms, arrows, cycles, climbing imports.

    Returns:
        a dict with ``modules``, ``rooms`` (entries directly under the package), ``arrows``
        (distinct module -> module imports), ``room_arrows`` (distinct imports between two
        rooms), ``cycles`` (lists of modules), ``climbing``
        (``"a -> b (layer -> layer)"`` strings) and ``cross_problem`` (imports between
        two problem packages).
    """
    names = [n for n, _ in layers]
    climbing, cross = [], []
    for a in sorted(graph):
        for b in sorted(graph[a]):
            la, lb = layer_of(a, layers), layer_of(b, layers)
            if lb > la:
                climbing.append(f"{a} -> {b} ({names[la]} -> {names[lb]})")
            pa, pb = _problem_package(a), _problem_package(b)
            if pa and pb and pa != pb and pb not in SHARED_PROBLEM_PACKAGES:
                cross.append(f"{a} -> {b}")
    def room(m: str) -> str:
        return m.split(".")[1] if m.count(".") >= 1 else m

    rooms = {room(m) for m in graph if m.count(".") >= 1}
    room_arrows = {(room(a), room(b)) for a in graph for b in graph[a] if room(a) != room(b)}
    return {
        "modules": len(graph),
        "rooms": len(rooms),
        "arrows": sum(len(v) for v in graph.values()),
        "room_arrows": len(room_arrows),
        "cycles": _cycles(graph),
        "climbing": climbing,
        "cross_problem": cross,
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Prints the figures; exits 1 when there is a cycle or a climbing import."""
    parser = argparse.ArgumentParser(prog="python -m torchrl_warmstart.infra.layers",
                                     description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", default=None, help="package directory (default: this one)")
    parser.add_argument("--layers", default=None,
                        help="JSON file [[name, [prefix, ...]], ...], lowest first "
                             "(default: the declared LAYERS)")
    parser.add_argument("--verbose", action="store_true", help="list cycles and climbing imports")
    args = parser.parse_args(argv)
    layers = LAYERS if args.layers is None else json.loads(Path(args.layers).read_text())
    r = check(import_graph(args.root), layers)
    print(f"modules {r['modules']}, top-level rooms {r['rooms']}, import arrows {r['arrows']} "
          f"({r['room_arrows']} between rooms), "
          f"cycles {len(r['cycles'])}, climbing imports {len(r['climbing'])}, "
          f"cross-problem imports {len(r['cross_problem'])}")
    if args.verbose:
        for c in r["cycles"]:
            print("  cycle:", " <-> ".join(c))
        for c in r["climbing"]:
            print("  climbs:", c)
        for c in r["cross_problem"]:
            print("  cross-problem:", c)
    return 1 if r["cycles"] or r["climbing"] or r["cross_problem"] else 0


if __name__ == "__main__":
    sys.exit(main())
