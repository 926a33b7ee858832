"""Every module of the package and of the tasks does one job a reader can hold: at most 500 lines."""
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 500

#: Modules still over the limit, being split elsewhere; each is expected to fail until it is.
OVER_THE_LIMIT: set[str] = set()


def _modules() -> list[str]:
    return sorted(p.relative_to(ROOT).as_posix() for top in ("sma_mujoco", "tasks") for p in (ROOT / top).rglob("*.py"))


def _param(module: str):
    if module in OVER_THE_LIMIT:
        return pytest.param(module, marks=pytest.mark.xfail(
            strict=False, reason=f"over {MAX_LINES} lines, being split: {', '.join(sorted(OVER_THE_LIMIT))}"))
    return module


def test_the_package_and_the_tasks_are_found():
    modules = _modules()
    assert "sma_mujoco/constants.py" in modules and "tasks/finger_grip.py" in modules


@pytest.mark.parametrize("module", [_param(m) for m in _modules()])
def test_module_is_at_most_500_lines(module):
    lines = len((ROOT / module).read_text(encoding="utf-8").splitlines())
    assert lines <= MAX_LINES, f"{module}: {lines} lines"
