"""Imports sit at the top of a module; one inside a function is for an optional or heavy
dependency and says why in one comment line — on the import itself or just above its group
of imports (``sma_mujoco/__init__.py``, "Imports")."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SOURCES = sorted([*(ROOT / "sma_mujoco").rglob("*.py"), *(ROOT / "tasks").rglob("*.py")])


def deferred_imports_without_a_reason(source: str) -> list[tuple[int, str]]:
    """(line, text) of each import inside a function body that has no reason comment: a
    ``#`` comment on one of its lines, or on the line just above the run of import
    statements it belongs to (a blank line or other statement ends the run)."""
    lines = source.splitlines()
    found = []

    def commented(node) -> bool:
        return any("#" in lines[k - 1] for k in range(node.lineno, node.end_lineno + 1))

    def visit(body: list, in_function: bool):
        run_has_reason = False
        previous = None
        for node in body:
            is_import = isinstance(node, (ast.Import, ast.ImportFrom))
            if is_import and in_function:
                continues_run = isinstance(previous, (ast.Import, ast.ImportFrom)) and \
                    node.lineno == previous.end_lineno + 1
                if not continues_run:
                    above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
                    run_has_reason = above.startswith("#")
                if not (run_has_reason or commented(node)):
                    found.append((node.lineno, lines[node.lineno - 1].strip()))
            previous = node
            for child_body in _bodies(node):
                visit(child_body, in_function or isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)))

    visit(ast.parse(source).body, False)
    return found


def _bodies(node) -> list[list]:
    out = [getattr(node, name) for name in ("body", "orelse", "finalbody") if isinstance(getattr(node, name, None), list)]
    out += [h.body for h in getattr(node, "handlers", [])]
    out += [c.body for c in getattr(node, "cases", [])]
    return out


@pytest.mark.parametrize("path", SOURCES, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_import_inside_a_function_says_why(path):
    missing = deferred_imports_without_a_reason(path.read_text(encoding="utf-8"))
    assert not missing, "\n".join(f"{path.relative_to(ROOT)}:{n}: {text}  (import at the top, or say why "
                                  f"it waits in a comment)" for n, text in missing)


def test_the_check_finds_an_unexplained_import_and_accepts_a_reason():
    source = (
        "import os\n"
        "def a():\n"
        "    import json\n"            # no reason: found
        "    return json\n"
        "def b():\n"
        "    # heavy: scipy, only for the fit\n"
        "    import scipy\n"
        "    from scipy import signal\n"   # same run as the commented one
        "    x = 1\n"
        "    import numpy\n"            # a new run without a comment: found
        "def c():\n"
        "    import optuna  # heavy: only when a study runs\n"
        "    if True:\n"
        "        import ray\n"          # nested in a function: found
    )
    assert deferred_imports_without_a_reason(source) == [(3, "import json"), (10, "import numpy"),
                                                          (14, "import ray")]
