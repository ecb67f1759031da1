"""The layout (README, "Layout"): one folder per stage of the method, data flowing one way.

Every module is import-scanned with :mod:`ast`, imports inside functions included, and the stages
it imports are checked against the rules; no module is over 450 lines."""
import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "stratplan"
SHARED = {"errors", "chebyshev", "files"}  # may be imported by every stage
#: stage -> the stages it may import (besides itself and SHARED)
ALLOWED = {
    "spec": set(),
    "lie": set(),
    "model": {"spec", "lie"},
    "analysis": {"model", "lie", "spec"},
    "replay": {"model", "spec"},
    "planning": {"spec", "model", "lie", "analysis", "replay"},
    "outputs": {"spec", "model", "lie", "analysis", "replay", "planning"},
    "info": {"spec", "model", "lie", "analysis", "replay", "planning"},
    "reports": {"spec", "model", "lie", "analysis", "replay", "planning", "info"},
    "batch": {"spec", "model", "lie", "analysis", "replay", "planning", "outputs", "info", "package"},
    "errors": set(),
    "chebyshev": set(),
    "files": set(),
    "cli": {"spec", "model", "lie", "analysis", "replay", "planning", "outputs", "info", "batch", "reports", "package"},
}


def modules():
    out = [(p, ("stratplan",) + p.relative_to(PACKAGE).with_suffix("").parts) for p in PACKAGE.rglob("*.py")]
    out += [(p, ("stratplan", "cli", p.stem)) for p in (ROOT / "cli").glob("*.py")]
    return out


def stage_of(dotted: tuple) -> str:
    """The stage of a module path such as ('stratplan', 'planning', 'moves')."""
    if len(dotted) == 1 or dotted[1] in ("__init__", "__version__"):
        return "package"
    return dotted[1]


def imported(path: Path, dotted: tuple):
    """Every stratplan module the file imports (absolute or relative, anywhere in the file)."""
    here = dotted[:-1]  # the package the module is in (for __init__.py: the package itself)
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.split(".")[0] == "stratplan":
                    yield tuple(a.name.split(".")), node.lineno
        elif isinstance(node, ast.ImportFrom):
            if node.level == 0:
                if node.module and node.module.split(".")[0] == "stratplan":
                    base = tuple(node.module.split("."))
                else:
                    continue
            else:
                base = here[: len(here) - (node.level - 1)] + (tuple(node.module.split(".")) if node.module else ())
            if node.module is None or len(base) == 1:  # `from . import x`: x may be a module
                for a in node.names:
                    yield base + (a.name,), node.lineno
            else:
                yield base, node.lineno


def test_the_stage_folders_exist():
    for folder in ("spec", "model", "lie", "planning", "outputs"):
        init = PACKAGE / folder / "__init__.py"
        doc = ast.get_docstring(ast.parse(init.read_text()))
        assert doc and len(doc.splitlines()) == 2, folder  # which part of the paper it is, in two lines
    top = {p.stem for p in PACKAGE.glob("*.py")}
    assert top == {"__init__", "analysis", "replay", "info", "reports", "errors", "chebyshev", "files"}
    assert {p.stem for p in (PACKAGE / "batch").glob("*.py")} == {"__init__", "jobs", "run"}


@pytest.mark.parametrize("path, dotted", modules(), ids=lambda v: ".".join(v) if isinstance(v, tuple) else "")
def test_imports_follow_the_data_flow(path, dotted):
    mine = stage_of(dotted)
    if mine == "package":
        return  # stratplan/__init__.py gathers the public API
    for target, line in imported(path, dotted):
        theirs = stage_of(target)
        if theirs == mine or theirs in SHARED:
            continue
        assert theirs in ALLOWED[mine], f"{path.relative_to(ROOT)}:{line} ({mine}) imports {'.'.join(target)} ({theirs})"


@pytest.mark.parametrize("path, dotted", modules(), ids=lambda v: ".".join(v) if isinstance(v, tuple) else "")
def test_no_module_over_450_lines(path, dotted):
    assert len(path.read_text().splitlines()) <= 450, path


def test_the_package_imports_its_api_on_first_use():
    """``import stratplan`` costs nothing (no sympy: a check answered from its memo starts fast);
    every public name and every stage is still there when asked for."""
    import subprocess
    import sys

    code = ("import sys, stratplan; assert 'sympy' not in sys.modules and 'numpy' not in sys.modules; "
            "[getattr(stratplan, n) for n in stratplan.__all__]; "
            "assert stratplan.lie.hall_basis and stratplan.planning.plan is stratplan.plan; "
            "from stratplan import load_robot, SpecError; "
            "assert set(stratplan.__all__) <= set(dir(stratplan)); print('ok')")
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert p.returncode == 0 and p.stdout.strip() == "ok", p.stderr
    p = subprocess.run([sys.executable, "-c", "import stratplan; stratplan.nope"], capture_output=True, text=True)
    assert "has no attribute 'nope'" in p.stderr


def test_every_planted_fault_of_the_mutation_campaign_still_finds_its_text():
    """tests/mutation_campaign.py runs by hand; a change to the code it mutates silently disabled two
    of its mutants (the text to replace was gone). Every mutant's text must occur exactly once."""
    import sys

    sys.path.insert(0, str(Path(__file__).resolve().parent))
    from mutation_campaign import MUTANTS, ROOT

    missing = [name for name, path, old, _ in MUTANTS if (ROOT / path).read_text().count(old) != 1]
    assert not missing, missing


def test_every_package_folder_is_installed():
    """pyproject.toml lists the packages by name: a folder missing there works in an editable install
    and is absent from a wheel (stratplan.batch, when batch.py became a folder)."""
    import re

    listed = set(re.findall(r'"(stratplan[\w.]*)"', (ROOT / "pyproject.toml").read_text().split("[tool.setuptools]")[1]
                            .split("[tool.setuptools.package-dir]")[0]))
    folders = {"stratplan"} | {"stratplan." + ".".join(p.parent.relative_to(PACKAGE).parts)
                               for p in PACKAGE.rglob("__init__.py") if p.parent != PACKAGE}
    assert folders | {"stratplan.cli"} == listed
