"""The on-disk cache of a robot's symbolic preparation.

Lie brackets, their zero tests, the contact check of each stratum, the relations among bracket fields
and the merge of equal extended fields are pure functions of sympy expressions. A
:class:`SymbolicCache` memoises them by their arguments, and is stored per robot file in one pickle,
named by a digest of the file's text, the parameter values, stratplan's own source code and the
versions of sympy, numpy and Python (the "options" that change the expressions; an order or a task
only adds entries). A second
run on the same file then skips the symbolic work; compiling the numeric functions is lazy and not
cached.

Location: ``$STRATPLAN_CACHE`` if set (``off`` or ``0`` disables the cache), else
``$XDG_CACHE_HOME/stratplan`` or ``~/.cache/stratplan``. The folder is created private (0700); a
cache file is only read when it is owned by the user and not writable by others, since unpickling
a file runs code. Unreadable or stale files are ignored and rewritten, never an error.
"""
from __future__ import annotations

import hashlib
import os
import pickle
import stat
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np
import sympy

__all__ = ["SymbolicCache", "cache_directory", "CACHE_FORMAT"]

#: bumped whenever the meaning of an entry changes
CACHE_FORMAT = 1


def cache_directory() -> Path | None:
    """Where robot caches live, or None when caching is switched off."""
    env = os.environ.get("STRATPLAN_CACHE")
    if env is not None:
        return None if env.strip().lower() in ("", "0", "off", "no", "false") else Path(env).expanduser()
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "stratplan"


@lru_cache(maxsize=1)
def _code_digest() -> str:
    """SHA-256 of stratplan's own source: any change to the code that computes the entries (even
    without a new version number) starts a new cache."""
    h = hashlib.sha256()
    package = Path(__file__).resolve().parents[1]
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


def _package_version() -> str:
    """stratplan's installed version (read from the package metadata, so the cache imports nothing
    of the stages above it)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("stratplan")
    except PackageNotFoundError:
        return "unknown"


class SymbolicCache:
    """Memo of symbolic results, ``get(kind, key, compute)``, optionally backed by a file."""

    def __init__(self, path: Path | None = None):
        self.path = path
        self.entries: dict = {}
        #: in-memory memo keyed by expressions (brackets of equal fields across strata); not saved
        self.scratch: dict = {}
        self.hits = 0
        self.misses = 0
        self.loaded = False
        if path is not None:
            self._load()

    @classmethod
    def for_robot(cls, text_digest: str, name: str, parameters: dict, directory: Path | None = None,
                  enabled: bool = True) -> "SymbolicCache":
        """The cache of one robot file (by the digest of its text) with these parameter values."""
        directory = cache_directory() if directory is None and enabled else directory
        if not enabled or directory is None:
            return cls(None)
        h = hashlib.sha256()
        for part in (CACHE_FORMAT, _package_version(), _code_digest(), sympy.__version__, np.__version__,
                     sys.version_info[:2], text_digest, sorted((k, str(v)) for k, v in parameters.items())):
            h.update(repr(part).encode())
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in name)[:40] or "robot"
        return cls(Path(directory) / f"{safe}-{h.hexdigest()[:20]}.pickle")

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
        try:
            st = self.path.stat()
        except OSError:
            return
        if hasattr(os, "getuid") and (st.st_uid != os.getuid() or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH)):
            return  # not ours, or others may have written it: do not unpickle
        try:
            with open(self.path, "rb") as f:
                data = pickle.load(f)
            if isinstance(data, dict) and data.get("format") == CACHE_FORMAT:
                self.entries.update(data["entries"])
                self.loaded = True
        except Exception:  # a stale or broken cache is recomputed, never an error
            self.entries.clear()

    def save(self) -> bool:
        """Write the entries if anything was computed since loading; False if that was not possible."""
        if self.path is None or self.misses == 0:
            return False
        try:
            self.path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=self.path.parent, prefix=".tmp-", suffix=".pickle")
            try:
                with os.fdopen(fd, "wb") as f:
                    pickle.dump({"format": CACHE_FORMAT, "entries": self.entries}, f,
                                protocol=pickle.HIGHEST_PROTOCOL)
                os.replace(tmp, self.path)
            except BaseException:
                Path(tmp).unlink(missing_ok=True)
                raise
        except (OSError, pickle.PicklingError, RecursionError, TypeError, AttributeError):
            return False
        self.misses = 0
        return True
