"""The memo of the checks (stratplan.reports): a second check of an unchanged file answers from the
cache folder, the same answer byte for byte, without importing sympy; anything that does not fit
(another text, other options, a memo of the wrong shape or not the user's own) is computed again."""
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from stratplan.files import _CACHE_NAME
from stratplan.reports import MEMO_FORMAT, controllability_report, decoupling_report, info_report

ROOT = Path(__file__).resolve().parents[1]
#: prints on stderr, when the command ends, whether sympy was imported
PROBE = ("import atexit, sys; atexit.register(lambda: print('sympy imported' if 'sympy' in sys.modules else "
         "'no sympy', file=sys.stderr)); from stratplan.cli.main import main; main()")


def check(cache, *args):
    env = dict(os.environ, STRATPLAN_CACHE=str(cache))
    p = subprocess.run([sys.executable, "-c", PROBE, *map(str, args)], capture_output=True, text=True, env=env,
                       cwd=ROOT, timeout=300)
    return p.returncode, p.stdout, p.stderr


CASES = [("check-controllability", "robots/hexapod.yaml"),
         ("check-controllability", "robots/heisenberg.yaml", "--depth", "1", "--json"),  # not controllable: exit 1
         ("check-controllability", "robots/car.yaml", "--at", "theta=0.3,phi=-0.2"),
         ("check-decoupling", "robots/fingers.yaml"),  # coupled: exit 1
         ("check-decoupling", "robots/hexapod.yaml", "--param", "l=0.7", "--json"),
         ("info", "robots/car.yaml"), ("info", "robots/quadruped.yaml", "--json")]  # a leg template


@pytest.mark.parametrize("args", CASES, ids=lambda a: " ".join(a))
def test_a_second_check_answers_from_the_memo_the_same_without_sympy(tmp_path, args):
    code, out, err = check("off", *args)  # no cache at all: the reference
    assert "sympy imported" in err
    first = check(tmp_path / "cache", *args)
    second = check(tmp_path / "cache", *args)
    assert first[:2] == second[:2] == (code, out)
    assert "sympy imported" in first[2] and second[2].strip() == "no sympy"
    assert code in (0, 1) and out


def test_another_text_or_other_options_are_checked_again(tmp_path):
    cache = tmp_path / "cache"
    robot = tmp_path / "heis.yaml"
    robot.write_text((ROOT / "robots/heisenberg.yaml").read_text())
    assert check(cache, "check-controllability", robot)[0] == 0
    assert check(cache, "check-controllability", robot, "--depth", "1")[0] == 1  # other options: computed
    text = robot.read_text()
    robot.write_text(text.replace("order: 2", "order: 2\n# an edit"))
    code, _, err = check(cache, "check-controllability", robot)
    assert code == 0 and "sympy imported" in err  # another text: computed again
    bad = check(cache, "check-controllability", robot, "--at", "q=1")  # an error is never memoised
    assert bad[0] == 2 and "not a state coordinate" in bad[2]
    assert check(cache, "check-controllability", robot, "--at", "q=1")[0] == 2


def memo_files(cache, kind):
    return sorted(cache.glob(f"*-{kind}-*.json"))


@pytest.mark.parametrize("robot", sorted((ROOT / "robots").glob("*.yaml")), ids=lambda p: p.stem)
def test_every_library_report_has_the_memo_shape(robot, tmp_path, monkeypatch):
    """A report that failed its own shape test would silently never be memoised."""
    monkeypatch.setenv("STRATPLAN_CACHE", str(tmp_path))
    for kind, report in (("controllability", controllability_report), ("decoupling", decoupling_report),
                         ("info", info_report)):
        first = report(robot)
        assert len(memo_files(tmp_path, kind)) == 1, kind
        assert _CACHE_NAME.match(memo_files(tmp_path, kind)[0].name)  # a name the pruning knows as its own
        assert report(robot) == json.loads(json.dumps(first))  # recalled: the same data


def test_a_memo_that_does_not_fit_or_is_not_private_is_not_used(tmp_path, monkeypatch):
    monkeypatch.setenv("STRATPLAN_CACHE", str(tmp_path))
    robot = ROOT / "robots/heisenberg.yaml"
    truth = controllability_report(robot)
    memo, = memo_files(tmp_path, "controllability")
    stored = json.loads(memo.read_text())
    assert stored["format"] == MEMO_FORMAT and stored["report"] == json.loads(json.dumps(truth))

    def planted(report, mode=0o600):
        memo.write_text(json.dumps({"format": MEMO_FORMAT, "kind": "controllability", "report": report}))
        memo.chmod(mode)

    lie = dict(stored["report"], controllable=False, rank=2)
    for report in (dict(lie, rank="2"), dict(lie, extra=1), {k: v for k, v in lie.items() if k != "margin"},
                   dict(lie, strata=[{"stratum": 1}]), [lie], "controllable"):
        planted(report)
        assert controllability_report(robot) == truth  # the wrong shape: computed (and stored) again
    planted(lie, 0o666)  # someone else could have written it
    assert controllability_report(robot) == truth
    planted(lie)
    os.rename(memo, tmp_path / "elsewhere.json")
    memo.symlink_to(tmp_path / "elsewhere.json")  # a link is not followed
    assert controllability_report(robot) == truth
    memo.unlink()
    memo.write_bytes(b"\xff{not json")
    assert controllability_report(robot) == truth
    planted(lie)  # the user's own file of the right shape is the user's word
    assert controllability_report(robot)["controllable"] is False


def test_no_memo_when_the_cache_is_off_or_the_folder_is_not_private(tmp_path, monkeypatch):
    monkeypatch.setenv("STRATPLAN_CACHE", "off")
    assert controllability_report(ROOT / "robots/unicycle.yaml")["controllable"]
    folder = tmp_path / "shared"
    folder.mkdir(mode=0o777)
    folder.chmod(0o777)
    monkeypatch.setenv("STRATPLAN_CACHE", str(folder))
    warnings = []
    assert controllability_report(ROOT / "robots/unicycle.yaml", warn=warnings.append)["controllable"]
    assert not list(folder.iterdir()) and warnings and "writable by others" in warnings[0]


def test_a_memo_that_is_a_fifo_a_folder_huge_or_deep_is_ignored_and_a_full_disk_keeps_the_answer(tmp_path,
                                                                                                  monkeypatch):
    import stratplan.files as files

    monkeypatch.setenv("STRATPLAN_CACHE", str(tmp_path))
    robot = ROOT / "robots/unicycle.yaml"
    truth = decoupling_report(robot)
    memo, = memo_files(tmp_path, "decoupling")
    memo.unlink()
    os.mkfifo(memo)  # opened without blocking, and not a regular file
    assert decoupling_report(robot) == truth
    memo.unlink()
    memo.mkdir()
    assert decoupling_report(robot) == truth
    memo.rmdir()
    memo.write_text("[" * 100_000 + "]" * 100_000)  # too deep for the parser
    assert decoupling_report(robot) == truth
    monkeypatch.setattr("stratplan.reports.MAX_MEMO_BYTES", 100)
    memo.write_text(json.dumps({"format": MEMO_FORMAT, "kind": "decoupling", "report": dict(truth, robot="x" * 200)}))
    memo.chmod(0o600)
    assert decoupling_report(robot) == truth  # larger than the cap: not read
    memo.unlink()

    def full(*a, **kw):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(files.tempfile, "mkstemp", full)
    assert decoupling_report(robot) == truth  # answered; nothing half-written left behind
    assert not memo_files(tmp_path, "decoupling") and not list(tmp_path.glob(".tmp-*"))


def test_package_versions_match_importlib_metadata():
    """The memo keys read versions from the dist-info folders' names (no importlib.metadata on a
    warm check); they must be what importlib.metadata reports, and "unknown" for no distribution."""
    from importlib.metadata import version

    from stratplan.files import package_version

    for name in ("stratplan", "sympy", "numpy", "PyYAML", "pyyaml", "click"):
        assert package_version(name) == version(name)
    assert package_version("no_such_distribution_here") == "unknown"
