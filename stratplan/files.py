"""The files stratplan reads and the cache it keeps, safely (no sympy, no numpy: a command that
only needs a memo starts fast).

* A user's file (a robot file, a jobs file): only regular files, capped in bytes before anything
  parses them, UTF-8 (a leading byte-order mark is dropped); every failure is one SpecError.
* The disk cache's folder: ``$STRATPLAN_CACHE`` if set (``off`` or ``0`` disables the cache), else
  ``$XDG_CACHE_HOME/stratplan`` or ``~/.cache/stratplan``, created private (0700). A cache file is
  opened once, without following links and without blocking, and used only when it is a regular file
  of this user's that others cannot write, in a folder others cannot write; it is written whole (a
  temporary file, then a rename), and the folder is kept to :data:`MAX_CACHE_FILES` files and
  :data:`MAX_CACHE_FOLDER_BYTES` bytes, the least recently used removed first.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import re
import stat
import sys
import tempfile
from functools import lru_cache
from pathlib import Path

from .errors import SpecError

__all__ = ["read_text_file", "read_file_bytes", "read_capped", "MAX_FILE_BYTES", "cache_directory", "code_digest", "package_version",
           "is_private", "folder_problem", "read_private", "write_private", "cache_file", "prune", "json_text"]

#: the largest file read (robot and jobs files are a few kB)
MAX_FILE_BYTES = 5_000_000


def json_text(value, indent: int | None = 2) -> str:
    """Strict JSON text of ``value`` (summary.json, job.json): a number that is not finite (an
    overflowed effort, the error of a pass that diverged) is written as null, never as the
    ``Infinity`` or ``NaN`` that Python's json writes by default and other JSON readers refuse."""
    def finite(v):
        if isinstance(v, float):
            return v if math.isfinite(v) else None
        if isinstance(v, dict):
            return {k: finite(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [finite(x) for x in v]
        return v

    return json.dumps(finite(value), indent=indent, allow_nan=False)


def read_capped(fd: int, max_bytes: int) -> bytes | None:
    """All bytes of an open descriptor, or None as soon as there are more than ``max_bytes``."""
    chunks, total = [], 0
    while True:
        chunk = os.read(fd, 1 << 20)
        if not chunk:
            return b"".join(chunks)
        total += len(chunk)
        if total > max_bytes:
            return None
        chunks.append(chunk)


def read_text_file(path, what: str = "file", max_bytes: int = MAX_FILE_BYTES) -> str:
    """The text of ``path``. Refused with one line: a missing file, a folder, anything that is not a
    regular file (a FIFO or a device would block or never end), more than ``max_bytes``, not UTF-8."""
    data = read_file_bytes(path, what, max_bytes)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError(f"the {what} is not UTF-8 text", str(path)) from None
    return text[1:] if text.startswith("\ufeff") else text


def read_file_bytes(path, what: str = "file", max_bytes: int = MAX_FILE_BYTES) -> bytes:
    """The bytes of ``path``, refused as :func:`read_text_file` refuses (without the UTF-8 test)."""
    source = str(path)
    flags = os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(Path(path), flags)
    except FileNotFoundError:
        raise SpecError(f"no such file; check the path of the {what}", source) from None
    except IsADirectoryError:
        raise SpecError(f"is a directory, not a {what}", source) from None
    except OSError as exc:
        raise SpecError(f"cannot read the {what}: {exc.strerror}", source) from None
    try:
        info = os.fstat(fd)  # the file opened, not the path (it may have been swapped since)
        if stat.S_ISDIR(info.st_mode):
            raise SpecError(f"is a directory, not a {what}", source)
        if not stat.S_ISREG(info.st_mode):
            raise SpecError(f"is not a regular file (a pipe or a device?); give the path of a {what}", source)
        if info.st_size > max_bytes:
            raise SpecError(f"the {what} is larger than {max_bytes // 1_000_000} MB", source)
        data = read_capped(fd, max_bytes)
        if data is None:  # it grew while being read
            raise SpecError(f"the {what} is larger than {max_bytes // 1_000_000} MB", source)
    except OSError as exc:
        raise SpecError(f"cannot read the {what}: {exc.strerror}", source) from None
    finally:
        os.close(fd)
    return data


# ---- the cache folder ----------------------------------------------------------------------------
def cache_directory() -> Path | None:
    """Where robot caches live, or None when caching is switched off."""
    env = os.environ.get("STRATPLAN_CACHE")
    if env is not None:
        return None if env.strip().lower() in ("", "0", "off", "no", "false") else Path(env).expanduser()
    xdg = os.environ.get("XDG_CACHE_HOME", "")
    # the XDG rule: a relative path there is invalid and ignored (it made a cache folder in the current one)
    base = Path(xdg) if os.path.isabs(xdg) else Path.home() / ".cache"
    return base / "stratplan"


@lru_cache(maxsize=1)
def code_digest() -> str:
    """SHA-256 of stratplan's own source: any change to the code that computes a cached value (even
    without a new version number) starts a new cache."""
    h = hashlib.sha256()
    package = Path(__file__).resolve().parent
    for path in sorted(package.rglob("*.py")):
        h.update(path.relative_to(package).as_posix().encode())
        h.update(path.read_bytes())
    return h.hexdigest()


@lru_cache(maxsize=None)
def package_version(name: str = "stratplan") -> str:
    """An installed distribution's version, without importing it: from the name of its
    ``<name>-<version>.dist-info`` folder (the wheel and PEP 660 rule for that name) on the first
    entry of sys.path that has one, as importlib.metadata finds it; importlib.metadata itself (15 to
    20 ms to import, a tenth of a warm check) only when no such folder is found."""
    wanted = re.sub(r"[-_.]+", "_", name).lower()
    for entry in sys.path:
        try:
            names = os.listdir(entry or ".")
        except OSError:
            continue
        for folder in names:
            if folder.endswith(".dist-info") and "-" in folder:
                dist, version = folder[:-len(".dist-info")].split("-", 1)
                if re.sub(r"[-_.]+", "_", dist).lower() == wanted and version:
                    return version
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version(name)
    except PackageNotFoundError:
        return "unknown"


def is_private(info) -> bool:
    """Owned by this user and not writable by others (an os.stat result)."""
    if not hasattr(os, "getuid"):
        return True
    return info.st_uid == os.getuid() and not info.st_mode & (stat.S_IWGRP | stat.S_IWOTH)


def folder_problem(folder: Path) -> str | None:
    """Why a cache folder may not be used (not a folder, not yours, writable by others), or None
    (also when it does not exist yet: it is created private when first written)."""
    try:
        info = os.stat(folder)
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"the cache folder {folder} cannot be read ({exc.strerror})"
    if not stat.S_ISDIR(info.st_mode):
        return f"the cache location {folder} is not a folder"
    if not is_private(info):
        return f"the cache folder {folder} is writable by others or not yours; it is not used"
    return None


def read_private(path: Path, max_bytes: int) -> bytes | None:
    """A cache file's bytes, opened once (no links followed, no blocking), checked by fstat on the open
    descriptor: a regular file of this user's that others cannot write, at most ``max_bytes``; else None."""
    flags = os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(path, flags)
    except OSError:
        return None  # missing, a link, or not readable
    try:
        info = os.fstat(fd)  # the file that was opened, whatever the path points at now
        if not stat.S_ISREG(info.st_mode) or not is_private(info) or info.st_size > max_bytes:
            return None
        data = read_capped(fd, max_bytes)
        if data is not None and os.utime in os.supports_fd:
            try:
                os.utime(fd)  # used now: the last to be pruned (its time, not its contents)
            except OSError:
                pass  # a read-only folder: read it all the same
        return data
    except OSError:
        return None
    finally:
        os.close(fd)


def write_private(path: Path, text: str) -> str | None:
    """Write a cache file whole into its private folder (created 0700). Returns None when written,
    else why not (the folder may not be used, or the write failed: a full disk leaves the previous
    file as it was)."""
    try:
        path.parent.mkdir(mode=0o700, parents=True, exist_ok=True)
        problem = folder_problem(path.parent)
        if problem is not None:
            return problem
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w", encoding="utf-8") as f:
                f.write(text)
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    except OSError as exc:
        return f"the cache folder {path.parent} cannot be written ({exc.strerror or exc})"
    prune(path.parent)
    return None


def cache_file(folder: Path, name: str, parts, kind: str | None = None, digits: int = 20) -> Path:
    """The cache file ``<name>-[<kind>-]<digest>.json`` in ``folder``, the digest a SHA-256 of the
    ``parts`` (each by its repr), the name made ASCII: the names :func:`prune` knows as its own."""
    h = hashlib.sha256()
    for part in parts:
        h.update(repr(part).encode())
    safe = "".join(c if (c.isascii() and c.isalnum()) or c in "-_" else "_" for c in name)[:40] or "robot"
    return Path(folder) / f"{safe}-{kind + '-' if kind else ''}{h.hexdigest()[:digits]}.json"


#: the cache folder keeps at most this many files and bytes; the least recently used go first
MAX_CACHE_FILES = 400
MAX_CACHE_FOLDER_BYTES = 256_000_000
#: a temporary file this old was left by a process killed while writing
STALE_SECONDS = 600


#: the names stratplan gives its cache files (SymbolicCache, the reports' memos) and their temporary files:
#: only these are ever pruned, whatever else the folder holds
_CACHE_NAME = re.compile(r"^(?:[A-Za-z0-9_-]{1,40}-(?:(?:controllability|decoupling|info)-)?[0-9a-f]{20,24}"
                         r"|\.tmp-[A-Za-z0-9_]+)\.json$")


def prune(folder: Path, max_files: int = MAX_CACHE_FILES, max_bytes: int = MAX_CACHE_FOLDER_BYTES,
          now: float | None = None) -> list:
    """Keep the cache folder bounded: remove the temporary files of killed writes, then the least
    recently used cache files (regular files of this user's named as stratplan names them, by
    modification time, which a read renews) until at most ``max_files`` and ``max_bytes`` remain.
    Nothing else in the folder is touched. Returns the names removed; never raises."""
    import time

    now = time.time() if now is None else now
    removed, kept = [], []
    try:
        with os.scandir(folder) as entries:
            for e in entries:
                if not _CACHE_NAME.match(e.name):
                    continue
                try:
                    info = e.stat(follow_symlinks=False)
                except OSError:
                    continue
                if not stat.S_ISREG(info.st_mode) or not is_private(info):
                    continue
                if e.name.startswith(".tmp-"):
                    if now - info.st_mtime > STALE_SECONDS:
                        removed.append(e.name)
                    continue
                kept.append((info.st_mtime, e.name, info.st_size))
    except OSError:
        return []
    kept.sort(reverse=True)  # the newest first
    total = 0
    for k, (_, name, size) in enumerate(kept):
        total += size
        if k > 0 and (k >= max_files or total > max_bytes):  # the newest (just written) always stays
            removed.append(name)
    gone = []
    for name in removed:
        try:
            os.unlink(Path(folder) / name)
            gone.append(name)
        except OSError:
            pass
    return gone
