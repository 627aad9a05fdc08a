"""The application layer's command modules: the thin glue behind ``hiddenkin CMD``.

One module per library package whose functions a command runs (``articulation``:
``estimate``, ``synth-tracks``; ``assets``; ``envs``: ``demo``, ``env``; ``experts``:
``expert-eval``; ``priors``: ``prior``; ``eval``; ``perception``: ``track``, ``record``),
plus the demo's report (:mod:`hiddenkin.commands.demo`) and the argument types the
commands share (:mod:`hiddenkin.commands.argtypes`). They sit above every library package
(``docs/design.md``, "Layers"): nothing below imports them. ``train`` (and ``recipes``)
trains the student (:mod:`hiddenkin.commands.train`, flags derived from the
configuration dataclasses of :mod:`hiddenkin.learning.config`).
"""
