"""Evaluation: the estimation harness (method x split x kind x seed -> JSONL), the paper's
estimation and manipulation tables (Markdown and LaTeX, mean +- std over seeds) and plots.

- :func:`hiddenkin.eval.harness.run_estimation`: one run, resumable, one JSON line per
  episode;
- :func:`hiddenkin.eval.estimation.run_table`: the estimation grid (``hiddenkin eval
  estimation``), then :func:`hiddenkin.eval.table.write_tables` (``table.md`` /
  ``table.tex`` from every JSONL in a folder) and :func:`hiddenkin.eval.plots.plot_run`
  (entropy and axis error against the step);
- :func:`hiddenkin.eval.manipulation.run_manipulation`: the manipulation grid (``hiddenkin
  eval manipulation``; rows named in :mod:`hiddenkin.eval.rows`, students trained by
  :mod:`hiddenkin.eval.students`), then :mod:`hiddenkin.eval.manipulation_tables`;
- :mod:`hiddenkin.eval.workers`: the worker processes and progress lines of both grids.
"""
