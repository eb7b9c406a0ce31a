"""Atomic outputs: every file whole or absent, and a run's files committed as one set.

Every file the commands write goes through :func:`write_bytes` (or the helpers built on it):
the bytes go to a temporary in the same directory (``.NAME.XXXXXXXX.tmp``), are flushed and
``fsync``-ed, get the one mode of every output (``0o666`` less the umask, as ``open`` would
give), and the temporary is moved over ``NAME`` with ``os.replace``, atomic on POSIX. A reader,
or a run killed at any moment, sees the old file or the new one, never a torn one.

A run's files form one set. :class:`RunOutputs` writes them into a staging folder
``DIR/.staging-<run>/``, then commits them: the staging folder is renamed to
``DIR/.commit-<run>/`` (atomic: the moment the new run wins), its files are moved into ``DIR``,
the files of the earlier run that the new set does not name are removed, and the manifest
``DIR/manifest.json`` (the run's id, command, settings, and every file with its size and
SHA-256) is moved in last. So:

- a run killed before the commit leaves ``DIR`` exactly as the earlier run left it;
- a run killed during the commit (a few renames) is finished by the next start in ``DIR``
  (:func:`recover`), which also deletes stale staging folders and temporaries;
- one run writes ``DIR`` at a time: it holds an ``flock`` on ``DIR/.jaxauv.lock`` (released by
  the kernel if the process dies), and a second run into ``DIR`` is refused;
- the set is replaced as a whole: after a commit, ``DIR`` holds the new run's files and the
  manifest that names them, and no file of the earlier run that the new one did not write.

Files a run writes in place while it runs (``jaxauv tune``'s ``checkpoint.npz`` and
``log.csv``, each written atomically) are named in the manifest with :meth:`RunOutputs.keep`.
"""

from __future__ import annotations

import contextlib
import errno
import fcntl
import glob
import hashlib
import io
import json
import os
import pathlib
import re
import secrets
import shutil
import tempfile
import time
from collections.abc import Callable, Mapping
from typing import Any, BinaryIO

import numpy as np

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "jaxauv-run/1"
LOCK = ".jaxauv.lock"  # held (flock) by the one run writing a directory
_STAGING, _COMMIT = ".staging-", ".commit-"
_TEMPORARY = re.compile(r"^\..+\.[A-Za-z0-9_]{8}\.tmp$")  # mkstemp's 8 random characters


def _is_run_name(name: str) -> bool:
    """A file name of a run: ``NAME`` or ``FOLDER/NAME``, each a plain name (no ``..``, no
    hidden or absolute part), and not the manifest."""
    parts = name.split("/")
    return (0 < len(parts) <= 2 and name != MANIFEST
            and all(p and p not in (".", "..") and not p.startswith(".") for p in parts))


class OutputError(OSError):
    """A file of a run could not be written (full disk, permissions); the earlier run stands."""


def file_mode() -> int:
    """The mode of every output: ``0o666`` less the process's umask (what ``open`` gives)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _fsync_dir(directory: pathlib.Path) -> None:
    with contextlib.suppress(OSError):  # some filesystems cannot fsync a directory
        fd = os.open(directory, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _reason(err: OSError) -> str:
    return err.strerror or str(err)


def write_with(path: str | os.PathLike, write: Callable[[BinaryIO], None]) -> pathlib.Path:
    """Write ``path`` atomically: ``write(f)`` fills a temporary that replaces ``path``.

    Raises:
        OutputError: the file could not be written (``path`` is then as it was before).
    """
    path = pathlib.Path(path)
    try:
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    except OSError as err:
        raise OutputError(err.errno, f"cannot write {path}: {_reason(err)}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
            os.fchmod(f.fileno(), file_mode())
        os.replace(tmp, path)
    except BaseException as err:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        if isinstance(err, OSError):
            raise OutputError(err.errno, f"cannot write {path}: {_reason(err)}") from None
        raise
    _fsync_dir(path.parent)
    return path


def write_bytes(path: str | os.PathLike, data: bytes) -> pathlib.Path:
    """Write ``data`` to ``path`` atomically (see the module's docstring)."""
    return write_with(path, lambda f: f.write(data))


def write_text(path: str | os.PathLike, text: str) -> pathlib.Path:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    return write_bytes(path, text.encode("utf-8"))


def write_json(path: str | os.PathLike, obj: Any) -> pathlib.Path:
    """Write ``obj`` as indented JSON (strict: no NaN or infinity) to ``path`` atomically."""
    return write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def savez(path: str | os.PathLike, **arrays: Any) -> pathlib.Path:
    """``np.savez(path, **arrays)``, atomically: into a temporary, then renamed."""
    return write_with(path, lambda f: np.savez(f, **arrays))


def save_figure(fig, path: str | os.PathLike, dpi: int = 120) -> pathlib.Path:
    """Write a Matplotlib figure as PNG atomically, then release it."""
    buffer = io.BytesIO()
    fig.savefig(buffer, dpi=dpi, format="png")
    fig.clear()
    return write_bytes(path, buffer.getvalue())


def _sha256(path: pathlib.Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def read_manifest(directory: str | os.PathLike) -> dict | None:
    """The manifest of the run committed in ``directory``, or ``None`` if there is none."""
    path = pathlib.Path(directory) / MANIFEST
    try:
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return None  # unreadable or not ours: treated as no committed run
    if not isinstance(manifest, dict) or manifest.get("format") != MANIFEST_FORMAT:
        return None
    return manifest


def _roll_forward(directory: pathlib.Path, commit: pathlib.Path) -> None:
    """Finish a commit: move its files in, drop the earlier run's others, manifest last."""
    staged_manifest = commit / MANIFEST
    if staged_manifest.exists():
        new = json.loads(staged_manifest.read_text(encoding="utf-8"))
        for name in new["files"]:
            if (commit / name).exists():
                (directory / name).parent.mkdir(exist_ok=True)
                os.replace(commit / name, directory / name)
        old = read_manifest(directory)
        if old is not None:
            for name in old.get("files", {}):
                if name not in new["files"] and name != MANIFEST and _is_run_name(name):
                    with contextlib.suppress(FileNotFoundError):
                        (directory / name).unlink()
                    if "/" in name:  # a folder of the earlier run that is now empty goes too
                        with contextlib.suppress(OSError):
                            (directory / name).parent.rmdir()
        os.replace(staged_manifest, directory / MANIFEST)
    shutil.rmtree(commit, ignore_errors=True)
    _fsync_dir(directory)


def remove_temporaries(directory: str | os.PathLike, names: tuple[str, ...]) -> list[str]:
    """Delete the temporaries a killed write of the files ``names`` left in ``directory``."""
    directory = pathlib.Path(directory)
    removed = []
    for name in names:
        for entry in directory.glob(f".{glob.escape(name)}.*.tmp"):
            if _TEMPORARY.match(entry.name):
                with contextlib.suppress(FileNotFoundError):
                    entry.unlink()
                removed.append(entry.name)
    return removed


def recover(directory: str | os.PathLike) -> list[str]:
    """Finish a commit a killed run left half done; delete stale staging folders and
    temporaries. Returns the names it acted on (for messages).

    Call it only while no other run writes ``directory`` (``RunOutputs`` holds its lock)."""
    directory = pathlib.Path(directory)
    acted = []
    if not directory.is_dir():
        return acted
    for entry in sorted(directory.iterdir()):
        name = entry.name
        if name.startswith(_COMMIT) and entry.is_dir():
            _roll_forward(directory, entry)
            acted.append(name)
        elif name.startswith(_STAGING) and entry.is_dir():
            shutil.rmtree(entry, ignore_errors=True)
            acted.append(name)
        elif _TEMPORARY.match(name) and entry.is_file():
            with contextlib.suppress(FileNotFoundError):
                entry.unlink()
            acted.append(name)
    return acted


class RunOutputs:
    """The files of one run, staged and then committed into ``directory`` as one set.

    Args:
        directory: the output directory (created).
        command: the command that writes it (``"simulate"``, ``"montecarlo"``, ``"tune"``):
            a directory that holds another command's committed run is refused, so one command
            never deletes another's outputs (a tuning checkpoint, say).
        settings: JSON-able settings of the run, recorded in the manifest.

    Raises:
        OutputError: the directory cannot be created or written.
        FileExistsError: the directory holds another command's run.
    """

    def __init__(self, directory: str | os.PathLike, command: str, settings: Mapping) -> None:
        self.directory = pathlib.Path(directory)
        self.command = command
        self.settings = dict(settings)
        self.run_id = f"{time.strftime('%Y%m%dT%H%M%S')}-{os.getpid()}-{secrets.token_hex(3)}"
        self.files: dict[str, dict] = {}
        self._kept: list[str] = []
        self._lock = None
        try:
            self.directory.mkdir(parents=True, exist_ok=True)
            self._lock = open(self.directory / LOCK, "a")  # noqa: SIM115 (held until commit)
        except OSError as err:
            raise OutputError(
                err.errno, f"cannot write to output directory {self.directory}: {_reason(err)}"
            ) from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._release()
            raise FileExistsError(
                errno.EBUSY,
                f"{self.directory} is being written by another run right now; wait for it or "
                "choose another output directory",
            ) from None
        try:
            recover(self.directory)
        except OSError as err:
            self._release()
            raise OutputError(
                err.errno, f"cannot write to output directory {self.directory}: {_reason(err)}"
            ) from None
        previous = read_manifest(self.directory)
        if previous is not None and previous.get("command") != command:
            self._release()
            raise FileExistsError(
                errno.EEXIST,
                f"{self.directory} holds the outputs of `jaxauv {previous.get('command')}` "
                f"(run {previous.get('run')}, {MANIFEST}); choose another output directory",
            )
        self.staging = self.directory / f"{_STAGING}{self.run_id}"
        try:
            self.staging.mkdir()
        except OSError as err:
            self._release()
            raise OutputError(
                err.errno, f"cannot write to output directory {self.directory}: {_reason(err)}"
            ) from None

    def path(self, name: str) -> pathlib.Path:
        """Where file ``name`` of the run is staged (for writers that take a path): a file
        name, or ``FOLDER/NAME`` for a file in one folder of the output directory."""
        if not _is_run_name(name):
            raise ValueError(f"{name!r} is not a file name of a run")
        if "/" in name:
            (self.staging / name).parent.mkdir(exist_ok=True)
        return self.staging / name

    def write_bytes(self, name: str, data: bytes) -> pathlib.Path:
        return write_bytes(self.path(name), data)

    def write_text(self, name: str, text: str) -> pathlib.Path:
        return write_text(self.path(name), text)

    def write_json(self, name: str, obj: Any) -> pathlib.Path:
        return write_json(self.path(name), obj)

    def savez(self, name: str, **arrays: Any) -> pathlib.Path:
        return savez(self.path(name), **arrays)

    def save_figure(self, fig, name: str, dpi: int = 120) -> pathlib.Path:
        return save_figure(fig, self.path(name), dpi)

    def keep(self, name: str) -> None:
        """Name in the manifest a file the run wrote in ``directory`` itself (atomically)."""
        self._kept.append(name)

    def commit(self) -> dict:
        """Commit the staged files and the manifest into ``directory``; returns the manifest.

        Raises:
            OutputError: a file could not be written; ``directory`` keeps the earlier run.
        """
        try:
            files = {}
            staged = self._staged()
            for name in staged:  # each name must be free for a file to replace
                target = self.directory / name
                if "/" in name and (target.parent.is_symlink() or target.parent.is_file()):
                    raise OutputError(
                        errno.ENOTDIR, f"cannot write {target}: {target.parent} is not a folder"
                    )
                if target.is_dir() and not target.is_symlink():
                    raise OutputError(
                        errno.EISDIR, f"cannot write {target}: a directory is in the way"
                    )
            for name in self._kept:
                p = self.directory / name
                files[name] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
            for name in staged:
                p = self.staging / name
                files[name] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
            manifest = {
                "format": MANIFEST_FORMAT,
                "run": self.run_id,
                "command": self.command,
                "settings": self.settings,
                "created": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "files": files,
            }
            write_json(self.staging / MANIFEST, manifest)
            _fsync_dir(self.staging)
            commit = self.directory / f"{_COMMIT}{self.run_id}"
            os.rename(self.staging, commit)  # the new run wins here
        except OSError as err:
            self.abort()
            if isinstance(err, OutputError):
                raise
            raise OutputError(err.errno, f"cannot write {self.directory}: {_reason(err)}") from None
        _roll_forward(self.directory, commit)
        self.files = files
        self._release()
        return manifest

    def _staged(self) -> list[str]:
        """The staged files' names (``NAME`` or ``FOLDER/NAME``), temporaries left out."""
        names = []
        for p in sorted(self.staging.iterdir()):
            if p.is_dir():
                names += [f"{p.name}/{q.name}" for q in sorted(p.iterdir())
                          if q.is_file() and not _TEMPORARY.match(q.name)]
            elif not _TEMPORARY.match(p.name):
                names.append(p.name)
        return names

    def abort(self) -> None:
        """Drop the staged files; ``directory`` keeps the earlier run."""
        shutil.rmtree(self.staging, ignore_errors=True)
        self._release()

    def _release(self) -> None:
        if self._lock is not None:
            self._lock.close()  # closing the file drops the flock
            self._lock = None

    def __enter__(self) -> RunOutputs:
        return self

    def __exit__(self, kind, value, traceback) -> None:
        if kind is not None:
            self.abort()
