"""Frozen dataclasses registered as PyTrees (the jax-md pattern).

Fields marked with ``static_field()`` are metadata (sizes, choices of method, names): they
are part of the tree structure, so changing one recompiles. Every other field is a traced
leaf that ``jit``, ``vmap`` and ``grad`` see.

The classes are registered as custom nodes (``register_pytree_with_keys``), whose tree
structures compare their types. Not with ``jax.tree_util.register_dataclass``: in jax 0.10 the
structures of two such types with as many fields and equal static values compare equal though
their hashes differ, so ``jit``, which looks a call's program up by that structure, could run
the program compiled for one (a ``TanhPath`` scenario) on the other (a ``HelixPath`` one); see
docs/reliability.md, "One program per type".
"""

from __future__ import annotations

import dataclasses
from typing import Any, TypeVar

import jax

T = TypeVar("T")


def static_field(**kwargs: Any) -> Any:
    """A dataclass field that is PyTree metadata, not a leaf."""
    metadata = dict(kwargs.pop("metadata", {}))
    metadata["static"] = True
    return dataclasses.field(metadata=metadata, **kwargs)


def pytree_dataclass(cls: type[T]) -> type[T]:
    """Make ``cls`` a frozen dataclass and register it with ``jax.tree_util``: its fields are
    leaves (children, keyed by attribute name), its ``static_field()`` fields the node's
    metadata, and unflattening calls the constructor, as ``register_dataclass`` does."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    fields = dataclasses.fields(cls)
    meta = tuple(f.name for f in fields if f.metadata.get("static", False))
    data = tuple(f.name for f in fields if not f.metadata.get("static", False))
    keys = tuple(jax.tree_util.GetAttrKey(name) for name in data)

    def flatten(obj):
        return [getattr(obj, n) for n in data], tuple(getattr(obj, n) for n in meta)

    def flatten_with_keys(obj):
        children, static = flatten(obj)
        return list(zip(keys, children, strict=True)), static

    def unflatten(static, children):
        return cls(**dict(zip(data, children, strict=True)), **dict(zip(meta, static, strict=True)))

    jax.tree_util.register_pytree_with_keys(cls, flatten_with_keys, unflatten, flatten)
    return cls


replace = dataclasses.replace
