"""The one interface every estimation method implements (the factory by name is
:mod:`hiddenkin.baselines.registry`).

A method acts in one :class:`~hiddenkin.envs.task.OpenPartEnv` episode: ``reset`` sees
the environment and the first observation, ``act`` turns each observation into the
9-dimensional action (EE position, quaternion wxyz, two finger openings), ``estimate``
returns its current joint estimate. The evaluation harness (``hiddenkin.eval``) drives
every method through this interface with the same objects, robot, masks, budget and
metrics.

Privileged access: a method may read the environment only through the grasp primitive
(:class:`hiddenkin.controllers.grasp.GraspPrimitive`: the handle pose and the front
normal, the same grasp every method gets). It never reads the true joint.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from hiddenkin.articulation.metrics import JointEstimate

__all__ = ["EstimationMethod"]


@runtime_checkable
class EstimationMethod(Protocol):
    """A closed-loop articulation estimator that acts.

    Attributes:
        name: registry name (``METHODS``).
    """

    name: str

    def reset(self, env: Any, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        """Start an episode from the first observation of ``env``."""
        ...

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The action ``(9,)`` for the current observation (also folds it in)."""
        ...

    def estimate(self) -> JointEstimate:
        """The current joint estimate (``N = 1``)."""
        ...

    def readout(self) -> dict[str, Any]:
        """Per-step diagnostics: ``entropy`` (float or ``None``), ``phase`` (str)."""
        ...

    @property
    def done(self) -> bool:
        """Whether the method has finished (holds from now on; the harness may stop)."""
        ...
