"""Non-learned policies: ``greedy`` (the paper's baseline), ``greedy-cover`` (its coverage-aware
teacher), ``planner`` (a pre-planned mission) and ``random``.

Every policy follows :class:`hgam_fly.baselines.base.Policy`; :func:`hgam_fly.registry.make_policy`
builds one by name.
"""

from hgam_fly.baselines.base import Policy

__all__ = ["Policy"]
