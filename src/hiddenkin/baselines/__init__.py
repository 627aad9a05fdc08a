"""Prior methods behind one interface (:class:`hiddenkin.baselines.base.EstimationMethod`).

``make_method(name)`` builds ``"ours"`` (the flow-following controller,
:mod:`hiddenkin.controllers.flow_following`), ``"prior-only"`` (NAP w/o post.: the same
controller on the frozen prior), ``"wang"`` (online sliding-window fit), ``"hsaur"``
(hypotheses simulated in MuJoCo) and ``"akm"`` (affordance-map loop; geometric features
stand in for DIFT, a handle prior for RAM retrieval). All of them use the same grasp
primitive and are run by :mod:`hiddenkin.eval.harness`.
"""

from hiddenkin.baselines.base import EstimationMethod
from hiddenkin.baselines.registry import METHODS, PRIVILEGED, make_method

__all__ = ["METHODS", "PRIVILEGED", "EstimationMethod", "make_method"]
