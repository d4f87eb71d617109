"""Bounded readers for untrusted demo inputs: ``.npz`` archives, and their messages.

``read_npz`` never lets zipfile or numpy allocate from a claim in the file. It stats the path
before opening it (folders, devices, pipes and files over ``max_demo_file_bytes`` are refused),
refuses a zip directory too large for a demo, and reads every member's ``.npy`` header from the
zip stream with ``numpy.lib.format``. Each header must declare a plain bool, integer or float
dtype (no object arrays, so never a pickle; a 0-d string only for a text member), at most
``max_frames`` rows, and exactly the bytes the zip member holds uncompressed; the declared
sizes summed must fit ``max_demo_array_bytes``. Only then is an array allocated and filled,
from a stream that stops at the declared size, so a decompression bomb inflates no further.
Only stored and deflated members are read; encrypted ones are refused. Each member's CRC is
checked as it is read to its end.
"""

from __future__ import annotations

import io
import math
import os
import reprlib
import stat
import struct
import tokenize
import zipfile
import zlib
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
from numpy.lib import format as npy_format
from numpy.typing import NDArray

from demobridge_env.errors import InvalidDemoError, ResourceLimitError
from demobridge_env.limits import check_file_size, limit_hint, limits

Report = Callable[[str, str], None]  # (array key, message)

# What the stdlib zip/zlib code and numpy's .npy reader raise on hostile bytes.
PARSE_ERRORS = (
    OverflowError, RecursionError, MemoryError, RuntimeError, NotImplementedError, OSError,
    UnicodeError, EOFError, ValueError, TypeError, SyntaxError, zipfile.BadZipFile, zlib.error,
    struct.error, tokenize.TokenError,
)  # fmt: skip
MAX_TEXT_CHARS = 1_000_000  # a 0-d string member (a demo's JSON header)
_METHODS = {zipfile.ZIP_STORED: "stored", zipfile.ZIP_DEFLATED: "deflate"}
_MAX_NPY_HEADER_BYTES = 65_536  # numpy itself refuses headers over 10,000 characters
_DIRECTORY_ENTRY_BYTES = 1024  # generous for one zip directory entry of a demo array
_CHUNK_BYTES = 1 << 20
_EOCD, _ZIP64_LOCATOR, _ZIP64_EOCD = b"PK\x05\x06", b"PK\x06\x07", b"PK\x06\x06"


@dataclass(frozen=True)
class _Member:
    info: zipfile.ZipInfo
    key: str
    shape: tuple[int, ...]
    fortran_order: bool
    dtype: np.dtype[Any]
    data_offset: int  # bytes of magic and header before the array data
    nbytes: int


def short_repr(value: object) -> str:
    """``repr(value)`` cut to ``max_value_chars`` characters."""
    n = limits().max_value_chars
    try:
        return shorten(reprlib.Repr(maxstring=n, maxother=n, maxlong=n, maxlevel=3).repr(value))
    except ValueError:  # an int too long to print
        return f"<{type(value).__name__} too long to show>"


def shorten(text: str) -> str:
    """``text`` cut to ``max_value_chars`` characters."""
    n = limits().max_value_chars
    return text if len(text) <= n else text[: max(n - 3, 0)] + "..."


def capped(source: str, lines: Sequence[str]) -> list[str]:
    """The first ``max_problems_listed`` lines, then one saying how many more there are."""
    n = limits().max_problems_listed
    if len(lines) <= n:
        return list(lines)
    return [*lines[:n], f"{source}: and {len(lines) - n} more problem(s) (max_problems_listed)"]


def limit_error(source: str, what: str, value: int, limit_name: str) -> ResourceLimitError:
    limit = getattr(limits(), limit_name)
    return ResourceLimitError(
        f"{source}: {what} is {value:,}, over the limit of {limit:,} ({limit_hint(limit_name)})"
    )


def fatal(source: str, message: str) -> InvalidDemoError:
    return InvalidDemoError(source, [f"{source}: {message}"])


def open_input(path: Path, source: str, what: str) -> IO[bytes]:
    """``path`` opened for reading once it is a regular file within ``max_demo_file_bytes``."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise fatal(source, "no such file") from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL in the path
        raise fatal(source, f"cannot read the file: {shorten(str(exc))}") from None
    _check_regular(st, source, what)
    try:  # O_NONBLOCK: a pipe swapped in after the stat cannot block the open
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_BINARY", 0))
    except OSError as exc:
        raise fatal(source, f"cannot read the file: {shorten(str(exc))}") from None
    f = os.fdopen(fd, "rb")
    try:
        _check_regular(os.fstat(fd), source, what)
    except BaseException:
        f.close()
        raise
    return f


def read_npz(
    path: Path,
    source: str,
    report: Report,
    what: str = "demo file",
    check_member: Callable[[str, tuple[int, ...], np.dtype[Any]], str | None] | None = None,
) -> dict[str, NDArray[Any]]:
    """Every readable array of an ``.npz``, keyed by name; tells ``report`` about the others.

    ``check_member(key, declared shape, dtype)`` may refuse a member from its header alone
    (its problem is reported and the member is never inflated). Raises ``InvalidDemoError``
    if the file is missing or no zip archive, ``ResourceLimitError``
    if a declared size is over a limit, before anything is allocated from it.
    """
    with open_input(path, source, what) as f:
        try:
            _check_directory(f, source)
        except OSError as exc:
            raise fatal(source, f"cannot read the file: {shorten(str(exc))}") from None
        try:
            archive = zipfile.ZipFile(f)
        except PARSE_ERRORS as exc:
            f.seek(0)
            hint = "; it is a single .npy array" if f.read(6) == b"\x93NUMPY" else ""
            raise fatal(source, f"not a valid .npz {what}: {shorten(str(exc))}{hint}") from exc
        with archive:
            members = _members(archive, source, report)
            total = sum(m.nbytes for m in members)
            if total > limits().max_demo_array_bytes:
                raise limit_error(
                    source, "the arrays' declared size in bytes", total, "max_demo_array_bytes"
                )
            arrays = {}
            for m in members:
                if not _check_member_size(m, report):
                    continue
                if check_member is not None and (problem := check_member(m.key, m.shape, m.dtype)):
                    report(m.key, problem)
                    continue
                arr = _read_array(archive, m, report)
                if arr is not None:
                    arrays[m.key] = arr
            return arrays


def _check_regular(st: os.stat_result, source: str, what: str) -> None:
    if stat.S_ISDIR(st.st_mode):
        raise fatal(source, "is a folder, not a file")
    if not stat.S_ISREG(st.st_mode):
        raise fatal(source, f"is not a regular file (a device, pipe or socket); a {what} is one")
    check_file_size(source, st.st_size, "max_demo_file_bytes", f"the {what}")


def _max_members() -> int:
    return 5 + 2 * limits().max_objects  # header, four tracks, two arrays per object


def _check_directory(f: IO[bytes], source: str) -> None:
    """Refuse a zip directory too big for a demo before zipfile reads it all into memory."""
    size = f.seek(0, os.SEEK_END)
    tail_len = min(size, 22 + 65_535 + 20 + 56)  # record, comment, zip64 locator and record
    f.seek(size - tail_len)
    tail = f.read(tail_len)
    at = len(tail) - 22 if tail[-22:-18] == _EOCD else tail.rfind(_EOCD)
    if at < 0 or at + 22 > len(tail):
        return  # no zip: zipfile says so
    (directory_bytes,) = struct.unpack_from("<I", tail, at + 12)
    locator, record = at - 20, at - 20 - 56
    if record >= 0 and tail[locator : locator + 4] == _ZIP64_LOCATOR:
        if tail[record : record + 4] == _ZIP64_EOCD:
            (directory_bytes,) = struct.unpack_from("<Q", tail, record + 40)
    limit = _max_members() * _DIRECTORY_ENTRY_BYTES
    if directory_bytes > limit:
        raise _members_error(source, f"a zip directory of {directory_bytes:,} bytes", limit)


def _members_error(source: str, what: str, limit: int) -> ResourceLimitError:
    return ResourceLimitError(
        f"{source}: {what}, over the {limit:,} a demo of at most max_objects objects needs "
        f"(5 arrays and 2 per object; {limit_hint('max_objects').partition('; ')[2]})"
    )


def _members(archive: zipfile.ZipFile, source: str, report: Report) -> list[_Member]:
    """The members whose ``.npy`` headers declare a plain array; reports the others."""
    infos = archive.infolist()
    if len(infos) > _max_members():
        raise _members_error(source, f"{len(infos):,} members", _max_members())
    members, seen = [], set()
    for info in infos:
        key = info.filename.removesuffix(".npy")
        if key in seen:
            report(key, "the archive holds this array twice")
            continue
        seen.add(key)
        if problem := _zip_problem(info):
            report(key, problem)
            continue
        try:
            with archive.open(info) as fp:
                member = _read_header(fp, info, key)
        except PARSE_ERRORS as exc:
            report(key, f"cannot read the array header: {shorten(str(exc))}")
            continue
        if problem := _dtype_problem(member):
            report(key, f"cannot read the array: {problem}")
            continue
        if member.shape and member.shape[0] > limits().max_frames:
            raise limit_error(source, f"{key}: the frame count", member.shape[0], "max_frames")
        members.append(member)
    return members


def _zip_problem(info: zipfile.ZipInfo) -> str | None:
    if not info.filename.endswith(".npy"):
        return "not an .npy array: every member of a demo .npz is <name>.npy"
    if info.flag_bits & 0x1:
        return "the zip member is encrypted; demo files are not"
    if info.compress_type not in _METHODS:
        methods = ", ".join(f"{k} ({v})" for k, v in _METHODS.items())
        return f"zip compression method {info.compress_type} is not supported; use {methods}"
    return None


def _read_header(fp: IO[bytes], info: zipfile.ZipInfo, key: str) -> _Member:
    version = npy_format.read_magic(fp)
    if version not in ((1, 0), (2, 0)):
        raise ValueError(f"unsupported .npy format version {version}; supported: 1.0, 2.0")
    length_format = "<H" if version == (1, 0) else "<I"
    length_bytes = _read_exact(fp, struct.calcsize(length_format))
    (length,) = struct.unpack(length_format, length_bytes)
    if length > _MAX_NPY_HEADER_BYTES:
        raise ValueError(f".npy header of {length:,} bytes; at most {_MAX_NPY_HEADER_BYTES:,}")
    header = io.BytesIO(length_bytes + _read_exact(fp, length))
    read = (
        npy_format.read_array_header_1_0 if version == (1, 0) else npy_format.read_array_header_2_0
    )
    shape, fortran_order, dtype = read(header)
    offset = npy_format.MAGIC_LEN + len(length_bytes) + length
    nbytes = math.prod(shape) * dtype.itemsize if all(n >= 0 for n in shape) else 0
    return _Member(info, key, tuple(shape), bool(fortran_order), dtype, offset, nbytes)


def _dtype_problem(m: _Member) -> str | None:
    if any(n < 0 for n in m.shape):
        return f"negative size in shape {m.shape}"
    if m.dtype.kind in "biu" or (m.dtype.kind == "f" and m.dtype.itemsize <= 8):
        return None
    if m.dtype.kind == "U" and m.shape == () and not m.dtype.hasobject:
        chars = m.dtype.itemsize // 4
        if chars <= MAX_TEXT_CHARS:
            return None
        return f"a string of {chars:,} characters; at most {MAX_TEXT_CHARS:,}"
    return (
        f"dtype {shorten(str(m.dtype))} is not a plain bool, integer or float array "
        "(object arrays and pickles are refused)"
    )


def _check_member_size(m: _Member, report: Report) -> bool:
    expected = m.data_offset + m.nbytes
    if m.info.file_size == expected:
        return True
    report(
        m.key,
        f"the zip member holds {m.info.file_size:,} bytes but its .npy header declares "
        f"{expected:,} (shape {m.shape}, dtype {m.dtype})",
    )
    return False


def _read_array(archive: zipfile.ZipFile, m: _Member, report: Report) -> NDArray[Any] | None:
    try:
        with archive.open(m.info) as fp:
            _read_exact(fp, m.data_offset)
            arr = np.empty(m.shape[::-1] if m.fortran_order else m.shape, dtype=m.dtype)
            if m.nbytes:
                flat = memoryview(arr.reshape(-1).view(np.uint8))
                for start in range(0, m.nbytes, _CHUNK_BYTES):
                    stop = min(start + _CHUNK_BYTES, m.nbytes)
                    flat[start:stop] = _read_exact(fp, stop - start)
            if fp.read(1):  # also where zipfile checks the CRC
                raise ValueError("data continues past the declared array")
    except PARSE_ERRORS as exc:
        report(m.key, f"cannot read the array (corrupt data): {shorten(str(exc))}")
        return None
    if arr.dtype.kind == "b":  # any nonzero byte is True, as numpy's own bool ops assume
        arr = arr.view(np.uint8) != 0
    return arr.T if m.fortran_order else arr


def _read_exact(fp: IO[bytes], n: int) -> bytes:
    data = fp.read(n)
    if len(data) != n:
        raise EOFError(f"the data ends after {len(data):,} of {n:,} bytes")
    return data
