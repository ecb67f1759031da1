"""The disk cache of the symbolic preparation: keyed by the file's text and parameters, skipped
when broken or unsafe, and never changing a result."""
import json
import os
import subprocess
import time
import sys
from pathlib import Path

import numpy as np
import pytest
import sympy
from hypothesis import given, settings, strategies as st
from stratplan import load_robot, plan
from stratplan.model.cache import NotStorable, SymbolicCache, cache_directory, decode, encode

from conftest import assert_replays, replayed_error

ROOT = Path(__file__).resolve().parents[1]
QUADRUPED = ROOT / "robots" / "quadruped.yaml"


def test_second_load_skips_the_symbolic_work_and_plans_the_same(tmp_path):
    first = load_robot(QUADRUPED, cache=tmp_path)
    a = plan(first, "forward")
    assert first.cache.misses > 0 and first.save_cache()
    files = list(tmp_path.glob("quadruped-*.json"))
    assert len(files) == 1
    again = load_robot(QUADRUPED, cache=tmp_path)
    assert again.cache.loaded
    b = plan(again, "forward")
    assert again.cache.misses == 0 and again.cache.hits > 0  # every bracket came from the file
    assert not again.save_cache()  # nothing new: the file is not rewritten
    assert assert_replays(a, QUADRUPED, task="forward") < 1e-6 and assert_replays(b, QUADRUPED, task="forward") < 1e-6
    assert [(m.stratum, m.input) for m in a.moves] == [(m.stratum, m.input) for m in b.moves]
    np.testing.assert_array_equal([m.amplitude for m in a.moves], [m.amplitude for m in b.moves])


def test_every_bracket_with_powers_and_functions_is_stored_and_read_back(tmp_path):
    """The car's brackets hold powers (tan(phi)**2 + 1), quotients and trig functions. An entry that
    does not read back equal is silently not stored (and recomputed every run), so a decoder that
    read powers back wrong cost every run its symbolic work without failing a plan: the second load
    must find every entry."""
    car = ROOT / "robots" / "car.yaml"
    first = load_robot(car, cache=tmp_path)
    plan(first, "sideways", order=4)
    stored = set(first.cache.entries)
    assert first.save_cache() and stored
    again = load_robot(car, cache=tmp_path)
    assert again.cache.loaded and set(again.cache.entries) == stored
    result = plan(again, "sideways", order=4)
    assert again.cache.misses == 0 and again.cache.hits > 0
    assert assert_replays(result, car, task="sideways") < 1e-6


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
        path.chmod(0o666)  # others could have written it: not used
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
    # the XDG rule: a relative XDG_CACHE_HOME is ignored (it made a cache folder in the current folder)
    monkeypatch.setenv("XDG_CACHE_HOME", "relative/dir")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_directory() == tmp_path / "home" / ".cache" / "stratplan"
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
        outs.append((files[0].stat().st_ino, files[0].read_bytes(), (tmp_path / f"o{k}" / "controls.csv").read_text()))
    assert outs[0] == outs[1]  # not rewritten (a rewrite is a new file renamed in), and the same controls
    assert oct((tmp_path / "cache").stat().st_mode & 0o777) == oct(0o700)


def _saved(folder):
    r = load_robot(QUADRUPED, cache=folder)
    plan(r, "forward")
    assert r.save_cache()
    return r.cache.path


def test_the_file_is_data_and_a_planted_expression_cannot_run_code(tmp_path):
    """The format has no code in it: an entry naming a Python callable is not a node kind, and the
    file is then ignored (recomputed); nothing runs."""
    path = _saved(tmp_path)
    data = json.loads(path.read_text())
    assert data["format"] == 2 and all(isinstance(e, list) and len(e) == 3 for e in data["entries"])
    sentinel = tmp_path / "ran"
    kind, key, _ = data["entries"][0]
    data["entries"][0] = [kind, key, {"X": ["__import__", ["S", "os"]]}]
    data["entries"].append(["hall", {"T": ["x"]}, {"X": ["system", ["I", "1"]]}])
    path.write_text(json.dumps(data).replace("\"S\", \"os\"", f"\"S\", \"{sentinel}\""))
    again = load_robot(QUADRUPED, cache=tmp_path)
    assert not again.cache.loaded and not sentinel.exists()
    assert assert_replays(plan(again, "forward"), QUADRUPED, task="forward") < 1e-6


def test_links_fifos_foreign_files_and_open_folders_are_not_read(tmp_path):
    path = _saved(tmp_path / "c")
    good = path.read_bytes()
    # a symbolic link at the cache's name (even to a good copy) is not followed
    copy = tmp_path / "copy.json"
    copy.write_bytes(good)
    path.unlink()
    path.symlink_to(copy)
    assert not load_robot(QUADRUPED, cache=tmp_path / "c").cache.loaded
    # a FIFO there would block open(): it is opened without blocking and refused
    path.unlink()
    os.mkfifo(path)
    started = time.perf_counter()
    assert not load_robot(QUADRUPED, cache=tmp_path / "c").cache.loaded
    assert time.perf_counter() - started < 30
    path.unlink()
    path.write_bytes(good)
    path.chmod(0o600)
    assert load_robot(QUADRUPED, cache=tmp_path / "c").cache.loaded
    if hasattr(os, "getuid") and os.getuid() == 0:  # someone else's file (root can make one)
        os.chown(path, 12345, 12345)
        assert not load_robot(QUADRUPED, cache=tmp_path / "c").cache.loaded
        os.chown(path, 0, 0)
    # a folder others can write is not used at all, for reading or writing
    (tmp_path / "c").chmod(0o777)
    r = load_robot(QUADRUPED, cache=tmp_path / "c")
    assert not r.cache.loaded and r.cache.refused and "writable by others" in r.cache.refused
    plan(r, "forward")
    assert not r.save_cache() and path.read_bytes() == good


def test_a_file_swapped_while_it_is_read_is_read_once(tmp_path):
    """The race of stat-then-open: the loader checks the file it opened (fstat of its descriptor).
    A thread swaps the cache file with a link to someone else's copy as fast as it can; every load
    either reads the good file or ignores it, and none follows the link."""
    import threading

    path = _saved(tmp_path / "c")
    good = path.read_bytes()
    evil = tmp_path / "evil.json"
    planted = json.loads(good)
    planted["entries"].append(["planted", "by someone else", True])  # valid, and recognisable
    evil.write_text(json.dumps(planted))
    evil.chmod(0o600)
    link = tmp_path / "c" / "link.json"
    stop = threading.Event()

    def swap():
        while not stop.is_set():
            try:
                link.unlink(missing_ok=True)
                link.symlink_to(evil)
                os.replace(link, path)  # the cache's name is now a link
                tmp = path.with_suffix(".tmp")
                tmp.write_bytes(good)
                os.replace(tmp, path)  # and a regular file again
            except OSError:
                pass

    t = threading.Thread(target=swap, daemon=True)
    t.start()
    try:
        caches = [load_robot(QUADRUPED, cache=tmp_path / "c").cache for _ in range(40)]
    finally:
        stop.set()
        t.join()
    assert not any(("planted", "by someone else") in c.entries for c in caches)  # the link was never followed
    assert any(c.loaded for c in caches)


def test_the_key_covers_the_source_and_the_versions(tmp_path, monkeypatch):
    """A change to stratplan's code, or to sympy, numpy or Python, names another file: entries made by
    other code are never read."""
    import stratplan.model.cache as cache

    def name():
        return load_robot(QUADRUPED, cache=tmp_path).cache.path.name

    base = name()
    assert base == name()  # the same inputs, the same file
    cache._code_digest.cache_clear()
    monkeypatch.setattr(cache, "_code_digest", lambda: "other source")
    assert name() != base
    monkeypatch.undo()
    cache._code_digest.cache_clear()
    for module, attr in ((cache.sympy, "__version__"), (cache.np, "__version__")):
        monkeypatch.setattr(module, attr, "0.0-other")
        assert name() != base
        monkeypatch.undo()
    monkeypatch.setattr(cache, "_package_version", lambda: "9.9")
    assert name() != base
    monkeypatch.setattr(cache.sys, "version_info", (2, 7, 0))
    assert name() != base


def test_the_cache_folder_is_pruned_least_recently_used_first(tmp_path):
    """A folder of many robots, edits and options stays bounded: the files least recently used go,
    a read renews a file, a killed write's temporary file goes once stale, and nothing that is not a
    cache file of this user's is touched."""
    import time

    from stratplan.files import prune, read_private, write_private

    folder = tmp_path / "cache"
    folder.mkdir(mode=0o700)
    now = time.time()
    for k in range(10):
        f = folder / f"robot{k}-{k:020x}.json"
        f.write_text("{}" + " " * 100)
        os.utime(f, (now - 1000 + k, now - 1000 + k))  # robot0 the oldest
    (folder / "notes.txt").write_text("mine")
    for name in ("settings.json", "robot-mine.json", "a-0123456789abcdef0123.json.bak"):  # the user's, not ours
        (folder / name).write_text("{}")
        os.utime(folder / name, (now - 10 ** 6, now - 10 ** 6))
    stale, fresh = folder / ".tmp-dead.json", folder / ".tmp-live.json"
    for f, age in ((stale, 3600), (fresh, 5)):
        f.write_text("{")
        os.utime(f, (now - age, now - age))
    assert read_private(folder / f"robot0-{0:020x}.json", 1000) is not None  # used now: the newest
    removed = prune(folder, max_files=5, now=now)
    left = sorted(p.name for p in folder.iterdir())
    name = [f"robot{k}-{k:020x}.json" for k in range(10)]
    assert set(removed) == {".tmp-dead.json", *name[1:6]}
    assert left == sorted([".tmp-live.json", "notes.txt", "settings.json", "robot-mine.json",
                           "a-0123456789abcdef0123.json.bak", name[0], *name[6:]])
    assert prune(folder, max_bytes=250, now=now) == [name[8], name[7], name[6]]  # 102 bytes each
    assert sorted(p.name for p in folder.glob("robot?-*")) == [name[0], name[9]]
    assert write_private(folder / f"new-{1:024x}.json", "{}") is None  # every write prunes (the defaults: nothing here)
    assert (folder / f"new-{1:024x}.json").exists() and (folder / "settings.json").exists()


def test_cache_file_names_are_ones_the_pruning_knows(tmp_path):
    from stratplan.files import _CACHE_NAME

    for name in ("hexapod", "röbot with spaces", "x" * 80, ""):
        path = SymbolicCache.for_robot("0" * 64, name, {"l": 0.5}, tmp_path).path
        assert _CACHE_NAME.match(path.name), path.name
    assert _CACHE_NAME.match(_saved(tmp_path / "c").name)


def test_a_cache_file_that_cannot_be_touched_is_still_read(tmp_path, monkeypatch):
    """Renewing a file's time is a courtesy to the pruning: a folder where it fails (read-only) is
    still read."""
    import stratplan.files as files

    f = tmp_path / "robot-0123456789abcdef0123.json"
    f.write_text('{"format": 0}')
    f.chmod(0o600)

    def refuse(*a, **kw):
        raise OSError(30, "Read-only file system")

    monkeypatch.setattr(files.os, "utime", refuse)
    monkeypatch.setattr(files.os, "supports_fd", files.os.supports_fd | {refuse})
    assert files.read_private(f, 1000) == b'{"format": 0}'


def test_a_cache_that_cannot_be_written_is_said_once(tmp_path, monkeypatch, capsys):
    """A read-only or full cache folder was skipped without a word, so every run repeated the symbolic
    work and nobody knew why; now one warning says so (a plan and a check), and the run succeeds."""
    import errno
    import stratplan.files as files
    from stratplan.cli.main import main

    def full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setenv("STRATPLAN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(files.tempfile, "mkstemp", full)
    robot = str(ROOT / "robots" / "unicycle.yaml")
    for argv in (["plan", robot, "--goal", "y=0.2", "--out", str(tmp_path / "o"), "--no-plots", "--quiet"],
                 ["check-controllability", robot]):
        with pytest.raises(SystemExit) as stop:
            main(argv)
        err = capsys.readouterr().err
        assert stop.value.code == 0 and err.count("\n") == 1, err
        assert err == (f"stratplan: warning: the cache folder {tmp_path / 'cache'} cannot be written (No space left "
                       "on device); the symbolic work is done again on every run\n")


# ---- the data-only encoding: what is stored decodes to the value itself ----------------------------
_X = sympy.symbols("x y theta")
_SYMBOLS = {s.name: s for s in _X}
_UNARY = [sympy.sin, sympy.cos, sympy.tan, sympy.exp, sympy.atan, sympy.tanh, sympy.Abs, sympy.sign, sympy.sqrt,
          lambda e: sympy.log(e ** 2 + 1), lambda e: -e, lambda e: e ** 2, lambda e: 1 / (e ** 2 + 2)]
_LEAVES = st.sampled_from(list(_X) + [sympy.Integer(0), sympy.Integer(1), sympy.Integer(-3), sympy.Rational(2, 7),
                                      sympy.pi, sympy.E, sympy.sqrt(2)])


def _expressions():
    """Expressions as the spec reader and the brackets make them: built by evaluating operations."""
    return st.recursive(_LEAVES, lambda inner: st.one_of(
        st.tuples(st.sampled_from(_UNARY), inner).map(lambda t: t[0](t[1])),
        st.tuples(st.sampled_from([sympy.Add, sympy.Mul, lambda a, b: a - b, lambda a, b: a / (b ** 2 + 1),
                                   lambda a, b: sympy.atan2(a, b ** 2 + 1), lambda a, b: sympy.expand(a * b)]),
                  inner, inner).map(lambda t: t[0](t[1], t[2]))), max_leaves=12)


@settings(max_examples=150, deadline=None)
@given(st.lists(_expressions(), min_size=1, max_size=4), st.booleans())
def test_an_encoded_value_decodes_to_itself(exprs, as_matrix):
    """(stop 31) Saving decoded and compared every entry to what was stored (3.9 of the octopod's
    18 s first check); the encoding now relies on sympy's invariant e == e.func(*e.args) for
    evaluated expressions and refuses the nodes that break it. Property: whatever it stores comes
    back equal, node for node (srepr), with the same types."""
    value = (sympy.Matrix(exprs) if as_matrix else exprs[0], True)
    try:
        data = encode(value, _SYMBOLS, {})
    except NotStorable:
        return  # a node the format does not hold (a float, an unevaluated one): computed again next time
    back = decode(json.loads(json.dumps(data)), _SYMBOLS)
    assert type(back) is tuple and back[1] is True
    if as_matrix:
        assert back[0].shape == value[0].shape
        assert [sympy.srepr(e) for e in back[0].flat()] == [sympy.srepr(e) for e in value[0].flat()]
    else:
        assert sympy.srepr(back[0]) == sympy.srepr(value[0])


@pytest.mark.parametrize("value", [
    sympy.factor(2 * _X[0] + 2 * _X[1]),  # 2*(x + y), which Mul(2, x + y) would distribute
    sympy.Mul(3, _X[0] + 1, evaluate=False), sympy.Add(_X[0], sympy.Add(_X[1], _X[2], evaluate=False), evaluate=False),
    sympy.Pow(2, 3, evaluate=False), sympy.Pow(_X[0], 1, evaluate=False), sympy.Mul(1, _X[0], evaluate=False),
    sympy.Symbol("x", positive=True),  # a symbol of that name, but not the robot's
    sympy.Float(0.5) * _X[0], np.float64(1.5), np.int64(2), (_X[0], np.bool_(True)),
])
def test_a_value_that_would_not_decode_to_itself_is_not_stored(value):
    with pytest.raises(NotStorable):
        encode(value, _SYMBOLS, {})


def test_keys_hold_no_symbols_and_repeated_parts_are_encoded_once():
    memo = {}
    prefix = tuple(("stance", f"u{i}") for i in range(16))
    a, b = encode((prefix, 1), None, memo), encode((prefix, 2), None, memo)
    assert a["T"][0] is b["T"][0] and decode(a, {}) == (prefix, 1)
    with pytest.raises(NotStorable):
        encode(("s", _X[0]), None, {})  # a key is decoded without the robot's symbols
    field = sympy.Matrix([sympy.cos(_X[2]), sympy.sin(_X[2]), 0])
    assert encode((field, False), _SYMBOLS, memo)["T"][0] is encode((field, True), _SYMBOLS, memo)["T"][0]


def test_a_symbol_equal_to_the_robots_but_another_object_is_stored():
    """sympy's cache is bounded, so a Symbol made again after many other calls is a new object equal
    to the robot's: the encoder's test of identity (not equality) refused such entries, and a second
    load recomputed 28 of the quadruped's brackets when the tests ran in another order."""
    from sympy.core.cache import clear_cache

    robots = sympy.Symbol("x")
    clear_cache()  # what the bounded cache does in time
    again = sympy.Symbol("x")
    assert again == robots and again is not robots
    field = sympy.Matrix([sympy.cos(again), 2 * again])
    back = decode(json.loads(json.dumps(encode(field, {"x": robots}, {}))), {"x": robots})
    assert back == field
