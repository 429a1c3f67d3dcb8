"""The agent's perception from MAVLink gives the batched env's observation for the same state.

The mission world's own providers fill the messages, a real endpoint packs them and sends them
over loopback UDP, :class:`Perception` reads them and calls the world's encoder: the result must
equal the world's observation arrays field by field (lasers to the centimetre the wire carries).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from hgam_fly.agent.agent import layer_altitudes
from hgam_fly.agent.perception import Perception, TrackingNoise
from hgam_fly.agent.policy import load_agent_policy
from hgam_fly.errors import PolicyError
from hgam_fly.sim.client import VehicleLink
from hgam_fly.sim.endpoint import PortPlan, VehicleEndpoint
from hgam_fly.sim.mission import MissionWorld
from hgam_fly.world.observation import observation_specs
from tests.sim.fakes import FakeFleet, free_base_port

STREAMS = ("LOCAL_POSITION_NED", "HGAM_MISSION_STATUS", "HGAM_POIS_IN_VIEW", "OBSTACLE_DISTANCE")
# OBSTACLE_DISTANCE carries whole centimetres: 0.5 cm over 20 m/unit and a 4-unit view range
LASER_ATOL = 0.005 / 20.0 / 4.0 + 1e-6
# The mates' Kalman filters told that the reports are exact (the simulator's are), so the
# observation must equal the world's; how the filters blend noisy reports is tests/agent/test_tracking.py's.
EXACT_REPORTS = TrackingNoise(accel_std_m_s2=3.0, pos_std_m=1e-6, vel_std_m_s=1e-6)


def _fly_and_perceive(profile, seed: int = 1, steps: int = 4):
    """Move the team ``steps`` world steps towards the workspace centre; after each step send every
    vehicle's messages and let its perception observe. Returns the mission and the perceptions."""
    mission = MissionWorld(profile, episode_seed=seed)
    scale = mission.scale
    n = mission.n_uav
    fleet = FakeFleet(n)
    base = free_base_port(n)
    clock = [0.0]
    ports = PortPlan(base_port=base, bind_base_port=0)
    endpoints = [VehicleEndpoint(i, fleet, ports, now_s=lambda: clock[0], payload=mission.payload_provider(),
                                 lasers=mission.laser_provider()) for i in range(n)]
    links = [VehicleLink(base + i, target_system=i + 1) for i in range(n)]
    perceptions = [Perception(profile, i, scale, tracking=EXACT_REPORTS) for i in range(n)]
    for link, per in zip(links, perceptions, strict=True):
        link.on_message(per.handle)
    centre = np.array(profile.world.size[:2]) / 2
    heading = (centre - mission.start_xy) / np.linalg.norm(centre - mission.start_xy, axis=1, keepdims=True)
    prev = None
    try:
        for k in range(steps + 1):
            t = k * mission.step_s
            xy = mission.start_xy + heading * (profile.uav.step_length * k)
            ned = scale.to_ned_m(xy, mission.altitudes)
            vel = np.zeros_like(ned) if prev is None else (ned - prev) / mission.step_s
            prev = ned
            fleet.pos[:], fleet.vel[:], fleet.time_s = ned, vel, t
            clock[0] = t
            mission.update(t, ned, vel)
            assert mission.step == k
            sent = [0] * n
            for i, ep in enumerate(endpoints):
                before = ep.counters.tx_messages
                for name in STREAMS:
                    ep.send_now(name)
                for j in range(n):
                    if j != i:
                        ep.send_team_state(mission.shared_state(j, t))
                sent[i] = ep.counters.tx_messages - before
                ep.flush()
            for i, link in enumerate(links):
                got, deadline = 0, time.monotonic() + 3.0
                while got < sent[i] and time.monotonic() < deadline:
                    got += len(link.pump(0.05))
                assert got == sent[i], f"vehicle {i}: {got} of {sent[i]} messages arrived"
            for per in perceptions:
                per.observe(now_s=t)
    finally:
        for ep in endpoints:
            ep.close()
        for link in links:
            link.close()
    return mission, perceptions


def test_perception_from_mavlink_equals_the_worlds_observation(profile):
    mission, perceptions = _fly_and_perceive(profile)
    out = mission.env.out
    specs = observation_specs(profile)
    m = mission.n_muav
    assert len(perceptions[0].poi_ids) > 12               # the view came in several HGAM_POIS_IN_VIEW parts
    assert out.graph_mask[0].any()                        # team mates in view: the graph is not empty
    assert (out.obs_muav[0, :, specs["muav"].slice("laser")] < 1.0).any()   # walls in view: lasers see something
    for i, per in enumerate(perceptions):
        obs, graph, mask = per.observe(now_s=mission.time_s)
        role = "muav" if i < m else "cuav"
        world = out.obs_muav[0, i] if role == "muav" else out.obs_cuav[0, i - m]
        for f in specs[role].fields:
            sl = specs[role].slice(f.name)
            atol = LASER_ATOL if f.name == "laser" else 2e-6
            np.testing.assert_allclose(obs[sl], world[sl], atol=atol, rtol=0,
                                       err_msg=f"UAV {i} ({role}) field {f.name!r}")
        np.testing.assert_allclose(graph, out.graph[0, i], atol=2e-6, rtol=0)
        np.testing.assert_array_equal(mask, out.graph_mask[0, i])
        np.testing.assert_array_equal(per.visited, mission.env.state.visited[0])


def test_the_coverage_map_marks_team_mates_only_from_what_arrives(profile):
    per = Perception(profile, 0, MissionWorld(profile, 0).scale)
    assert not per.visited.any()

    class Mate:   # an HGAM_TEAM_STATE as pymavlink decodes it
        time_usec, z, vx, vy, battery, energy_remaining, energy_charged, role, alive = 0, 1.0, 0, 0, 0.5, 50, 0, 0, 1
        mate_system, x, y = 2, 15.9, 0.1

        def get_type(self):
            return "HGAM_TEAM_STATE"

    per.handle(Mate())
    g = profile.observation.coverage_grid
    assert per.visited[g - 1, 0] and per.visited.sum() == 1     # x = 15.9 -> last column, y = 0.1 -> first row
    assert per.mates_ok[1] and per.mates_batt[1] == 0.5 and not per.mates_ok[2]


def test_layers_are_the_worlds_and_policies_resolve(profile):
    np.testing.assert_allclose(layer_altitudes(profile), MissionWorld(profile, 0).altitudes)
    action = load_agent_policy("greedy", profile, index=2).act(
        np.zeros(observation_specs(profile)["cuav"].size, np.float32), np.zeros((2, 9), np.float32),
        np.zeros(2, bool))
    assert action.shape == (2,) and np.isfinite(action).all()
    with pytest.raises(PolicyError, match="planner"):
        load_agent_policy("planner", profile, index=0)
    with pytest.raises(PolicyError, match="exported folder"):
        load_agent_policy("no-such-policy", profile, index=0)


def test_the_agent_imports_no_training_code():
    import subprocess
    import sys

    code = ("import sys; from hgam_fly.agent.agent import Agent, AgentConfig; import hgam_fly.agent.team; "
            "Agent(AgentConfig(connect='udpin://127.0.0.1:1', index=2)); "
            "bad = sorted(m for m in sys.modules if m.startswith(('hgam_fly.learning', 'torch'))); "
            "assert not bad, bad")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]
