"""The package's stages are a checked contract (``sma_mujoco/__init__.py``, ``[tool.importlinter]``):
no module imports from a stage above its own, no library module knows the command line or
argparse, the optional libraries stay where they are used, and no module takes part in an
import cycle — imports inside functions included (grimp reads them too)."""
import subprocess
import sys
import tomllib
from pathlib import Path

import grimp

import sma_mujoco

ROOT = Path(__file__).resolve().parents[1]
LINT_IMPORTS = Path(sys.executable).with_name("lint-imports")


def _contracts() -> list[dict]:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["importlinter"]["contracts"]


def test_the_import_contracts_hold():
    proc = subprocess.run([str(LINT_IMPORTS), "--no-cache", "--config", str(ROOT / "pyproject.toml")], cwd=ROOT,
                          capture_output=True, text=True)
    report = proc.stdout[proc.stdout.find("Contracts"):] + proc.stderr
    assert proc.returncode == 0, report
    assert f"{len(_contracts())} kept, 0 broken" in proc.stdout, report


def _cycles(graph) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative)."""
    index, low, on_stack, stack, cycles = {}, {}, set(), [], []
    for root in sorted(graph.modules):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.find_modules_directly_imported_by(root))))]
        index[root] = low[root] = len(index)
        stack.append(root)
        on_stack.add(root)
        while work:
            v, children = work[-1]
            w = next(children, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on_stack.add(w)
                    work.append((w, iter(sorted(graph.find_modules_directly_imported_by(w)))))
                elif w in on_stack:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                component = []
                while True:
                    w = stack.pop()
                    on_stack.discard(w)
                    component.append(w)
                    if w == v:
                        break
                if len(component) > 1:
                    cycles.append(sorted(component))
    return cycles


#: No cycle is known: any cycle fails.
KNOWN_CYCLES: list[list[str]] = []


def test_the_package_has_no_import_cycle():
    graph = grimp.build_graph("sma_mujoco", cache_dir=None)
    assert "sma_mujoco.cli.rollout" in graph.modules and len(graph.modules) > 100  # the whole package was read
    assert _cycles(graph) == KNOWN_CYCLES


def test_the_cycle_finder_finds_a_cycle():
    """The check above can fail: on a graph with a cycle it names the modules in it."""
    graph = grimp.ImportGraph()
    for a, b in (("p.a", "p.b"), ("p.b", "p.c"), ("p.c", "p.a"), ("p.c", "p.d")):
        graph.add_import(importer=a, imported=b)
    assert _cycles(graph) == [["p.a", "p.b", "p.c"]]


def test_the_package_docstring_lists_the_stages_of_the_contract_in_its_order():
    layers = next(c for c in _contracts() if c["type"] == "layers")["layers"]
    contract = [" | ".join(part.strip().removeprefix("sma_mujoco.") for part in layer.split("|")) for layer in layers]
    written = []
    for line in sma_mujoco.__doc__.splitlines():
        if line.startswith("  ") and not line.startswith("   "):  # a stage line: "  NAME  what it is"
            names = line.strip().split("  ")[0]
            written += [n.strip() for n in names.split(">")]
    assert written == contract
