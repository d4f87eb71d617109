"""Which files the UI may serve or write: every path resolves inside an allowed root.

A request names a file relative to a root it is allowed to see (the store folder, a run
folder the store records, a recording folder). :func:`inside` refuses what could leave that
root: an absolute path, a ``..`` part, a NUL byte or backslash, a hidden part (``.git``), and
a symlink whose target lies outside. Names that the UI creates (a recording, a dataset, an
uploaded file) must match :data:`NAME`, so they can never spell a path.
"""

from __future__ import annotations

import re
from pathlib import Path, PurePosixPath

from demobridge_env.errors import DemoBridgeError

NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]{0,79}")


class PathRefused(DemoBridgeError):
    """A requested path lies outside the folders the UI serves, or is not a plain name."""


def check_name(name: str, what: str = "name") -> str:
    """A file or folder name the UI may create: letters, digits, ``_ . -``, no ``..``."""
    if not NAME.fullmatch(name) or ".." in name:
        raise PathRefused(
            f"a {what} is 1-80 letters, digits, '_', '.' or '-' (starting with a letter or "
            f"digit, no '..'); got {name[:80]!r}"
        )
    return name


def inside(root: Path, relative: str) -> Path:
    """``root / relative``, resolved, if it stays inside ``root``; else :class:`PathRefused`."""
    if not relative or "\0" in relative or "\\" in relative:
        raise PathRefused(f"not a usable relative path: {relative[:80]!r}")
    rel = PurePosixPath(relative)
    if rel.is_absolute() or relative.startswith("~"):
        raise PathRefused(f"absolute paths are refused: {relative[:80]!r}")
    parts = rel.parts
    if any(p == ".." for p in parts):
        raise PathRefused(f"'..' is refused in a path: {relative[:80]!r}")
    if any(p.startswith(".") for p in parts):
        raise PathRefused(f"hidden files are not served: {relative[:80]!r}")
    base = root.resolve()
    target = (base / Path(*parts)).resolve()
    if not target.is_relative_to(base):
        raise PathRefused(f"{relative[:80]!r} resolves outside {base}")
    return target


def existing_file(root: Path, relative: str) -> Path:
    """:func:`inside`, and the result must be a regular file."""
    target = inside(root, relative)
    if not target.is_file():
        raise FileNotFoundError(relative)
    return target
