"""Diagnostics of the library's students and teacher: each measures one question (not a
method, not part of the installed package), and each runs from the repository root as a
module, ``python -m experiments.sliders.focus`` (``experiments/README.md``). They import
:mod:`hiddenkin`; :mod:`hiddenkin` never imports them (the import-linter contract of
``pyproject.toml``)."""
