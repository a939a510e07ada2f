"""Reading the operator's files and writing the project's own, safely: the one place for both rules.

**Reading** (:func:`read_input_text`, :func:`read_input_bytes`): every loader of a file an operator
hands over (missions, camera, pad, board and parameter files, logs to import) goes through here, so
every loader refuses the same things the same way, before reading a byte of content:

- a path that does not exist, a directory, or anything that is not a regular file (a FIFO, a
  device such as ``/dev/zero``, a socket): reading those could block or never end;
- a file larger than the loader's limit (a few MiB for text files): a loader's later checks are
  then bounded in time and memory.

Text is UTF-8, with or without the byte-order mark Windows tools write; line endings are the
parser's business (YAML and JSON read CRLF as they read LF). Each refusal is an :class:`InputFileError`
with the path and the reason in one line; loaders turn it into their own error class.

**Writing** (:func:`write_atomic`): a file is written next to its destination under a temporary
name, flushed to disk and renamed over the destination, so a reader, a crash or a full disk never
leaves half a file where a good one was. An existing file is kept unless the caller says
``overwrite=True`` (the CLI's ``--force``); with ``backup=True`` the old file is renamed to
``NAME.bak`` first.

**YAML** (:func:`load_yaml`): every YAML file the project reads (parameters, pads, boards, missions)
is parsed by one loader: PyYAML's safe loader that also reads ``4e-2`` (no dot) as a number, as
YAML 1.2 does, refuses a key given twice in one mapping (PyYAML would keep the last silently), and
turns nesting too deep for Python's stack into an error instead of a ``RecursionError``.

Layer 0: this module imports nothing of the project.
"""

from __future__ import annotations

import contextlib
import os
import re
import stat
import tempfile
from pathlib import Path
from typing import Any, BinaryIO, Iterator

import yaml

#: the process's umask, read once at import (reading it means setting it, which is not safe once threads run):
#: a new file gets the permissions ``open`` would give it, not mkstemp's 0600
_UMASK = os.umask(0)
os.umask(_UMASK)

#: the default limit for a text file an operator hands over (missions, camera, pad, parameters)
MAX_TEXT_BYTES = 8 * 1024 * 1024


class InputFileError(ValueError):
    """A file cannot be read (missing, not a regular file, too large, not UTF-8), or cannot be written."""


def _human(n: int) -> str:
    for unit, size in (("GiB", 1 << 30), ("MiB", 1 << 20), ("KiB", 1 << 10)):
        if n >= size:
            return f"{n / size:.1f} {unit}"
    return f"{n} bytes"


def read_input_bytes(path: str | os.PathLike, max_bytes: int = MAX_TEXT_BYTES, what: str = "file") -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; :class:`InputFileError` otherwise.

    The file is opened without following it into a blocking open (``O_NONBLOCK``), checked to be a
    regular file on the opened descriptor (no race between the check and the read), and read up to
    one byte past the limit, so a file that grows while it is read is still refused.
    """
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise InputFileError(f"{p}: {what} not found") from None
    except IsADirectoryError:
        raise InputFileError(f"{p}: is a directory, not a {what}") from None
    except PermissionError:
        raise InputFileError(f"{p}: cannot read the {what} (permission denied)") from None
    except OSError as exc:
        raise InputFileError(f"{p}: cannot open the {what} ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise InputFileError(f"{p}: is a directory, not a {what}")
        if not stat.S_ISREG(st.st_mode):
            kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device" if stat.S_ISCHR(st.st_mode)
                    or stat.S_ISBLK(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a regular file")
            raise InputFileError(f"{p}: is {kind}, not a regular {what}; refused before reading")
        if st.st_size > max_bytes:
            raise InputFileError(f"{p}: the {what} is {_human(st.st_size)}, more than the limit of "
                                 f"{_human(max_bytes)}; refused before reading")
        os.set_blocking(fd, True)
        chunks, total = [], 0
        while True:
            chunk = os.read(fd, min(1 << 20, max_bytes + 1 - total))
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > max_bytes:
                raise InputFileError(f"{p}: the {what} grew past the limit of {_human(max_bytes)} while "
                                     "it was read; refused")
        return b"".join(chunks)
    except OSError as exc:
        raise InputFileError(f"{p}: cannot read the {what} ({exc.strerror or exc})") from None
    finally:
        os.close(fd)


def decode_text(data: bytes, path: str | os.PathLike, what: str = "file") -> str:
    """UTF-8 text (a leading byte-order mark dropped); :class:`InputFileError` naming the first bad byte."""
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise InputFileError(f"{path}: not a UTF-8 text {what} (byte 0x{data[exc.start]:02x} at offset "
                             f"{exc.start})") from None


def read_input_text(path: str | os.PathLike, max_bytes: int = MAX_TEXT_BYTES, what: str = "file") -> str:
    """The UTF-8 text of a regular file of at most ``max_bytes`` (see :func:`read_input_bytes`)."""
    return decode_text(read_input_bytes(path, max_bytes, what), path, what)


class _Loader(getattr(yaml, "CSafeLoader", yaml.SafeLoader)):  # type: ignore[misc]
    """The project's YAML loader (see the module docstring); libyaml's parser where PyYAML has it (ten times
    faster on a large or deeply nested file), the same rules either way."""

    def construct_mapping(self, node: yaml.MappingNode, deep: bool = False) -> dict:
        seen: dict[Any, int] = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=True)
            try:
                first = seen.setdefault(key, key_node.start_mark.line + 1)
            except TypeError:  # an unhashable key: the base class says so
                break
            if first != key_node.start_mark.line + 1:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {key!r} is given twice (lines {first} and {key_node.start_mark.line + 1})")
        return super().construct_mapping(node, deep=deep)


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^[-+]?(?:[0-9][0-9_]*)(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"""),
    list("-+0123456789"),
)


def load_yaml(text: str, where: str | os.PathLike, what: str = "file") -> Any:
    """Parse YAML with the project's loader; :class:`InputFileError` (one line, with ``where``) for bad syntax,
    a key given twice, or nesting too deep."""
    try:
        return yaml.load(text, Loader=_Loader)
    except yaml.constructor.ConstructorError as exc:
        mark = exc.problem_mark
        at = f" at line {mark.line + 1}" if mark else ""
        raise InputFileError(f"{where}: {exc.problem}{at}") from None
    except yaml.YAMLError as exc:
        if "nesting depth" in str(getattr(exc, "problem", "")):  # libyaml's own bound (1000 levels)
            raise InputFileError(f"{where}: nested too deeply to be a {what}") from None
        mark = getattr(exc, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        raise InputFileError(f"{where}: not valid YAML{at}") from None
    except RecursionError:  # PyYAML's pure-Python parser, where libyaml is not installed
        raise InputFileError(f"{where}: nested too deeply to be a {what}") from None


@contextlib.contextmanager
def atomic_writer(path: str | os.PathLike, *, overwrite: bool = True, backup: bool = False,
                  mode: int | None = None) -> Iterator[BinaryIO]:
    """A binary file to write ``path`` through, for content too large to hold at once (a repaired log).

    The file is a temporary one beside ``path``; when the ``with`` block ends without an exception it is
    flushed, fsynced and renamed over ``path`` (then the folder is fsynced); on an exception it is removed
    and ``path`` is as it was. ``overwrite``, ``backup`` and ``mode`` as for :func:`write_atomic`.
    """
    p = Path(path)
    if p.exists() and not overwrite:
        raise InputFileError(f"{p}: exists; not overwritten (use --force to replace it)")
    if p.is_dir():
        raise InputFileError(f"{p}: is a directory; cannot write a file there")
    parent = p.parent if str(p.parent) else Path(".")
    try:
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=parent)
    except FileNotFoundError:
        raise InputFileError(f"{p}: cannot write (the folder {parent} does not exist)") from None
    except OSError as exc:
        raise InputFileError(f"{p}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "wb") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_UMASK if mode is None else mode)
        if backup and p.exists():
            os.replace(p, p.with_name(p.name + ".bak"))
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise InputFileError(f"{p}: cannot write ({exc.strerror or exc})") from None
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    try:  # make the rename itself durable; not every file system lets a folder be opened
        dfd = os.open(parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    except OSError:
        pass


def write_atomic(path: str | os.PathLike, data: bytes | str, *, overwrite: bool = True, backup: bool = False,
                 mode: int | None = None) -> Path:
    """Write ``data`` to ``path`` all at once: a temporary file beside it, fsync, rename.

    ``overwrite=False`` refuses (:class:`InputFileError`, saying to use ``--force``) when ``path``
    exists; ``backup=True`` keeps an existing file as ``path.bak``. ``mode`` sets the permission
    bits of the new file (default: the umask's, as ``open`` would). Text is written as UTF-8 with
    the line endings it has. Any failure leaves the destination as it was and names the path.
    """
    payload = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    with atomic_writer(path, overwrite=overwrite, backup=backup, mode=mode) as f:
        f.write(payload)
    return Path(path)
