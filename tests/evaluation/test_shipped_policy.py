"""A regression floor for the shipped default policy: what ``--policy hgam`` resolves to on the paper's
mission keeps collecting, on fixed validation seeds (never the evaluation block 0..9999)."""

from __future__ import annotations

from hgam_fly.evaluation.runner import evaluate
from hgam_fly.registry import default_policy, make_policy

VALIDATION_SEEDS = 10_000          # episodes 10000..10019
EPISODES = 20
C_FLOOR = 0.93                     # the paper-level target; the shipped policy gives 0.970 here


def test_the_shipped_hgam_stays_above_its_floor(profile):
    assert default_policy(profile) == "hgam"
    hgam = evaluate(profile, make_policy("hgam", profile), EPISODES, seed=VALIDATION_SEEDS, trace_first=False)
    teacher = evaluate(profile, make_policy("greedy-cover", profile), EPISODES, seed=VALIDATION_SEEDS,
                       trace_first=False)
    c = hgam.summary["C"]["mean"]
    assert c >= C_FLOOR, f"shipped hgam collects C {c:.3f} on seeds 10000..10019, below its floor {C_FLOOR}"
    assert c > teacher.summary["C"]["mean"]
    # as it ships (brake and battery hold in its shield), no mission here ends early
    assert hgam.extra["collisions"] == 0 and hgam.extra["depletions"] == 0, hgam.extra
