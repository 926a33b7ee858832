"""Every published target is checked by the default run: tests/TARGETS.md names one test per
target, and each must exist where it says and not be marked ``slow``."""
import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
NAMED = re.compile(r"`(tests/test_\w+\.py)::(test_\w+)`")


def _named_in_targets_md() -> list[tuple[str, str]]:
    return NAMED.findall((ROOT / "tests" / "TARGETS.md").read_text())


def _is_slow(decorator: ast.expr) -> bool:
    """``@pytest.mark.slow`` (also called, ``@pytest.mark.slow(...)``)."""
    node = decorator.func if isinstance(decorator, ast.Call) else decorator
    return isinstance(node, ast.Attribute) and node.attr == "slow"


def _default_tests(source: str) -> dict[str, bool]:
    """The module-level test functions of a test file: name → runs in the default run
    (neither the function nor the module, through ``pytestmark``, is marked ``slow``)."""
    tree = ast.parse(source)
    module_slow = any(isinstance(n, ast.Assign) and any(getattr(t, "id", None) == "pytestmark" for t in n.targets)
                      and "slow" in ast.unparse(n.value) for n in tree.body)
    return {n.name: not module_slow and not any(_is_slow(d) for d in n.decorator_list)
            for n in tree.body if isinstance(n, ast.FunctionDef) and n.name.startswith("test_")}


def test_every_published_target_is_in_the_default_run():
    named = _named_in_targets_md()
    assert len(named) >= 17
    for path, name in named:
        tests = _default_tests((ROOT / path).read_text())
        assert name in tests, f"{path}::{name} does not exist"
        assert tests[name], f"{path}::{name} is marked slow"


def test_targets_md_names_every_target_of_the_model_docs():
    """docs/model.md §12.1 names the test of each published target: all are in TARGETS.md."""
    doc = (ROOT / "docs" / "model.md").read_text()
    table = doc.split("### §12.1", 1)[1].split("\n### ", 1)[0]
    in_docs = set(re.findall(r"`(test_\w+)`", table))
    assert len(in_docs) >= 15
    assert in_docs <= {name for _, name in _named_in_targets_md()}, in_docs - {n for _, n in _named_in_targets_md()}


def test_the_slow_check_sees_a_slow_mark():
    """The check above can fail: a slow test (by decorator or module mark) is not a default one."""
    source = ("import pytest\n\n@pytest.mark.slow\ndef test_a():\n    pass\n\n"
              "@pytest.mark.parametrize('x', [1])\ndef test_b(x):\n    pass\n")
    assert _default_tests(source) == {"test_a": False, "test_b": True}
    assert _default_tests("import pytest\npytestmark = pytest.mark.slow\n\ndef test_c():\n    pass\n") == {"test_c": False}
