"""An output folder holds exactly one whole run.

The files of a run are written into a new folder beside the target, which is then swapped with the
target in one rename (``renameat2(RENAME_EXCHANGE)`` on Linux; elsewhere two renames, between which
the target is briefly absent but never mixed) and the old run is removed. A write that fails midway
(a full disk) or a process killed mid-write leaves the previous run as it was; the half-written
folder (``.NAME.stratplan-*``) is removed by the next run. Files get the user's umask. A folder that
holds files stratplan did not write (or a folder under a run file's name) is refused, and a previous
run is removed file by file, never as a tree, so a run never deletes anything else.
"""
from __future__ import annotations

import ctypes
import errno
import os
import shutil
import tempfile
from pathlib import Path

from ..errors import UsageError

__all__ = ["RUN_FILES", "check_output_folder", "replace_folder", "current_umask"]

#: the names a run (or a batch job) writes; a folder with anything else is not ours to replace
RUN_FILES = frozenset({"controls.csv", "trajectory.csv", "summary.json", "path.png", "states.png", "gait.png",
                       "convergence.png", "animation.gif", "inputs.csv", "job.json"})
_STAGING = ".stratplan-"


def _staging_prefix(out: Path) -> str:
    return f".{out.name}{_STAGING}"


def check_output_folder(out) -> Path:
    """``out`` as a Path, or a one-line error when it cannot take a run: not a folder, or holding
    files stratplan did not write."""
    out = Path(out)
    if out.exists() or out.is_symlink():
        if out.is_symlink():  # a run replaces the folder whole: it would replace the link, not fill its target
            raise UsageError(f"the output folder {out} is a symbolic link (to {os.readlink(out)}); give the "
                             "folder itself, or another --out")
        if not out.is_dir():
            raise UsageError(f"the output folder {out} is not a folder; choose another --out")
        try:
            foreign = sorted(_foreign(out))
        except OSError as exc:
            raise UsageError(f"cannot read the output folder {out}: {exc.strerror}; choose another --out") from None
        if foreign:
            more = f" and {len(foreign) - 1} more" if len(foreign) > 1 else ""
            raise UsageError(f"the output folder {out} holds files stratplan did not write ({foreign[0][:60]}"
                             f"{more}); give a new or empty folder with --out")
    return out


def _foreign(folder: Path) -> list:
    """The names in ``folder`` that a run did not write: any other name, and a run file's name held
    by a folder (a folder named summary.json, with a user's files in it, would be removed whole)."""
    with os.scandir(folder) as entries:
        return [e.name + ("/" if e.is_dir(follow_symlinks=False) else "") for e in entries if not _run_file(e)]


def _run_file(entry) -> bool:
    """A scandir entry that a run writes: a run file's name, not held by a folder."""
    return entry.name in RUN_FILES and not entry.is_dir(follow_symlinks=False)


def _remove_run(folder: Path):
    """Remove a previous run's folder: its run files one by one, then the folder if that empties it
    (anything else that appeared there in the meantime is left where it is, never removed)."""
    try:
        with os.scandir(folder) as entries:
            for e in entries:
                if _run_file(e):
                    os.unlink(e.path)
        os.rmdir(folder)
    except OSError:
        pass


def current_umask() -> int:
    """The process's umask (read by setting it, then put back)."""
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths atomically (Linux renameat2); False where that is not available."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        renameat2 = libc.renameat2
    except (OSError, AttributeError):
        return False
    renameat2.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    at_fdcwd, exchange = -100, 2
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), exchange) == 0:
        return True
    code = ctypes.get_errno()
    if code in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP if hasattr(errno, "ENOTSUP") else errno.EINVAL):
        return False
    raise OSError(code, os.strerror(code), str(b))


def _clean_stale(out: Path):
    """Remove staging folders a killed run left beside ``out`` (only ours: run files inside)."""
    prefix = _staging_prefix(out)
    try:
        siblings = list(out.parent.iterdir())
    except OSError:
        return
    for p in siblings:
        if p.name.startswith(prefix) and p.is_dir() and not p.is_symlink():
            try:
                if not _foreign(p):
                    _remove_run(p)
            except OSError:
                pass


def replace_folder(out, files: dict) -> dict:
    """Make ``out`` hold exactly ``files`` ({name: bytes}), in one swap; returns {name: path}."""
    out = check_output_folder(out)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create the output folder {out}: {exc.strerror}; choose another --out") from None
    _clean_stale(out)
    try:
        staging = Path(tempfile.mkdtemp(prefix=_staging_prefix(out), dir=out.parent))
    except OSError as exc:
        raise UsageError(f"cannot create the output folder {out}: {exc.strerror}; choose another --out") from None
    mask = current_umask()
    try:
        os.chmod(staging, 0o777 & ~mask)
        for name, data in files.items():
            fd = os.open(staging / name, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)  # the umask applies
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
        if not out.exists():
            os.rename(staging, out)
        elif _exchange(staging, out):
            _remove_run(staging)  # it now holds the previous run
        else:
            old = Path(tempfile.mkdtemp(prefix=_staging_prefix(out), dir=out.parent))
            os.rmdir(old)
            os.rename(out, old)
            os.rename(staging, out)
            _remove_run(old)
    except OSError as exc:
        shutil.rmtree(staging, ignore_errors=True)
        if exc.errno in (errno.ENOENT, errno.EEXIST, errno.ENOTEMPTY):  # the folder moved under us
            raise UsageError(f"cannot write the outputs into {out}: it changed while this run wrote it (another run "
                             "writing the same folder?); it holds one whole run; run again or choose another --out") \
                from None
        raise UsageError(f"cannot write the outputs into {out}: {exc.strerror}; the previous outputs are kept; "
                         "free some space or choose another --out") from None
    except BaseException:
        shutil.rmtree(staging, ignore_errors=True)
        raise
    return {name: out / name for name in files}
