"""Evaluation: the estimation harness (method x split x kind x seed -> JSONL), the paper's
estimation table (Markdown and LaTeX, mean +- std over seeds) and per-run plots.

- :func:`hiddenkin.eval.harness.run_estimation`: one run, resumable, one JSON line per
  episode;
- :func:`hiddenkin.eval.table.write_tables`: ``table.md`` / ``table.tex`` from every JSONL
  in a folder;
- :func:`hiddenkin.eval.plots.plot_run`: entropy and axis error against the step (median
  and interquartile band over episodes);
- ``hiddenkin eval estimation`` (:mod:`hiddenkin.commands.eval`): the grid, with progress.
"""
