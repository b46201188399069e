"""Bounded, typed reading of the files a user names: scenario, system and SSP files, FMUs.

Every path is checked with ``stat`` before it is opened: anything but a regular file (a
directory, a FIFO, a device such as ``/dev/zero``, a socket) is refused, so that no read
blocks or runs without end. The files are then read with these limits, each refused with
one line naming the file (:class:`~orchestration.errors.InputFileError`, exit status 2):

- ``MAX_INPUT_BYTES``: a scenario, system, ``.ssd`` or ``.ssv`` file;
- ``MAX_NESTING``: the nesting depth of a JSON or TOML document (tables and arrays);
- ``MAX_ARCHIVE_MEMBERS`` and ``MAX_ARCHIVE_BYTES``: the members of an FMU or SSP archive
  and their total uncompressed size, read from the zip directory before anything is
  unpacked (a zip bomb is refused without inflating it);
- ``MAX_MODEL_DESCRIPTION_BYTES``: an FMU's ``modelDescription.xml``.
"""

from __future__ import annotations

import json
import os
import stat
import tomllib
import zipfile
from pathlib import Path
from typing import Any

from .errors import InputFileError

MAX_INPUT_BYTES = 16 * 2**20  # [bytes] a scenario, system, .ssd or .ssv file
MAX_NESTING = 64  # tables/arrays inside one another in a JSON or TOML document
MAX_ARCHIVE_MEMBERS = 10_000  # members of an FMU or SSP archive
MAX_ARCHIVE_BYTES = 2**30  # [bytes] total uncompressed size of an FMU or SSP archive
MAX_MODEL_DESCRIPTION_BYTES = 64 * 2**20  # [bytes] an FMU's modelDescription.xml
MODEL_DESCRIPTION = "modelDescription.xml"

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _mib(n: int) -> str:
    return f"{n / 2**20:g} MiB"


def _label(path: Path | str, where: str | None, name: str | None = None) -> str:
    shown = name if name is not None else str(path)
    return f"{where}: {shown}" if where else shown


def _kind(mode: int) -> str:
    for test, name in _KINDS:
        if test(mode):
            return name
    return "a special file"


def require_regular_file(
    path: Path | str, where: str | None = None, name: str | None = None
) -> os.stat_result:
    """``stat`` of ``path`` (symbolic links followed), refusing all but a regular file.

    Parameters
    ----------
    path : path-like
        The file.
    where : str, optional
        Start of the message before the path (the file's role, e.g. ``"--controller"``).
    name : str, optional
        How messages name the file [its path] (a member of an unpacked archive).

    Raises
    ------
    InputFileError
        No such file, or not a regular file (the message says what it is).
    """
    label = _label(path, where, name)
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputFileError(f"{label}: file not found") from None
    except OSError as e:
        raise InputFileError(f"{label}: cannot read: {e.strerror or e}") from None
    if not stat.S_ISREG(st.st_mode):
        raise InputFileError(f"{label}: {_kind(st.st_mode)}, not a regular file")
    return st


def _open_regular(path: Path | str, where: str | None, name: str | None = None) -> int:
    """A read-only descriptor of the regular file ``path`` (checked again after opening,
    with ``O_NONBLOCK``, so that a file swapped for a FIFO cannot block the open)."""
    require_regular_file(path, where, name)
    label = _label(path, where, name)
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise InputFileError(f"{label}: cannot read: {e.strerror or e}") from None
    st = os.fstat(fd)
    if not stat.S_ISREG(st.st_mode):
        os.close(fd)
        raise InputFileError(f"{label}: {_kind(st.st_mode)}, not a regular file")
    return fd


def read_bytes(
    path: Path | str,
    where: str | None = None,
    limit: int = MAX_INPUT_BYTES,
    name: str | None = None,
) -> bytes:
    """The content of the regular file ``path``, at most ``limit`` bytes (``where`` and
    ``name`` as for :func:`require_regular_file`).

    Raises
    ------
    InputFileError
        Not a regular file, unreadable, or larger than ``limit``.
    """
    fd = _open_regular(path, where, name)
    label = _label(path, where, name)
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if size > limit:
            raise InputFileError(f"{label}: {_mib(size)} is larger than the {_mib(limit)} limit")
        data = f.read(limit + 1)
    if len(data) > limit:
        raise InputFileError(f"{label}: larger than the {_mib(limit)} limit")
    return data


def nesting_depth(data: Any) -> int:
    """Depth of tables/arrays in a parsed JSON or TOML value (a scalar: 0), level by level
    (no recursion; stops counting past ``MAX_NESTING``)."""
    depth = 0
    level = [data] if isinstance(data, (dict, list)) else []
    while level and depth <= MAX_NESTING:
        depth += 1
        level = [
            c
            for node in level
            for c in (node.values() if isinstance(node, dict) else node)
            if isinstance(c, (dict, list))
        ]
    return depth


def load_document(path: Path | str, what: str) -> dict[str, Any]:
    """A TOML or JSON document (``.json``: JSON, anything else TOML) as a dict.

    Parameters
    ----------
    path : path-like
        The file, read with :func:`read_bytes`.
    what : str
        What the file should be, for messages (``"scenario file"``, ``"system file"``).

    Raises
    ------
    InputFileError
        Not a regular file, too large, or nested deeper than ``MAX_NESTING``.
    SystemFileError
        Not valid JSON/TOML (the parser's message), or the top level is not a table.
    """
    from .errors import SystemFileError

    path = Path(path)
    text = read_bytes(path)
    is_json = path.suffix.lower() == ".json"
    fmt = "JSON" if is_json else "TOML"
    try:
        data = json.loads(text) if is_json else tomllib.loads(text.decode("utf-8"))
    except RecursionError:
        raise InputFileError(
            f"{path}: nested deeper than the limit of {MAX_NESTING} tables/arrays"
        ) from None
    except (ValueError, UnicodeDecodeError) as e:  # JSONDecodeError, TOMLDecodeError, ...
        detail = " ".join(str(e).split())
        raise SystemFileError(f"{path}: not a valid {what} (not valid {fmt}: {detail})") from None
    if nesting_depth(data) > MAX_NESTING:
        raise InputFileError(f"{path}: nested deeper than the limit of {MAX_NESTING} tables/arrays")
    if not isinstance(data, dict):
        raise SystemFileError(f"{path}: the top level must be a table/object")
    return data


def _zip_members(path: Path | str, where: str | None, what: str) -> list[zipfile.ZipInfo]:
    label = _label(path, where)
    fd = _open_regular(path, where)
    with os.fdopen(fd, "rb") as f:
        try:
            with zipfile.ZipFile(f) as z:
                infos = z.infolist()
        except (zipfile.BadZipFile, zipfile.LargeZipFile, ValueError, OSError, EOFError) as e:
            raise InputFileError(f"{label}: not {what}: {e}") from None
    if len(infos) > MAX_ARCHIVE_MEMBERS:
        raise InputFileError(
            f"{label}: {len(infos)} members, more than the limit of {MAX_ARCHIVE_MEMBERS}"
        )
    total = sum(i.file_size for i in infos)
    if total > MAX_ARCHIVE_BYTES:
        raise InputFileError(
            f"{label}: unpacks to {_mib(total)}, more than the {_mib(MAX_ARCHIVE_BYTES)} limit"
        )
    return infos


def check_archive(path: Path | str, where: str | None = None, what: str = "a zip archive") -> None:
    """Refuse a zip archive that is not a regular file, not a zip, or a zip bomb.

    Reads only the zip's central directory: at most ``MAX_ARCHIVE_MEMBERS`` members of at
    most ``MAX_ARCHIVE_BYTES`` in total, uncompressed (Python's ``zipfile``, which fmpy
    uses, never inflates a member beyond the size the directory declares).

    Parameters
    ----------
    path : path-like
        The archive.
    where : str, optional
        Start of the message before the path.
    what : str
        What the file should be (``"a zip archive"``, ``"an SSP archive"``).

    Raises
    ------
    InputFileError
        One line naming ``where`` and the file.
    """
    _zip_members(path, where, what)


def check_fmu(path: Path | str, where: str | None = None) -> None:
    """Refuse what cannot be an FMU before fmpy opens it: not a regular file, not a zip,
    a zip bomb (see :func:`check_archive`), or no or an oversized ``modelDescription.xml``.

    Raises
    ------
    InputFileError
        One line naming ``where`` and the file.
    """
    label = _label(path, where)
    infos = {i.filename: i for i in _zip_members(path, where, "an FMU (not a zip archive)")}
    md = infos.get(MODEL_DESCRIPTION)
    if md is None:
        raise InputFileError(f"{label}: not an FMU (no {MODEL_DESCRIPTION} in the archive)")
    if md.file_size > MAX_MODEL_DESCRIPTION_BYTES:
        raise InputFileError(
            f"{label}: {MODEL_DESCRIPTION} of {_mib(md.file_size)} is larger than the "
            f"{_mib(MAX_MODEL_DESCRIPTION_BYTES)} limit"
        )
