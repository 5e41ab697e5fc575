"""The estimation layer's base module stays below the modules built on it (no import circle)."""
import ast
from pathlib import Path

from pbdpomdp.estimation import base
from pbdpomdp.estimation.compress import ENTROPY_KINDS as COMPRESS_ENTROPY_KINDS

BASE = Path(base.__file__)


def imported_modules(path: Path) -> set[str]:
    """Every module ``path`` imports, at the top or inside a function."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module:
            names.add(node.module)
    return names


def test_base_imports_no_other_estimation_module():
    assert not {name for name in imported_modules(BASE) if name.startswith("pbdpomdp.estimation")}


def test_base_and_compress_agree_on_the_entropy_kinds():
    # compress keeps its own copy of the constant; the two must not drift apart.
    assert base.ENTROPY_KINDS == COMPRESS_ENTROPY_KINDS == ("gaussian", "exact")
