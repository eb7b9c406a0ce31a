"""Imported first by ``jaxauv/__init__.py``, before JAX: when this process is the ``jaxauv``
command, a SIGINT or SIGTERM while it starts ends it (``jaxauv.interrupts.guard_start``);
for a library user it does nothing."""

import sys

from jaxauv.interrupts import guard_start

guard_start(sys.argv[0] if sys.argv else "")
