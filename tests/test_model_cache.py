"""The disk cache of the symbolic preparation: keyed by the file's text and parameters, skipped
when broken or unsafe, and never changing a result."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
from stratplan import load_robot, plan
from stratplan.model.cache import SymbolicCache, cache_directory

from conftest import assert_replays, replayed_error

ROOT = Path(__file__).resolve().parents[1]
QUADRUPED = ROOT / "robots" / "quadruped.yaml"


def test_second_load_skips_the_symbolic_work_and_plans_the_same(tmp_path):
    first = load_robot(QUADRUPED, cache=tmp_path)
    a = plan(first, "forward")
    assert first.cache.misses > 0 and first.save_cache()
    files = list(tmp_path.glob("quadruped-*.pickle"))
    assert len(files) == 1
    again = load_robot(QUADRUPED, cache=tmp_path)
    assert again.cache.loaded
    b = plan(again, "forward")
    assert again.cache.misses == 0 and again.cache.hits > 0  # every bracket came from the file
    assert not again.save_cache()  # nothing new: the file is not rewritten
    assert assert_replays(a, QUADRUPED, task="forward") < 1e-6 and assert_replays(b, QUADRUPED, task="forward") < 1e-6
    assert [(m.stratum, m.input) for m in a.moves] == [(m.stratum, m.input) for m in b.moves]
    np.testing.assert_array_equal([m.amplitude for m in a.moves], [m.amplitude for m in b.moves])


def test_the_key_is_the_text_and_the_parameters(tmp_path):
    hexapod = (ROOT / "robots" / "hexapod.yaml").read_text()
    (tmp_path / "h.yaml").write_text(hexapod)
    names = set()
    for params in (None, {"l": 0.7}):
        r = load_robot(tmp_path / "h.yaml", params, cache=tmp_path / "c")
        assert assert_replays(plan(r, "straight"), tmp_path / "h.yaml", task="straight") < 1e-6
        r.save_cache()
        names.add(r.cache.path.name)
    (tmp_path / "h.yaml").write_text(hexapod.replace("l: 0.5", "l: 0.6"))
    r = load_robot(tmp_path / "h.yaml", cache=tmp_path / "c")
    assert not r.cache.loaded
    names.add(r.cache.path.name)
    assert len(names) == 3


def test_a_broken_or_foreign_cache_file_is_ignored(tmp_path):
    r = load_robot(QUADRUPED, cache=tmp_path)
    plan(r, "forward")
    r.save_cache()
    path = r.cache.path
    path.write_bytes(b"not a pickle")
    broken = load_robot(QUADRUPED, cache=tmp_path)
    assert not broken.cache.loaded
    result = plan(broken, "forward")
    assert result.converged and assert_replays(result, QUADRUPED, task="forward") < 1e-6
    assert broken.save_cache() and load_robot(QUADRUPED, cache=tmp_path).cache.loaded  # rewritten
    if hasattr(os, "getuid"):
        path.chmod(0o666)  # others could have written it: it must not be unpickled
        assert not load_robot(QUADRUPED, cache=tmp_path).cache.loaded


def test_cache_location_and_switch(monkeypatch, tmp_path):
    monkeypatch.setenv("STRATPLAN_CACHE", "off")
    assert cache_directory() is None
    assert load_robot(QUADRUPED).cache.path is None
    monkeypatch.setenv("STRATPLAN_CACHE", str(tmp_path / "here"))
    assert cache_directory() == tmp_path / "here"
    monkeypatch.delenv("STRATPLAN_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert cache_directory() == tmp_path / "xdg" / "stratplan"
    assert SymbolicCache(None).save() is False


def test_the_cli_writes_the_cache_once(tmp_path):
    env = dict(os.environ, STRATPLAN_CACHE=str(tmp_path / "cache"))
    outs = []
    for k in range(2):
        p = subprocess.run([sys.executable, "-m", "stratplan.cli.main", "plan", str(QUADRUPED), "--task", "turn",
                            "--out", str(tmp_path / f"o{k}"), "--no-plots", "-q"], capture_output=True, text=True,
                           env=env, timeout=300)
        assert p.returncode == 0, p.stderr
        assert replayed_error(tmp_path / f"o{k}", QUADRUPED, task="turn")[1] < 1e-6
        files = list((tmp_path / "cache").iterdir())
        assert len(files) == 1
        outs.append((files[0].stat().st_mtime_ns, (tmp_path / f"o{k}" / "controls.csv").read_text()))
    assert outs[0] == outs[1]  # not rewritten, and the same controls
    assert oct((tmp_path / "cache").stat().st_mode & 0o777) == oct(0o700)
