"""The tutorial shows commands with what they print: each is run again on a copy of robots/ and its
output compared line by line, numbers in scientific notation masked (their last digits follow the
machine's round-off); a change to what the commands print must be carried into the tutorial."""
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TUTORIAL = ROOT / "docs" / "tutorial.md"
_NUMBER = re.compile(r"-?\d\.\d+e[-+]\d+")


def fenced_blocks(doc: Path, language: str = ""):
    """(line number, text) of each fenced block of ``doc`` opened with ```language (every fence
    pairs with the next, whatever its language)."""
    block = None
    for number, line in enumerate(doc.read_text().split("\n"), start=1):
        if line.strip().startswith("```"):
            if block is None:
                block, start, opened = [], number, line.strip()[3:].strip()
                continue
            if opened == language:
                yield start, "\n".join(block)
            block = None
        elif block is not None:
            block.append(line)


def examples():
    """(command, expected lines) for each block of the tutorial that begins with ``$ stratplan``."""
    out = []
    for _, text in fenced_blocks(TUTORIAL):
        lines = text.split("\n")
        if lines[0].startswith("$ stratplan ") and len(lines) > 1:
            out.append((lines[0][2:], lines[1:]))
    return out


def masked(lines):
    return [_NUMBER.sub("<number>", line.rstrip()) for line in lines]


def test_the_tutorial_has_examples():
    assert len(examples()) >= 4


@pytest.mark.parametrize("command, expected", examples(), ids=lambda v: v if isinstance(v, str) else "")
def test_a_tutorial_command_prints_what_the_tutorial_shows(tmp_path, command, expected):
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    args = shlex.split(command)[1:]
    p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", *args], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300)
    assert masked(p.stdout.rstrip("\n").split("\n")) == masked(expected), p.stdout + p.stderr


def python_examples():
    """The ``python`` blocks of the README and the tutorial, as (where, code)."""
    return [(f"{doc.name}:{start}", text) for doc in (ROOT / "README.md", TUTORIAL)
            for start, text in fenced_blocks(doc, "python")]


@pytest.mark.parametrize("where, code", python_examples(), ids=lambda v: v if ":" in str(v) and len(v) < 40 else "")
def test_the_python_examples_run(tmp_path, where, code):
    (tmp_path / "robots").symlink_to(ROOT / "robots")
    p = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, f"{where}: {p.stderr[-2000:]}"


def robot_examples():
    """The ``yaml`` blocks of the README and docs/ that are whole robot files (a state, and strata or
    legs), as (where, text)."""
    import yaml

    out = []
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for start, text in fenced_blocks(doc, "yaml"):
            data = yaml.safe_load(text)
            if isinstance(data, dict) and "state" in data and ("strata" in data or "legs" in data):
                out.append((f"{doc.name}:{start}", text))
    return out


@pytest.mark.parametrize("where, text", robot_examples(), ids=lambda v: v if ":" in str(v) and len(v) < 40 else "")
def test_the_robot_files_shown_load_and_are_controllable(tmp_path, where, text):
    from stratplan import check_controllability, load_robot

    path = tmp_path / "shown.yaml"
    path.write_text(text)
    assert check_controllability(load_robot(path, cache=False)).controllable, where


def test_the_jobs_files_shown_run(tmp_path):
    """(stop 35) The YAML jobs files of the README and docs/ (a mapping with ``jobs:``) run as shown,
    on the library's robots, and every job ends ok (the README's sweep of a leg's limit was first
    written on the hexapod's straight task, whose fixed segments leave the limit: every job failed)."""
    import textwrap

    import yaml

    from stratplan.batch import read_jobs, run_batch

    (tmp_path / "robots").symlink_to(ROOT / "robots")
    shown = 0
    for doc in [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]:
        for start, text in fenced_blocks(doc, "yaml"):
            text = textwrap.dedent(text)
            data = yaml.safe_load(text)
            if not (isinstance(data, dict) and "jobs" in data):
                continue
            shown += 1
            f = tmp_path / f"{doc.stem}_{start}.yaml"
            f.write_text(text)
            report = run_batch(read_jobs(f), tmp_path / f"out_{doc.stem}_{start}", plots=False)
            bad = [(r["id"], r["message"]) for r in report["rows"] if r["status"] != "ok"]
            assert not bad, f"{doc.name}:{start}: {bad}"
    assert shown >= 1


@pytest.mark.parametrize("path", sorted((ROOT / "docs" / "examples").glob("*.yaml")), ids=lambda p: p.name)
def test_the_example_robots_of_the_tutorial_load_and_are_controllable(path):
    """docs/examples/ holds the robots docs/tutorial.md measures in its section 8."""
    from stratplan import check_controllability, load_robot

    assert check_controllability(load_robot(path, cache=False)).controllable
    assert path.name in TUTORIAL.read_text()
