"""NAP w/o post.: the flow-following controller with the belief frozen at the prior.

The paper's ablation samples particles from the prior and freezes their hypotheses and
weights, deriving the flow from the same estimate throughout the episode. Here: the same
prior, grasp, normal probe and flow following as ``ours``
(:class:`hiddenkin.controllers.flow_following.FlowFollowingController`), with
``update_belief=False`` (only the anchor frame is folded in, which moves no particle).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from hiddenkin.controllers.flow_following import FlowFollowingConfig, FlowFollowingController

__all__ = ["PriorOnly"]


class PriorOnly(FlowFollowingController):
    """Flow following on the frozen prior.

    Args:
        **kw: fields of :class:`FlowFollowingConfig` (``update_belief`` is forced off).
    """

    name = "prior-only"

    def __init__(self, **kw: Any):
        cfg = dataclasses.replace(FlowFollowingConfig(**kw), update_belief=False)
        super().__init__(cfg)
