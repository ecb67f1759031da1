"""Reading a user's file (a robot file, a jobs file): only regular files, capped in bytes before
anything parses them, UTF-8 (a leading byte-order mark is dropped); every failure is one SpecError."""
from __future__ import annotations

import os
import stat
from pathlib import Path

from ..errors import SpecError

__all__ = ["read_text_file", "read_capped", "MAX_FILE_BYTES"]

#: the largest file read (robot and jobs files are a few kB)
MAX_FILE_BYTES = 5_000_000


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
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise SpecError(f"the {what} is not UTF-8 text", source) from None
    return text[1:] if text.startswith("\ufeff") else text
