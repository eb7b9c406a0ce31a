"""A griffe extension: ``jax.jit``-compiled public functions documented as functions.

``jaxauv.simulate`` and ``jaxauv.summarize`` are module attributes ``name = jax.jit(_name, ...)``
whose ``__doc__`` is set at import. Static analysis sees an undocumented attribute; this
replaces it by a function with the signature of the function it compiles and the docstring of
the runtime object.
"""

from __future__ import annotations

import importlib
import inspect

import griffe


class JitDocstrings(griffe.Extension):
    def on_attribute_instance(self, *, node, attr, agent, **kwargs) -> None:
        value = attr.value
        if not isinstance(value, griffe.ExprCall) or not str(value.function).endswith("jit"):
            return
        if not value.arguments or not isinstance(value.arguments[0], griffe.ExprName):
            return
        wrapped = attr.parent.members.get(value.arguments[0].name)
        if not isinstance(wrapped, griffe.Function):
            return
        try:
            runtime = getattr(importlib.import_module(attr.module.path), attr.name)
        except (ImportError, AttributeError):
            return
        function = griffe.Function(
            attr.name,
            lineno=attr.lineno,
            endlineno=attr.endlineno,
            parameters=wrapped.parameters,
            returns=wrapped.returns,
        )
        doc = getattr(runtime, "__doc__", None) or (wrapped.docstring and wrapped.docstring.value)
        if doc:
            # Parsed as the module's own docstrings are (the handler's docstring style).
            style = attr.module.docstring
            function.docstring = griffe.Docstring(
                inspect.cleandoc(doc),
                parent=function,
                parser=style.parser if style else None,
                parser_options=style.parser_options if style else None,
            )
        attr.parent.set_member(attr.name, function)
