"""The set layout: every UAV a UAV knows of is one node of a masked set, for any team."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.env.batched import BatchedEnv
from hgam_fly.profile import load_profile
from hgam_fly.registry import make_policy
from hgam_fly.world.observation import (
    NODE_FEATURES,
    encode_cuav,
    encode_muav,
    graph_shape,
    obs_params,
    observation_specs,
)
from tests.world.test_observation import Perception

F = {name: i for i, name in enumerate(NODE_FEATURES)}
DIAG = 16.0 * math.sqrt(2.0)      # paper-2m1c's workspace is 16 x 16 units


@pytest.fixture(scope="module")
def set_profile():
    return load_profile("paper-2m1c").with_layout("set")


def _encode(profile, per, role, chg=None):
    spec = observation_specs(profile)[role]
    out = np.full(spec.size, np.nan, dtype=np.float32)     # every entry must be written
    slots, feats = graph_shape(profile)
    graph = np.full((slots, feats), np.nan, dtype=np.float32)
    mask = np.ones(slots, dtype=bool)
    chg = per.o_chg if chg is None else np.asarray(chg, dtype=np.float64)
    p = obs_params(profile)
    if role == "muav":
        encode_muav(out, graph, mask, p, per.laser, per.pos, per.vel, per.t, per.energy, per.o_pos, per.o_vel,
                    per.o_batt, chg, per.o_role, per.o_ok, per.p_pos, per.p_data, per.p_ok, per.visited,
                    per.scratch_f, per.scratch_i)
    else:
        m = int((per.o_role == 0).sum())
        encode_cuav(out, graph, mask, p, per.laser, per.pos, per.vel, per.t, per.o_pos, per.o_vel, per.o_batt,
                    chg, per.o_role, per.o_ok, np.ascontiguousarray(per.o_pos[:m]), np.zeros((m, 2)),
                    per.o_ok[:m].copy(), per.visited, per.scratch_f, per.scratch_i)
    return spec, out, graph, mask


def test_the_layout_is_the_same_for_every_team():
    sizes = {t: {r: s.size for r, s in observation_specs(load_profile("paper-2m1c", team=t).with_layout("set")).items()}
             for t in ("1m1c", "2m1c", "4m2c", "6m3c")}
    assert len({tuple(v.values()) for v in sizes.values()}) == 1
    # the slots layout less its neighbour slots (2 x 9) and, for the CUAV, its team block (2 x 6)
    assert sizes["2m1c"] == {"muav": 148 - 18, "cuav": 117 - 18 - 12}
    assert graph_shape(load_profile("paper-2m1c", team="6m3c").with_layout("set")) == (8, len(NODE_FEATURES))


def test_a_muav_sees_the_uavs_in_view_nearest_first_and_nothing_beyond(set_profile):
    # MUAV at (8, 8), view 4. MUAV at (10, 8) moving (0.13, 0) per step, 40% battery: 2 away.
    # CUAV at (8, 14): 6 away, out of view. Lost MUAV at (8, 9): not known.
    others = [(8.0, 8.0, 0.0, 0.0, 1.0, 0, False), (10.0, 8.0, 0.13, 0.0, 0.4, 0, True),
              (8.0, 9.0, 0.0, 0.0, 0.9, 0, False), (8.0, 14.0, 0.0, 0.0, 1.0, 1, True)]
    per = Perception(set_profile, others=others)
    _, out, graph, mask = _encode(set_profile, per, "muav", chg=[0.0, 0.3, 0.0, 0.0])
    assert not np.isnan(out).any()
    assert mask.tolist() == [True, False]          # two slots for the other two of a 2m1c team
    node = graph[0]
    assert node[[F["dx"], F["dy"], F["dist"]]] == pytest.approx([2 / DIAG, 0.0, 2 / DIAG])
    assert node[F["near"]] == pytest.approx(1.0 - 2.0 / 4.0)
    assert node[[F["vx"], F["vy"]]] == pytest.approx([1.0, 0.0])     # over the step length 0.13
    assert node[F["battery"]] == pytest.approx(0.4)
    assert node[F["charged"]] == 0.0                                  # a MUAV has no team link
    assert node[[F["is_muav"], F["is_cuav"], F["in_view"], F["present"]]].tolist() == [1.0, 0.0, 1.0, 1.0]
    assert (graph[1:] == 0.0).all()


def test_a_cuav_also_knows_every_alive_muav_over_the_team_link(set_profile):
    # CUAV at (8, 8). MUAV 0 at (12, 11), 5 away (out of view), 50% battery, 20% charged;
    # MUAV 1 at (9, 8), 1 away; the CUAV itself is masked.
    others = [(12.0, 11.0, 0.2, 0.0, 0.5, 0, True), (9.0, 8.0, 0.0, 0.13, 0.7, 0, True),
              (8.0, 8.0, 0.0, 0.0, 1.0, 1, False)]
    per = Perception(set_profile, others=others)
    _, out, graph, mask = _encode(set_profile, per, "cuav", chg=[0.2, 0.1, 0.0])
    assert not np.isnan(out).any()
    assert mask.tolist() == [True, True]
    near, far = graph[0], graph[1]                                    # nearest first
    assert near[[F["dx"], F["dist"], F["near"], F["vy"], F["charged"], F["in_view"]]] == pytest.approx(
        [1 / DIAG, 1 / DIAG, 0.75, 1.0, 0.1, 1.0])
    assert far[[F["dx"], F["dy"], F["dist"], F["near"]]] == pytest.approx([4 / DIAG, 3 / DIAG, 5 / DIAG, 0.0])
    assert far[[F["vx"], F["vy"]]].tolist() == [0.0, 0.0]            # the link carries no velocity
    assert far[[F["battery"], F["charged"], F["in_view"], F["present"]]] == pytest.approx([0.5, 0.2, 0.0, 1.0])


def test_the_env_fills_node_sets_of_the_team_size(set_profile):
    env = BatchedEnv(set_profile.with_team("4m2c"), num_envs=2, seed=0)
    obs = env.reset(seeds=[0, 1])
    assert obs.graph.shape == (2, 6, 5, len(NODE_FEATURES)) and obs.graph_mask.shape == (2, 6, 5)
    # every CUAV knows every MUAV over the link
    cuav_nodes = obs.graph[:, 4:]
    muavs_known = ((cuav_nodes[..., F["is_muav"]] > 0.5) & obs.graph_mask[:, 4:]).sum(-1)
    assert (muavs_known == 4).all()
    # the mask and the present flag agree, and unused slots are zero
    assert ((obs.graph[..., F["present"]] > 0.5) == obs.graph_mask).all()
    assert (obs.graph[~obs.graph_mask] == 0.0).all()


def test_the_baselines_read_the_same_team_in_both_layouts():
    """Two envs flown with the same actions hold the same worlds; the team as the baselines read
    it is the same in both layouts (the CUAV's rows as a set: index order there, nearest first here),
    and so are greedy-cover's MUAV headings."""
    from hgam_fly.baselines.team_view import TeamView

    slots = load_profile("paper-2m1c")     # two neighbour slots: every other UAV fits, as in the set
    profiles = (slots, slots.with_layout("set"))
    envs = [BatchedEnv(p, num_envs=4, seed=3, auto_reset=False) for p in profiles]
    obs = [e.reset(seeds=np.arange(4) + 10_000) for e in envs]
    views = [TeamView(p) for p in profiles]
    teachers = [make_policy("greedy-cover", p) for p in profiles]
    for t, e in zip(teachers, envs, strict=True):
        t.reset(e, np.arange(4))
    for _ in range(60):
        (off_a, seen_a), (off_b, seen_b) = (v.nearest_cuav(o.muav, o.graph[:, :2])
                                            for v, o in zip(views, obs, strict=True))
        assert (seen_a == seen_b).all()
        np.testing.assert_allclose(off_a[seen_a], off_b[seen_b], atol=1e-4)
        team_a, team_b = (v.cuav_team(o.cuav, o.graph[:, 2:]) for v, o in zip(views, obs, strict=True))
        key = lambda team: np.sort(np.round(team[..., 4] + 10 * (team[..., 5] < 0.5), 4), -1)  # noqa: E731
        np.testing.assert_allclose(key(team_a), key(team_b), atol=1e-4)
        np.testing.assert_allclose(np.sort(team_a[..., 0], -1), np.sort(team_b[..., 0], -1), atol=1e-5)
        acts = [t.act(e, o) for t, e, o in zip(teachers, envs, obs, strict=True)]
        np.testing.assert_allclose(acts[0][:, :2], acts[1][:, :2], atol=1e-5)
        obs = [e.step(acts[0]).obs for e in envs]
