"""The privileged scripted expert as an evaluation row: the upper bound of the table.

It reads the true joint (``hiddenkin.experts.scripted.ScriptedExpert``), so it is not an
estimation method: its "estimate" is the truth, and it appears in the manipulation table
only, labelled as privileged.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch

from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.experts.scripted import ScriptedExpert

__all__ = ["PrivilegedExpert"]


class PrivilegedExpert:
    """The scripted expert behind the estimation-method interface."""

    name = "expert"

    def reset(self, env: Any, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        self.expert = ScriptedExpert(env.scene)
        jw = env.scene.joint_world()
        onehot = torch.zeros(1, 3, dtype=torch.float64)
        onehot[0, int(jw.type)] = 1.0
        self._truth = JointEstimate(
            torch.tensor([int(jw.type)]),
            onehot,
            torch.as_tensor(np.asarray(jw.axis, float)[None]),
            torch.as_tensor(np.asarray(jw.pivot, float)[None]),
        )

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        p, q, f = self.expert.act()
        return np.concatenate([p, q, f])

    def estimate(self) -> JointEstimate:
        return self._truth

    def readout(self) -> dict[str, Any]:
        return {"entropy": None, "phase": self.expert.phase}

    @property
    def done(self) -> bool:
        return self.expert.phase == "done"
