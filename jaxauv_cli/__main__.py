"""``python -m jaxauv_cli``: the same as the ``jaxauv`` command."""

import sys

from jaxauv_cli import main

sys.exit(main())
