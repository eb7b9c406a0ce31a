"""Atomic checkpoints of a tuning run: arrays, optimizer state, key and log in one file.

A checkpoint is one ``.npz`` file written to a temporary name in the same directory, flushed
to disk and moved over the previous one with ``os.replace``, which is atomic on POSIX: a run
killed at any moment leaves either the old checkpoint or the new one, never a torn file.
Float64 arrays round-trip bit for bit, so a resumed run continues exactly where the
checkpoint was taken. ``load`` refuses, naming the file and what is wrong, an empty, truncated,
damaged (a zip CRC that fails), foreign (no ``FORMAT`` mark) or mismatched checkpoint, and
non-finite values in the trees it is told must be finite.
"""

from __future__ import annotations

import io
import json
import os
import pathlib
import zipfile
import zlib
from collections.abc import Callable
from typing import Any

import jax
import numpy as np

from jaxauv import outputs

FORMAT = "jaxauv-tune-checkpoint/1"


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (``jaxauv.outputs.write_bytes``: temporary in the
    same directory, fsync, the outputs' one file mode, ``os.replace``)."""
    outputs.write_bytes(path, data)


def save(path: str | os.PathLike, trees: dict[str, Any], meta: dict) -> None:
    """Save PyTrees of arrays (by name) and a JSON-able ``meta`` dict to ``path`` atomically."""
    arrays: dict[str, np.ndarray] = {}
    for name, tree in trees.items():
        for i, leaf in enumerate(jax.tree_util.tree_leaves(tree)):
            arrays[f"{name}/{i}"] = np.asarray(leaf)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
    arrays["format"] = np.frombuffer(FORMAT.encode("utf-8"), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    write_atomic(path, buffer.getvalue())


class CheckpointError(ValueError):
    """A checkpoint that cannot be continued: unreadable, foreign, or from another setup."""


def _refuse(path, what: str) -> CheckpointError:
    return CheckpointError(
        f"{path}: {what}; it cannot be resumed (delete it to start afresh, or choose another "
        "output directory)"
    )


def _open(path) -> tuple[Any, dict]:
    """The open ``NpzFile`` and meta of a checkpoint, every failure as ``CheckpointError``."""
    try:
        size = os.stat(path).st_size
    except OSError as err:
        raise _refuse(path, f"cannot be read ({err.strerror or err})") from None
    if size == 0:
        raise _refuse(path, "is empty (0 bytes)")
    try:
        f = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, ValueError, OSError) as err:
        raise _refuse(path, f"is not a checkpoint (not a readable .npz: {_why(err)})") from None
    if not isinstance(f, np.lib.npyio.NpzFile):
        raise _refuse(path, "is a single .npy array, not a checkpoint")
    try:
        if "format" not in f.files or bytes(f["format"]).decode("utf-8") != FORMAT:
            raise _refuse(path, f"is an .npz without the {FORMAT!r} mark (another program's?)")
        meta = json.loads(bytes(f["meta"]).decode("utf-8"))
        if not isinstance(meta, dict) or not {"fingerprint", "state"} <= set(meta):
            raise _refuse(path, "has no fingerprint and state in its meta")
    except CheckpointError:
        f.close()
        raise
    except _READ_ERRORS as err:
        f.close()
        raise _refuse(path, f"is damaged ({_why(err)})") from None
    return f, meta


def _why(err: BaseException) -> str:
    text = " ".join(str(err).split()) or type(err).__name__
    return text if len(text) <= 120 else text[:117] + "..."


_READ_ERRORS = (zipfile.BadZipFile, EOFError, ValueError, KeyError, OSError, UnicodeDecodeError,
                zlib.error)


def read_meta(path: str | os.PathLike) -> dict:
    """The meta dict of a checkpoint (its fingerprint and state), without its arrays.

    Raises:
        CheckpointError: the file is unreadable, damaged or not a checkpoint.
    """
    f, meta = _open(path)
    f.close()
    return meta


def load(
    path: str | os.PathLike, templates: dict[str, Any], finite: tuple[str, ...] = ()
) -> tuple[dict[str, Any], dict]:
    """Load what ``save`` wrote, each tree shaped like its template (same structure).

    Every array is read in full, so a flipped bit anywhere fails the zip's CRC check.

    Args:
        path: the checkpoint.
        templates: a PyTree per stored name, with the leaves' shapes and dtypes.
        finite: names of trees whose floating-point leaves must all be finite.

    Raises:
        CheckpointError: the file is unreadable, truncated, damaged, not a checkpoint, or its
            trees do not match the templates (a different tuning setup); the message names
            the file and what is wrong.
    """
    f, meta = _open(path)
    with f:
        out = {}
        for name, template in templates.items():
            leaves, treedef = jax.tree_util.tree_flatten(template)
            stored = [k for k in f.files if k.startswith(f"{name}/")]
            try:
                stored.sort(key=lambda k: int(k.split("/")[1]))
            except ValueError:
                raise _refuse(path, f"has arrays {stored!r} not written by a tuner") from None
            if len(stored) != len(leaves):
                raise _refuse(path, f"{name} has {len(stored)} arrays; this run expects "
                                    f"{len(leaves)} (was it written by another tuning setup?)")
            loaded = []
            for key, leaf in zip(stored, leaves, strict=True):
                try:
                    value = f[key]
                except _READ_ERRORS as err:
                    raise _refuse(path, f"{key} is damaged ({_why(err)})") from None
                want = np.asarray(leaf)
                if value.shape != want.shape or value.dtype != want.dtype:
                    raise _refuse(path, f"{key} is {value.dtype}{list(value.shape)}; this run "
                                        f"expects {want.dtype}{list(want.shape)}")
                if name in finite and np.issubdtype(value.dtype, np.inexact):
                    if not np.all(np.isfinite(value)):
                        raise _refuse(path, f"{key} ({name}) holds non-finite values")
                loaded.append(jax.numpy.asarray(value))
            out[name] = jax.tree_util.tree_unflatten(treedef, loaded)
    return out, meta


_KIND_NAMES = {int: "an integer", float: "a number", (int, float): "a number",
               bool: "true or false", list: "a list", dict: "a table", str: "a string"}


def _shown(value) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def checked_state_keys(
    state, path, kinds: dict[str, type | tuple[type, ...]],
    optional: dict[str, type | tuple[type, ...]] | None = None,
) -> dict:
    """A checkpoint's loop state (the JSON ``state`` of its meta), refused unless it is a table
    holding every key of ``kinds`` and no key but those and ``optional``'s, each value of its
    key's type (a JSON ``true``/``false`` never passes for a number).

    The caller checks the values' ranges; this checks only what every tuning loop's state
    shares, so each loop's refusals read the same.

    Raises:
        CheckpointError: naming ``path``, the key and its value, and what was expected.
    """
    optional = optional or {}
    expected = ", ".join(kinds) + (f" (and optionally {', '.join(optional)})" if optional else "")
    if not isinstance(state, dict):
        raise CheckpointError(f"{path}: its state is {_shown(state)}; expected the keys {expected}")
    if not set(kinds) <= set(state) <= set(kinds) | set(optional):
        raise CheckpointError(f"{path}: its state has the keys {_shown(sorted(state))}; "
                              f"expected the keys {expected}")
    for key, kind in {**kinds, **optional}.items():
        if key not in state:
            continue
        value = state[key]
        if not isinstance(value, kind) or (isinstance(value, bool) and kind is not bool):
            raise CheckpointError(f"{path}: state.{key} is {_shown(value)}; expected "
                                  f"{_KIND_NAMES.get(kind, f'a {kind}')}")
    return state


def interrupted_message(path: pathlib.Path, where: Callable[[dict], str], resume: str) -> str:
    """What a signal leaves a checkpointed command: the last checkpoint at ``path``, with
    ``where(state)`` saying how far it got (``state`` as saved in its meta), and the command
    ``resume`` that continues it. It reads the checkpoint's meta only, and never raises."""
    if not path.exists():
        return "no checkpoint written yet (interrupted before the first one); nothing to resume"
    try:
        place = where(read_meta(path)["state"])
    except (ValueError, KeyError, TypeError):
        return f"{path} could not be read back"
    return f"last checkpoint {path} ({place}) kept; resume with: {resume}"
