"""Which team member runs a team dry: fly one policy's MUAV actors with another's CUAV actor.

    python benchmarks/mix_actors.py hgam-s1 maddpg --episodes 500 --seed 10064

Prints C, F and the episodes that end with a MUAV dry for the four pairings of the two
policies' MUAV and CUAV actors, in the batched env (each UAV's action depends on its own
observation only, so any pairing is a valid team). Default seeds are the selection episodes
(10064..), never the evaluation seeds 0..99.
"""

from __future__ import annotations

import argparse

import numpy as np

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.profile import load_profile
from hgam_fly.registry import make_policy


def fly(profile, muav_policy: str, cuav_policy: str, episodes: int, seed: int) -> tuple[float, float, int]:
    """Mean C, mean F and the number of episodes ending dry over ``episodes`` worlds."""
    m = profile.team.muavs
    env = BatchedEnv(profile, num_envs=episodes, seed=seed, auto_reset=False)
    obs = env.reset(seeds=np.arange(seed, seed + episodes))
    for_muav, for_cuav = make_policy(muav_policy, profile), make_policy(cuav_policy, profile)
    for pol in (for_muav, for_cuav):
        pol.reset(env, np.arange(episodes))
    c, f, dry = [], [], 0
    while not env.done.all():
        action = for_muav.act(env, obs).copy()
        action[:, m:] = for_cuav.act(env, obs)[:, m:]
        res = env.step(action)
        obs = res.obs
        for ep in res.episodes:
            c.append(ep.metrics["C"])
            f.append(ep.metrics["F"])
            dry += ep.cause == "depleted"
    return float(np.mean(c)), float(np.mean(f)), dry


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("a", help="policy name or path")
    ap.add_argument("b", help="policy name or path")
    ap.add_argument("--profile", default="paper-2m1c")
    ap.add_argument("--episodes", type=int, default=500)
    ap.add_argument("--seed", type=int, default=10064)
    args = ap.parse_args()
    profile = load_profile(args.profile)
    print(f"{'MUAV actors':12s} {'CUAV actor':12s}      C      F   dry of {args.episodes}")
    for muav, cuav in [(args.a, args.a), (args.a, args.b), (args.b, args.a), (args.b, args.b)]:
        c, f, dry = fly(profile, muav, cuav, args.episodes, args.seed)
        print(f"{muav:12s} {cuav:12s} {c:6.3f} {f:6.3f} {dry:6d}", flush=True)


if __name__ == "__main__":
    main()
