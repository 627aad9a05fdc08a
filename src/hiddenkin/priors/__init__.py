"""Articulation priors: the initial observation in, K weighted joint hypotheses out.

``get_prior(name, **kw)`` builds one by name (``PRIORS``):

- ``"uniform"``: equal type mass, isotropic axes (``UniformPrior``);
- ``"geometric"``: hinges on the panel's edges, a slide along its normal, weighted by the
  handle's position and orientation (``GeometricPrior``);
- ``"learned"``: a mixture density network trained on the procedural training split,
  loaded from the shipped checkpoint unless ``path`` is given (``LearnedPrior``).

Nothing here imports MuJoCo; ``hiddenkin.priors.data`` (training and evaluation data) does.
"""

from __future__ import annotations

from hiddenkin.priors.base import PartObservation, Prior, part_reference
from hiddenkin.priors.geometric import GeometricPrior
from hiddenkin.priors.learned import CheckpointError, LearnedPrior, LearnedPriorConfig
from hiddenkin.priors.panel import Panel, fit_panel
from hiddenkin.priors.uniform import UniformPrior

__all__ = [
    "PRIORS",
    "get_prior",
    "PartObservation",
    "Prior",
    "part_reference",
    "UniformPrior",
    "GeometricPrior",
    "LearnedPrior",
    "LearnedPriorConfig",
    "CheckpointError",
    "Panel",
    "fit_panel",
]

PRIORS = ("uniform", "geometric", "learned")


def get_prior(name: str, **kw) -> Prior:
    """The prior registered as ``name``.

    Args:
        name: one of ``PRIORS``.
        **kw: configuration fields of that prior; for ``"learned"``, ``path`` (a
            checkpoint ``.npz``, default: the shipped one) and sampling settings.

    Raises:
        ValueError: for an unknown name (the message lists the choices) or bad settings.
    """
    if name == "uniform":
        return UniformPrior(**kw)
    if name == "geometric":
        return GeometricPrior(**kw)
    if name == "learned":
        path = kw.pop("path", None)
        return LearnedPrior.load(path, **kw)
    raise ValueError(f"unknown prior {name!r}; choose from {', '.join(PRIORS)}")
