"""The library draws and prints only in its figure, rendering and command-line modules.

Everything else returns data or strings: a study or a benchmark can then run in a worker, a test or
a notebook without a display backend and without writing to the terminal. An AST walk over every
module of pbdpomdp finds each ``import matplotlib...`` / ``from matplotlib... import`` (at the top
or inside a function) and each call of ``print``.
"""
import ast
from pathlib import Path

import pbdpomdp

PACKAGE = Path(pbdpomdp.__file__).parent

#: Glob patterns (relative to the package) of the modules that may draw and print.
ALLOWED = ("studies/common/figures/*.py", "studies/connection/figures.py", "benchmarks/figures.py",
           "envs/kuka/render.py", "cli/*.py")


def allowed(relative: Path) -> bool:
    return any(relative.match(pattern) and len(relative.parts) == len(Path(pattern).parts) for pattern in ALLOWED)


def drawing_and_printing(path: Path) -> list[str]:
    """``"line: what"`` for every matplotlib import and print call in the module at ``path``."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.Import):
            modules = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            modules = [node.module]
        else:
            modules = []
        found += [f"{node.lineno}: import {m}" for m in modules if m.split(".")[0] == "matplotlib"]
        if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and node.func.id == "print":
            found.append(f"{node.lineno}: print(...)")
    return found


def test_only_figure_render_and_cli_modules_draw_or_print():
    offenders = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        relative = path.relative_to(PACKAGE)
        if not allowed(relative):
            found = drawing_and_printing(path)
            if found:
                offenders[str(relative)] = found
    assert not offenders, f"matplotlib imported or print called outside the figure/render/cli modules: {offenders}"


def test_the_walk_finds_what_it_looks_for(tmp_path):
    module = tmp_path / "module.py"
    module.write_text("import numpy\n\ndef f():\n    import matplotlib.pyplot as plt\n"
                      "    from matplotlib.figure import Figure\n    print('x')\n")
    assert drawing_and_printing(module) == ["4: import matplotlib.pyplot", "5: import matplotlib.figure",
                                            "6: print(...)"]
    assert allowed(Path("studies/common/figures/toy2d.py")) and allowed(Path("cli/bench.py"))
    assert not allowed(Path("studies/toy2d.py")) and not allowed(Path("studies/connection/cli/x.py"))
