"""The checks of a robot file (Eq. 9's controllability, the decoupling, ``info``) memoised on disk.

A check is a pure function of the robot file's text, the options given (``--param``, ``--at``,
``--depth``, as written) and stratplan's code, so its report (``to_dict()``: data only) is kept in the
cache folder under a SHA-256 of all of them (and the versions of sympy, numpy and Python). A second
check of an unchanged file then answers from the memo without the symbolic work, and without
importing sympy: this module and :mod:`stratplan.files` import neither sympy nor numpy until a
report has to be computed. A memo is read under the cache folder's rules (:mod:`stratplan.files`)
and used only when it has the shape of the report it stands for; anything else is computed again.
"""
from __future__ import annotations

import hashlib
import json
import sys
import time
from pathlib import Path

from .files import (cache_directory, cache_file, code_digest, folder_problem, package_version, read_private,
                    read_text_file, write_private)

__all__ = ["controllability_report", "decoupling_report", "info_report", "MEMO_FORMAT"]

#: bumped whenever a report's shape or meaning changes
MEMO_FORMAT = 1
#: a memo larger than this is ignored
MAX_MEMO_BYTES = 4_000_000


def controllability_report(path, param: str | None = None, at: str | None = None, depth: int | None = None,
                           warn=None, time_limit: float | None = None) -> dict:
    """:func:`stratplan.analysis.check_controllability` of the robot file at ``path`` as a dict
    (``ControllabilityReport.to_dict()``), from the memo when the same check of the same text was
    made before. ``param`` and ``at`` are the command line's ``K=V,...`` texts; ``warn(message)``
    hears why the disk cache is not used. ``time_limit`` (seconds of the check, None: none): past
    it the report of the strata closed so far, with ``stopped`` (never kept in the memo)."""
    started = time.perf_counter()

    def compute(robot):
        from .analysis import check_controllability
        from .planning.problem import parse_numbers

        deadline = None if time_limit is None else started + time_limit
        return check_controllability(robot, parse_numbers(at, "--at"), depth, deadline, partial=True).to_dict()

    return _report("controllability", path, {"param": param, "at": at, "depth": depth}, compute, warn)


def decoupling_report(path, param: str | None = None, warn=None) -> dict:
    """:func:`stratplan.analysis.check_decoupling` of the robot file at ``path`` as a dict
    (``DecouplingReport.to_dict()``), memoised like :func:`controllability_report`."""
    def compute(robot):
        from .analysis import check_decoupling

        return check_decoupling(robot).to_dict()

    return _report("decoupling", path, {"param": param}, compute, warn)


def info_report(path, param: str | None = None, warn=None) -> dict:
    """:func:`stratplan.info.robot_info` of the robot file at ``path`` (strata, inputs, the P. Hall
    elements with their fields), memoised like :func:`controllability_report`."""
    def compute(robot):
        from .info import robot_info

        return robot_info(robot)

    return _report("info", path, {"param": param}, compute, warn)


def _report(kind, path, options, compute, warn):
    text = read_text_file(path, "robot file")
    memo = _memo_path(kind, Path(path), text, options)
    if memo is not None:
        data = _recall(memo, kind)
        if data is not None:
            return data
    from .model.robot import build_robot
    from .planning.problem import parse_numbers
    from .spec.reader import parse_spec

    robot = build_robot(parse_spec(text, str(path)), parse_numbers(options["param"], "--param"), True)
    if robot.cache.refused and warn is not None:
        warn(robot.cache.refused)
    data = compute(robot)
    if not robot.save_cache() and robot.cache.unwritten and warn is not None:
        warn(robot.cache.unwritten)
    try:  # as data (numpy's numbers as Python's), so that a computed and a recalled report are equal
        body = json.dumps({"format": MEMO_FORMAT, "kind": kind, "report": data}, allow_nan=False)
    except (ValueError, TypeError):
        return data  # a margin of inf, say: not stored
    data = json.loads(body)["report"]
    if memo is not None and SHAPES[kind](data) and "stopped" not in data:  # an undecided check is not kept
        write_private(memo, body)
    return data


def _memo_path(kind, path: Path, text: str, options: dict) -> Path | None:
    folder = cache_directory()
    if folder is None or folder_problem(folder) is not None:
        return None
    parts = (MEMO_FORMAT, kind, package_version(), code_digest(), package_version("sympy"), package_version("numpy"),
             sys.version_info[:2], hashlib.sha256(text.encode()).hexdigest(), sorted(options.items()))
    return cache_file(folder, path.stem, parts, kind, digits=24)


def _recall(memo: Path, kind: str) -> dict | None:
    raw = read_private(memo, MAX_MEMO_BYTES)
    if raw is None:
        return None
    try:
        data = json.loads(raw.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError):
        return None
    if not (isinstance(data, dict) and data.get("format") == MEMO_FORMAT and data.get("kind") == kind):
        return None
    report = data.get("report")
    return report if SHAPES[kind](report) else None


# ---- the shapes of the reports (a memo of any other shape is not used) ------------------------
def _is(value, kind) -> bool:
    return isinstance(value, kind) and not (kind in (int, float) and isinstance(value, bool))


def _number(value) -> bool:
    return _is(value, int) or _is(value, float)


def _strings(value) -> bool:
    return isinstance(value, list) and all(_is(v, str) for v in value)


def _fields(value, spec: dict) -> bool:
    """A dict with exactly these keys, each passing its test."""
    return isinstance(value, dict) and value.keys() == spec.keys() and all(test(value[k]) for k, test in spec.items())


def _controllability_shape(r) -> bool:
    stratum = {"stratum": lambda v: _is(v, str), "contacts": _strings, "rank": lambda v: _is(v, int),
               "depth": lambda v: _is(v, int), "brackets": lambda v: _is(v, int), "complete": lambda v: _is(v, bool)}
    return _fields(r, {
        "robot": lambda v: _is(v, str),
        "point": lambda v: isinstance(v, dict) and all(_is(k, str) and _number(x) for k, x in v.items()),
        "dimension": lambda v: _is(v, int), "rank": lambda v: _is(v, int), "controllable": lambda v: _is(v, bool),
        "missing": _strings, "margin": _number,
        "strata": lambda v: isinstance(v, list) and all(_fields(s, stratum) for s in v)})


def _decoupling_shape(r) -> bool:
    merged = {"field": lambda v: _is(v, str), "owner": lambda v: _is(v, str)}
    coupling = {"a": lambda v: _is(v, str), "b": lambda v: _is(v, str), "bracket": _strings}
    return _fields(r, {
        "robot": lambda v: _is(v, str), "decoupled": lambda v: _is(v, bool),
        "merged": lambda v: isinstance(v, list) and all(_fields(m, merged) for m in v),
        "couplings": lambda v: isinstance(v, list) and all(_fields(c, coupling) for c in v)})


def _info_shape(r) -> bool:
    def element(e):
        spec = {"element": lambda v: _is(v, str), "degree": lambda v: _is(v, int), "field": _strings}
        if isinstance(e, dict) and "merged_into" in e:
            spec["merged_into"] = lambda v: v is None or _is(v, str)
        return _fields(e, spec)

    stratum = {"name": lambda v: _is(v, str), "contacts": _strings, "inputs": _strings, "order": lambda v: _is(v, int),
               "hall_elements": lambda v: isinstance(v, list) and all(element(e) for e in v),
               "zero_elements": lambda v: _is(v, int)}
    return _fields(r, {
        "robot": lambda v: _is(v, str), "description": lambda v: v is None or _is(v, str), "state": _strings,
        "parameters": lambda v: isinstance(v, dict) and all(_is(k, str) and _number(x) for k, x in v.items()),
        "contacts": lambda v: isinstance(v, dict) and all(_is(k, str) and _is(x, str) for k, x in v.items()),
        "inputs": _strings, "strata_total": lambda v: _is(v, int),
        "strata": lambda v: isinstance(v, list) and all(_fields(s, stratum) for s in v)})


SHAPES = {"controllability": _controllability_shape, "decoupling": _decoupling_shape, "info": _info_shape}
