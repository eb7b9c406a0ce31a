"""The reproduction of Xiang, Yu & Zhang (2017): the paper's study rerun, with a report.

An application of :mod:`jaxauv` that uses its public names only; ``jaxauv`` never imports it.
``jaxauv reproduce`` (:mod:`reproduction.cli`, plugged in by the ``jaxauv.commands`` entry
point) runs it. The modules, in the order the data flows:

- :mod:`reproduction.paper`: the paper's printed numbers, the only values taken from it;
- :mod:`reproduction.study`: the runs and sweeps, batched so that runs sharing a compiled
  structure compile once, and the numbers of one run;
- :mod:`reproduction.tables`: the content of ``tables.json``, a function per table, and the
  paper's claims tested on it;
- :mod:`reproduction.figures`: each paper figure, drawn with :mod:`jaxauv.plots`;
- :mod:`reproduction.report` and :mod:`reproduction.sections`: ``REPORT.md``, the template
  ``report_template.md`` filled with one block per placeholder;
- :mod:`reproduction.cli`: the command, which commits the files as one set.
"""

from reproduction.cli import reproduce as reproduce
from reproduction.figures import FIGURE_FILES as FIGURE_FILES
from reproduction.figures import write_figures as write_figures
from reproduction.report import render_report as render_report
from reproduction.study import Study as Study
from reproduction.study import run_study as run_study
from reproduction.tables import build_tables as build_tables
