"""Non-learned policies: ``greedy`` (the paper's baseline) and ``planner`` (a pre-planned mission).

Every policy follows :class:`hgam_fly.baselines.base.Policy`; :func:`make_policy` builds one by
name.
"""

from hgam_fly.baselines.base import Policy, make_policy, policy_names

__all__ = ["Policy", "make_policy", "policy_names"]
