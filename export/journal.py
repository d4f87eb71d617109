"""All-or-nothing episodes: a journal that rolls an interrupted episode back.

LeRobot's writer keeps its parquet files open across episodes and writes their footers only in
``finalize()``, so a process killed between episodes loses every episode of that session. The
exporter therefore writes each episode in its own writer session (``create`` or ``resume``,
``add_frame``..., ``save_episode``, ``finalize``), so every finished episode is a set of closed,
complete files, and wraps each session in this journal:

- :func:`begin` records the list of files under the dataset root and copies the files that a
  session rewrites in place (the top level of ``meta/``: ``info.json``, ``stats.json``,
  ``tasks.parquet`` and our provenance sidecar) into ``<root>/.demobridge_journal``;
- :func:`protect` copies one more file into the journal before a session rewrites it (the
  provenance column added to an episode table file that an older export wrote);
- :func:`commit` deletes the journal once the episode is finalized;
- :func:`recover` (run before any write, and on any error) finds a journal left by a killed
  process, deletes every file the interrupted session created and restores the copies.

A kill while frames are being added touches no file LeRobot reads, so the dataset loads as is.
A kill during the short ``save_episode``/``finalize`` window can leave ``meta/info.json`` ahead
of the episode files; :func:`recover` (``demobridge export lerobot --resume``) repairs that.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

JOURNAL = ".demobridge_journal"
_STAGING = ".demobridge_journal.tmp"
_RETIRED = ".demobridge_journal.done"
_MANIFEST = "manifest.json"
_SNAPSHOT = "meta"
_PROTECTED = "protected"  # files kept by protect(), by their path under the root
_OURS = (JOURNAL, _STAGING, _RETIRED)


def _files(root: Path) -> list[str]:
    files = []
    for path in root.rglob("*"):
        rel = path.relative_to(root)
        if rel.parts[0] not in _OURS and (path.is_file() or path.is_symlink()):
            files.append(rel.as_posix())
    return sorted(files)


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def begin(root: Path) -> None:
    """Journal ``root`` before a writer session; there must be no journal already."""
    if (root / JOURNAL).exists():
        raise RuntimeError(f"{root} has an unrecovered journal; call recover() first")
    staging = root / _STAGING
    shutil.rmtree(staging, ignore_errors=True)
    (staging / _SNAPSHOT).mkdir(parents=True)
    for path in sorted((root / "meta").glob("*")):
        if path.is_file():
            shutil.copy2(path, staging / _SNAPSHOT / path.name)
    with open(staging / _MANIFEST, "w") as f:
        json.dump(_files(root), f)
        f.flush()
        os.fsync(f.fileno())
    os.replace(staging, root / JOURNAL)  # the journal exists only once it is complete
    _fsync_dir(root)


def protect(root: Path, paths: list[Path]) -> None:
    """Copy ``paths`` (files under ``root``) into the journal before they are rewritten, so
    :func:`recover` puts them back. Files the session created are skipped (recover deletes
    them); a file's first copy is kept. Needs a journal."""
    journal = root / JOURNAL
    if not journal.is_dir():
        raise RuntimeError(f"{root} has no journal; call begin() first")
    existed = set(json.loads((journal / _MANIFEST).read_text()))
    for path in paths:
        rel = path.relative_to(root)
        saved = journal / _PROTECTED / rel
        if rel.as_posix() not in existed or saved.exists():
            continue
        saved.parent.mkdir(parents=True, exist_ok=True)
        tmp = saved.with_name(saved.name + ".tmp")
        shutil.copy2(path, tmp)
        with open(tmp, "rb") as f:
            os.fsync(f.fileno())
        os.replace(tmp, saved)
    _fsync_dir(journal)


def commit(root: Path) -> None:
    """The session finished: forget its journal (atomically, then tidy up)."""
    retired = root / _RETIRED
    shutil.rmtree(retired, ignore_errors=True)
    os.replace(root / JOURNAL, retired)
    _fsync_dir(root)
    shutil.rmtree(retired, ignore_errors=True)


def recover(root: Path) -> bool:
    """Roll back a session that did not commit; returns whether there was one to roll back."""
    shutil.rmtree(root / _STAGING, ignore_errors=True)
    shutil.rmtree(root / _RETIRED, ignore_errors=True)
    journal = root / JOURNAL
    if not journal.is_dir():
        return False
    keep = set(json.loads((journal / _MANIFEST).read_text()))
    for name in _files(root):
        if name not in keep:
            (root / name).unlink()
    for path in sorted(root.rglob("*"), key=lambda p: len(p.parts), reverse=True):
        if (
            path.relative_to(root).parts[0] not in _OURS
            and path.is_dir()
            and not any(path.iterdir())
        ):
            path.rmdir()  # folders the session created (temp encoder dirs, new chunks)
    restores = [(saved, root / "meta" / saved.name) for saved in (journal / _SNAPSHOT).glob("*")]
    protected = journal / _PROTECTED
    restores += [
        (saved, root / saved.relative_to(protected))
        for saved in protected.rglob("*")
        if saved.is_file() and not saved.name.endswith(".tmp")
    ]
    for saved, target in sorted(restores):
        target.parent.mkdir(parents=True, exist_ok=True)
        tmp = target.with_name(target.name + ".restore")
        shutil.copy2(saved, tmp)
        os.replace(tmp, target)
    shutil.rmtree(journal)
    _fsync_dir(root)
    return True


def lock_path(root: Path) -> Path:
    """The lock file of the dataset at ``root``: beside it, since the dataset folder itself
    may not exist yet when the first writer takes the lock."""
    root = Path(root).absolute()
    return root.parent / f".{root.name}.demobridge-lock"


@contextlib.contextmanager
def writer_lock(root: Path) -> Iterator[None]:
    """Hold the dataset's one writer lock (an exclusive ``flock``): two processes appending to
    one dataset (two batches on one store) take turns, episode by episode. The kernel drops
    the lock when its process dies, so a killed writer never leaves it held; the next writer
    then finds the killed one's journal and rolls it back (:func:`recover`)."""
    path = lock_path(root)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # closing the descriptor releases the lock
