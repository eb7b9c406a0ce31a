"""A griffe extension: docstrings of ``jax.jit``-compiled public functions.

``jaxauv.simulate`` and ``jaxauv.summarize`` are module attributes ``jax.jit(...)`` whose
``__doc__`` is set at import. Static analysis sees an undocumented attribute; where it has no
docstring of its own, this gives it the runtime object's docstring and, as its annotation, the
signature of the function it compiles.
"""

from __future__ import annotations

import importlib
import inspect

import griffe


class JitDocstrings(griffe.Extension):
    def on_attribute_instance(self, *, node, attr, agent, **kwargs) -> None:
        if attr.docstring is not None or "jit(" not in str(attr.value or ""):
            return
        try:
            runtime = getattr(importlib.import_module(attr.module.path), attr.name)
        except (ImportError, AttributeError):
            return
        doc = getattr(runtime, "__doc__", None)
        if doc:
            attr.docstring = griffe.Docstring(inspect.cleandoc(doc), parent=attr)
