"""Atomic checkpoints of a tuning run: arrays, optimizer state, key and log in one file.

A checkpoint is one ``.npz`` file written to a temporary name in the same directory, flushed
to disk and moved over the previous one with ``os.replace``, which is atomic on POSIX: a run
killed at any moment leaves either the old checkpoint or the new one, never a torn file.
Float64 arrays round-trip bit for bit, so a resumed run continues exactly where the
checkpoint was taken.
"""

from __future__ import annotations

import json
import os
import pathlib
import tempfile
from typing import Any

import jax
import numpy as np


def write_atomic(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temporary file, fsync, ``os.replace``)."""
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def save(path: str | os.PathLike, trees: dict[str, Any], meta: dict) -> None:
    """Save PyTrees of arrays (by name) and a JSON-able ``meta`` dict to ``path`` atomically."""
    import io

    arrays: dict[str, np.ndarray] = {}
    for name, tree in trees.items():
        for i, leaf in enumerate(jax.tree_util.tree_leaves(tree)):
            arrays[f"{name}/{i}"] = np.asarray(leaf)
    arrays["meta"] = np.frombuffer(json.dumps(meta).encode("utf-8"), dtype=np.uint8)
    buffer = io.BytesIO()
    np.savez(buffer, **arrays)
    write_atomic(path, buffer.getvalue())


def load(path: str | os.PathLike, templates: dict[str, Any]) -> tuple[dict[str, Any], dict]:
    """Load what ``save`` wrote, each tree shaped like its template (same structure).

    Raises:
        ValueError: the file's trees do not match the templates (a different tuning setup).
    """
    with np.load(path) as f:
        meta = json.loads(bytes(f["meta"]).decode("utf-8"))
        out = {}
        for name, template in templates.items():
            leaves, treedef = jax.tree_util.tree_flatten(template)
            stored = sorted((k for k in f.files if k.startswith(f"{name}/")),
                            key=lambda k: int(k.split("/")[1]))
            if len(stored) != len(leaves):
                raise ValueError(f"{path}: {name} has {len(stored)} arrays; this run expects "
                                 f"{len(leaves)} (was it written by another tuning setup?)")
            loaded = []
            for key, leaf in zip(stored, leaves, strict=True):
                value = f[key]
                if value.shape != np.shape(leaf) or value.dtype != np.asarray(leaf).dtype:
                    raise ValueError(f"{path}: {key} is {value.dtype}{list(value.shape)}; this "
                                     f"run expects {np.asarray(leaf).dtype}{list(np.shape(leaf))}")
                loaded.append(jax.numpy.asarray(value))
            out[name] = jax.tree_util.tree_unflatten(treedef, loaded)
    return out, meta
