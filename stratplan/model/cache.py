"""The on-disk cache of a robot's symbolic preparation, in a data-only format.

Lie brackets, their zero tests, the contact check of each stratum, the relations among bracket fields
and the merge of equal extended fields are pure functions of sympy expressions. A
:class:`SymbolicCache` memoises them by their arguments, and is stored per robot file in one JSON
file, named by a digest of the file's text, the parameter values, stratplan's own source code and the
versions of sympy, numpy and Python (the "options" that change the expressions; an order or a task
only adds entries). A second run on the same file then skips the symbolic work.

The file holds data only, so reading it cannot run code however it was written: numbers, strings,
lists, and expressions as trees of a fixed set of node kinds (integers, rationals, the robot's state
symbols, pi, E, sums, products, powers and the whitelisted functions), rebuilt with sympy's
constructors; entries that do not fit (floats, other functions) are simply not stored. A stored
expression is rebuilt equal, node for node: each node by its own class from its arguments, which
sympy's invariant e == e.func(*e.args) makes exact for evaluated expressions, and the nodes that
break it are not stored (:func:`_expr`). A file is opened once, without following
links and without blocking, and used only when it is a regular file of this user's that others cannot
write, in a folder others cannot write; anything else is ignored (and recomputed), never an error.

Location: ``$STRATPLAN_CACHE`` if set (``off`` or ``0`` disables the cache), else
``$XDG_CACHE_HOME/stratplan`` or ``~/.cache/stratplan``, created private (0700).
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import sympy

from ..files import cache_directory, cache_file, folder_problem, read_private, write_private
from ..files import code_digest as _code_digest
from ..files import package_version as _package_version

__all__ = ["SymbolicCache", "cache_directory", "CACHE_FORMAT", "encode", "decode", "NotStorable"]

#: bumped whenever the meaning of an entry or the file format changes
CACHE_FORMAT = 2
#: a cache file larger than this is ignored
MAX_CACHE_BYTES = 64_000_000
_FUNCTIONS = {f.__name__: f for f in (sympy.sin, sympy.cos, sympy.tan, sympy.asin, sympy.acos, sympy.atan,
                                      sympy.atan2, sympy.sinh, sympy.cosh, sympy.tanh, sympy.exp, sympy.log,
                                      sympy.Abs, sympy.sign)}


# ---- the data-only encoding ---------------------------------------------------------------------
class NotStorable(Exception):
    """A value the data-only format does not hold (it is then computed again next time)."""


def _expr(e, symbols):
    """The tree of e, which decodes to e itself: every node is rebuilt by its own class from its
    arguments, and an evaluated expression satisfies sympy's invariant e == e.func(*e.args). A node
    that evaluation would have rewritten (an unevaluated 2*(x + y), which factor() makes, or a sum
    inside a sum) is refused, as is a symbol that is not the robot's own (it would decode to another)."""
    if e.is_Integer:
        return ["I", str(int(e))]
    if e.is_Rational:
        return ["Q", str(int(e.p)), str(int(e.q))]
    if e.is_Symbol:
        if symbols.get(e.name) != e:  # equal, not the same object: a cleared sympy cache makes new ones
            raise NotStorable("a symbol that is not the robot's")
        return ["S", e.name]
    if e is sympy.pi:
        return ["pi"]
    if e is sympy.E:
        return ["E"]
    if e.is_Add or e.is_Mul:
        unit = sympy.S.Zero if e.is_Add else sympy.S.One
        if len(e.args) < 2 or any(type(a) is type(e) or a is unit for a in e.args) or \
                (e.is_Mul and len(e.args) == 2 and any(a.is_Add for a in e.args)
                 and any(a.is_Rational for a in e.args)):  # Mul(2, x + y) distributes
            raise NotStorable("an unevaluated " + type(e).__name__)
        return ["+" if e.is_Add else "*"] + [_expr(a, symbols) for a in e.args]
    if e.is_Pow:
        if (e.base.is_Number and e.exp.is_Integer) or e.exp is sympy.S.Zero or e.exp is sympy.S.One:
            raise NotStorable("an unevaluated power")
        return ["^", _expr(e.base, symbols), _expr(e.exp, symbols)]
    name = type(e).__name__
    if name in _FUNCTIONS and getattr(e, "func", None) is _FUNCTIONS[name]:
        return [name] + [_expr(a, symbols) for a in e.args]
    raise NotStorable(name)


def _unexpr(t, symbols):
    head, args = t[0], t[1:]
    if head == "I":
        return sympy.Integer(int(args[0]))
    if head == "Q":
        return sympy.Rational(int(args[0]), int(args[1]))
    if head == "S":
        return symbols[args[0]]
    if head == "pi":
        return sympy.pi
    if head == "E":
        return sympy.E
    parts = [_unexpr(a, symbols) for a in args]
    if head == "+":
        return sympy.Add(*parts)
    if head == "*":
        return sympy.Mul(*parts)
    if head == "^":
        return sympy.Pow(*parts)
    return _FUNCTIONS[head](*parts)  # a KeyError for any other name: the file is then ignored


def encode(value, symbols=None, memo=None):
    """JSON-ready data for a cache value (``symbols``: name -> the robot's Symbol) or, with
    ``symbols`` None, a key (no symbols; numpy scalars become Python numbers): None, bools, ints,
    finite floats, strings, lists, tuples, dicts, numpy arrays, sympy matrices and expressions.
    :func:`decode` gives back an equal value of the same types; NotStorable for anything it would not
    (a numpy scalar in a value, whose arithmetic differs from Python's). ``memo``, a dict kept over
    the entries of one save, holds what the tuples of keys and the matrices of values were made
    into: the octopod's 16,452 entries repeat one key prefix of 16 inputs and 283 distinct matrices,
    and encoding each afresh was most of a first check's save."""
    if memo is not None:
        k = value if symbols is None and isinstance(value, tuple) else \
            id(value) if isinstance(value, sympy.MatrixBase) else None
        if k is not None:
            if k not in memo:
                memo[k] = (value, _encode(value, symbols, memo))  # the value kept, so its id is not reused
            return memo[k][1]
    return _encode(value, symbols, memo)


def _encode(value, symbols, memo):
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (np.bool_, np.integer, np.floating)) and symbols is not None:
        raise NotStorable("a numpy scalar")
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        if not np.isfinite(value):
            raise NotStorable("non-finite number")
        return float(value)
    if isinstance(value, tuple):
        return {"T": [encode(v, symbols, memo) for v in value]}
    if isinstance(value, list):
        return [encode(v, symbols, memo) for v in value]
    if isinstance(value, dict):
        return {"D": [[encode(k, symbols, memo), encode(v, symbols, memo)] for k, v in value.items()]}
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "fib" or not np.all(np.isfinite(value)):
            raise NotStorable("array")
        return {"A": [list(value.shape), str(value.dtype), value.ravel().tolist()]}
    if isinstance(value, sympy.MatrixBase):
        return {"M": [value.rows, value.cols, [_expr(e, symbols or {}) for e in value.flat()]]}
    if isinstance(value, sympy.Basic):
        return {"X": _expr(value, symbols or {})}
    raise NotStorable(type(value).__name__)


def decode(data, symbols):
    """The value :func:`encode` made, rebuilt; symbols: name -> sympy Symbol (the robot's state)."""
    if isinstance(data, list):
        return [decode(v, symbols) for v in data]
    if not isinstance(data, dict):
        return data
    (tag, body), = data.items()
    if tag == "T":
        return tuple(decode(v, symbols) for v in body)
    if tag == "D":
        return {decode(k, symbols): decode(v, symbols) for k, v in body}
    if tag == "A":
        shape, dtype, flat = body
        if np.dtype(dtype).kind not in "fib":
            raise ValueError(dtype)
        return np.array(flat, dtype=np.dtype(dtype)).reshape(shape)
    if tag == "M":
        rows, cols, flat = body
        return sympy.Matrix(rows, cols, [_unexpr(t, symbols) for t in flat])
    if tag == "X":
        return _unexpr(body, symbols)
    raise ValueError(tag)


class SymbolicCache:
    """Memo of symbolic results, ``get(kind, key, compute)``, optionally backed by a file."""

    def __init__(self, path: Path | None = None, symbols: dict | None = None):
        self.path = path
        self.symbols = dict(symbols or {})
        self.entries: dict = {}
        #: in-memory memo keyed by expressions (brackets of equal fields across strata); not saved
        self.scratch: dict = {}
        self.hits = 0
        self.misses = 0
        self.loaded = False
        #: why the disk cache is not used (an unsafe folder), or None
        self.refused = None
        #: why the last save could not write the file (a read-only or full disk) and what it costs, or None
        self.unwritten = None
        if path is not None:
            self._load()

    @classmethod
    def for_robot(cls, text_digest: str, name: str, parameters: dict, directory: Path | None = None,
                  enabled: bool = True, symbols: dict | None = None) -> "SymbolicCache":
        """The cache of one robot file (by the digest of its text) with these parameter values."""
        directory = cache_directory() if directory is None and enabled else directory
        if not enabled or directory is None:
            return cls(None, symbols)
        parts = (CACHE_FORMAT, _package_version(), _code_digest(), sympy.__version__, np.__version__,
                 sys.version_info[:2], text_digest, sorted((k, str(v)) for k, v in parameters.items()))
        return cls(cache_file(directory, name, parts), symbols)

    def get(self, kind: str, key, compute):
        k = (kind, key)
        try:
            value = self.entries[k]
        except KeyError:
            self.misses += 1
            value = self.entries[k] = compute()
            return value
        self.hits += 1
        return value

    # ---- disk ---------------------------------------------------------------------------------
    def _load(self):
        self.refused = folder_problem(self.path.parent)
        if self.refused is not None:
            return
        raw = read_private(self.path, MAX_CACHE_BYTES)
        if raw is None:
            return
        try:
            data = json.loads(raw.decode("utf-8"))
            if not isinstance(data, dict) or data.get("format") != CACHE_FORMAT:
                return
            entries = {}
            for kind, key, value in data["entries"]:
                entries[(kind, decode(key, {}))] = decode(value, self.symbols)
        except Exception:  # a stale or broken cache is recomputed, never an error
            return
        self.entries.update(entries)
        self.loaded = True

    def _encoded(self):
        """[kind, key, value] for every entry the data-only format holds exactly (:func:`encode`
        refuses what would not decode equal; a decode and comparison of every entry cost the octopod's
        first check 3.9 of its 18 s). The entries read from the file are encoded again rather than
        kept as read: the octopod's 6 MB file is 87 MB of parsed lists."""
        out, keys, fields = [], {}, {}
        for k, value in self.entries.items():
            try:
                out.append([k[0], encode(k[1], None, keys), encode(value, self.symbols, fields)])
            except (NotStorable, RecursionError):
                continue
        return out

    def save(self) -> bool:
        """Write the entries if anything was computed since loading; False if that was not possible."""
        if self.path is None or self.misses == 0 or self.refused is not None:
            return False
        try:
            text = json.dumps({"format": CACHE_FORMAT, "entries": self._encoded()}, separators=(",", ":"),
                              allow_nan=False)
        except (ValueError, RecursionError, TypeError):
            return False
        why = write_private(self.path, text)
        if why is not None:
            self.unwritten = f"{why}; the symbolic work is done again on every run"
            return False
        self.misses = 0
        return True
