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
from hgam_fly.link.client import VehicleLink
from hgam_fly.mission.world import MissionWorld
from hgam_fly.sim.endpoint import PortPlan, VehicleEndpoint
from hgam_fly.world.observation import observation_specs
from tests.sim.fakes import FakeFleet, free_base_port

STREAMS = ("LOCAL_POSITION_NED", "HGAM_MISSION_STATUS", "HGAM_POIS_IN_VIEW", "OBSTACLE_DISTANCE")
# OBSTACLE_DISTANCE carries whole centimetres: 0.5 cm over 20 m/unit and a 4-unit view range
LASER_ATOL = 0.005 / 20.0 / 4.0 + 1e-6
# The mates' Kalman filters told that the reports are exact (the simulator's are), so the
# observation must equal the world's; how the filters blend noisy reports is tests/agent/test_tracking.py's.
EXACT_REPORTS = TrackingNoise(accel_std_m_s2=3.0, pos_std_m=1e-6, vel_std_m_s=1e-6)


class _Msg:   # a message as pymavlink decodes it
    def __init__(self, kind, **fields):
        self.kind = kind
        self.__dict__.update(fields)

    def get_type(self):
        return self.kind


def _status(step, energy=50.0):
    return _Msg("HGAM_MISSION_STATUS", step=step, alive=1, energy_remaining=energy, energy_charged=0.0,
                energy_consumed=0.0, time_usec=step * 500_000)


def _fly_and_perceive(profile, seed: int = 1, steps: int = 4):
    """Move the team ``steps`` world steps towards the workspace centre; after each step send every
    vehicle's messages and let its perception observe. Returns the mission and the perceptions."""
    mission = MissionWorld(profile, episode_seed=seed, observe=True)   # its own observations to compare with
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
            # the measured velocity lags the step's mean velocity, as a multirotor's does while it
            # ramps up: the observation must carry the world's velocity, the displacement per step
            vel = np.zeros_like(ned) if prev is None else 0.6 * (ned - prev) / mission.step_s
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


@pytest.mark.parametrize("layout", ["slots", "set"])
def test_perception_from_mavlink_equals_the_worlds_observation(layout):
    # the agent's encoder is compiled for its layout alone, the world's chooses at run time
    from hgam_fly.profile import load_profile

    profile = load_profile("paper-2m1c", layout=layout)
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


def test_the_coverage_map_marks_team_mates_once_a_step_from_what_arrives(profile):
    per = Perception(profile, 0, MissionWorld(profile, 0).scale)
    assert not per.visited.any()

    Msg, status = _Msg, _status   # messages as pymavlink decodes them

    def mate_at(time_s, y):   # UAV 1 (a MUAV) flying north at 4.4 units/s along x = 15.9
        return Msg("HGAM_TEAM_STATE", time_usec=round(time_s * 1e6), x=15.9, y=y, z=1.0, vx=0.0, vy=4.4,
                   battery=0.5, energy_remaining=50.0, energy_charged=0.0, role=0, alive=1, mate_system=2)

    per.handle(status(0))
    per.handle(mate_at(0.0, 1.9))
    assert not per.visited.any()               # the map is marked at a step's observation, not per report
    assert per.mates_ok[1] and per.mates_batt[1] == 0.5 and not per.mates_ok[2]
    per.observe(now_s=0.0)                     # no own position yet: nothing is marked
    assert not per.visited.any()
    # own position: north 30 m, east 50 m -> x 2.5, y 1.5 units (20 m per unit)
    per.handle(Msg("LOCAL_POSITION_NED", time_boot_ms=0, x=30.0, y=50.0, z=-20.0, vx=0.0, vy=0.0, vz=0.0))
    per.observe(now_s=0.0)
    g = profile.observation.coverage_grid             # 8 cells of 2 units
    assert per.visited[7, 0] and per.visited[1, 0] and per.visited.sum() == 2   # the mate's and own cell
    per.handle(mate_at(0.25, 3.0))                    # between steps, in cell (7, 1)
    per.handle(mate_at(0.5, 4.1))
    per.observe(now_s=0.5)                            # still step 0: nothing new
    assert per.visited.sum() == 2
    per.handle(status(1))
    per.observe(now_s=0.5)                            # step 1: the mate at y = 4.1, cell (7, 2)
    assert per.visited[7, 2] and per.visited.sum() == 3 and g == 8
    assert not per.visited[7, 1]                      # a cell only a report between steps was in


def test_layers_are_the_worlds_and_policies_resolve(profile):
    np.testing.assert_allclose(layer_altitudes(profile), MissionWorld(profile, 0).altitudes)
    action = load_agent_policy("greedy", profile, index=2).act(
        np.zeros(observation_specs(profile)["cuav"].size, np.float32), np.zeros((2, 9), np.float32),
        np.zeros(2, bool))
    assert action.shape == (2,) and np.isfinite(action).all()
    with pytest.raises(PolicyError, match="episode seed"):     # the planner plans an episode's layout
        load_agent_policy("planner", profile, index=0)
    assert load_agent_policy("planner", profile, index=0, episode_seed=3).name == "planner"
    with pytest.raises(PolicyError, match="exported folder"):
        load_agent_policy("no-such-policy", profile, index=0)


def test_the_agent_imports_no_training_code():
    import subprocess
    import sys

    code = ("import sys; from hgam_fly.agent.agent import Agent, AgentConfig; import hgam_fly.sim.team; "
            "Agent(AgentConfig(connect='udpin://127.0.0.1:1', index=2)); "
            "bad = sorted(m for m in sys.modules if m.startswith(('hgam_fly.learning', 'torch'))); "
            "assert not bad, bad")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr[-2000:]


@pytest.mark.slow
@pytest.mark.parametrize("layout, unused", [("slots", "_node_set"), ("set", "_neighbours")])
def test_an_agent_compiles_only_its_layouts_encoder(tmp_path, layout, unused):
    """A first run compiles what it flies: the other layout's neighbour code stays uncompiled
    (numba drops the branch on the encoder's layout constant)."""
    import os
    import subprocess
    import sys

    code = ("from hgam_fly.agent.perception import Perception; from hgam_fly.profile import load_profile; "
            "from hgam_fly.dynamics.airframe import load_world_scale; from hgam_fly.world import observation as o; "
            "p = load_profile('paper-2m1c'); "
            f"p = p.model_copy(update={{'observation': p.observation.model_copy(update={{'layout': {layout!r}}})}}); "
            "[Perception(p, i, load_world_scale('paper')).observe() for i in (0, 2)]; "
            f"assert not o.{unused}.signatures, o.{unused}.signatures; "
            "assert o._sort_known.signatures")
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path))     # a cold cache: every kernel compiles here
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert done.returncode == 0, done.stderr[-2000:]


def _mate(system, role, x, y, step):
    return _Msg("HGAM_TEAM_STATE", time_usec=step * 500_000, x=x, y=y, z=1.0, vx=0.0, vy=0.0, battery=0.5,
                energy_remaining=50.0, energy_charged=0.0, role=role, alive=1, mate_system=system)


def _own_position(per, x, y, step):
    # mission x east, y north; 20 m per unit in the paper world
    per.handle(_Msg("LOCAL_POSITION_NED", time_boot_ms=step * 500, x=y * 20.0, y=x * 20.0, z=-20.0,
                    vx=0.0, vy=0.0, vz=0.0))


def test_the_team_link_is_silent_after_three_steps_without_a_mate(profile):
    muav = Perception(profile, 0, MissionWorld(profile, 0).scale)
    cuav = Perception(profile, 2, MissionWorld(profile, 0).scale)
    np.testing.assert_array_equal(muav.team_link(), 0.0)           # nobody heard yet: no rendezvous
    for per, (x, y) in ((muav, (2.0, 3.0)), (cuav, (5.0, 5.0))):
        per.handle(_status(10, energy=20.0))
        _own_position(per, x, y, 10)
    muav.handle(_mate(3, 1, 6.0, 7.0, 10))                         # the CUAV at (6, 7)
    muav.handle(_mate(2, 0, 9.0, 9.0, 10))                         # the other MUAV
    cuav.handle(_mate(1, 0, 2.0, 3.0, 10))
    for step in (11, 12):                                          # two quiet steps: still live
        for per in (muav, cuav):
            per.handle(_status(step))
            np.testing.assert_array_equal(per.team_link(), 0.0)
    for per in (muav, cuav):
        per.handle(_status(13))
    _own_position(cuav, 4.0, 5.5, 13)                              # the CUAV flew on after it last heard
    np.testing.assert_allclose(muav.team_link(), [1.0, 4.0, 4.0])  # to the CUAV's last report
    np.testing.assert_allclose(cuav.team_link(), [1.0, 1.0, -0.5])  # back to where it was
    muav.handle(_mate(3, 1, 6.5, 7.0, 13))                         # a report: live again
    np.testing.assert_array_equal(muav.team_link(), 0.0)


def test_a_muav_that_knows_no_cuav_has_no_rendezvous(profile):
    per = Perception(profile, 0, MissionWorld(profile, 0).scale)
    per.handle(_status(0))
    _own_position(per, 2.0, 3.0, 0)
    per.handle(_mate(2, 0, 9.0, 9.0, 0))
    per.handle(_status(5))
    np.testing.assert_array_equal(per.team_link(), 0.0)


def test_a_muav_meets_the_nearest_cuav_reported_alive():
    from hgam_fly.profile import load_profile

    prof = load_profile("paper-2m1c", team="2m2c")               # MUAVs 0, 1; CUAVs 2, 3
    per = Perception(prof, 0, MissionWorld(prof, 0).scale)
    per.handle(_status(0))
    _own_position(per, 2.0, 3.0, 0)
    per.handle(_mate(3, 1, 3.0, 3.0, 0))                         # CUAV 2 one unit east...
    per.handle(_mate(4, 1, 8.0, 3.0, 0))                         # ...CUAV 3 six units east
    per.handle(_status(3))
    np.testing.assert_allclose(per.team_link(), [1.0, 1.0, 0.0])
    msg = _mate(3, 1, 3.0, 3.0, 0)
    msg.alive, msg.time_usec = 0, 100_000                        # CUAV 2 reported lost
    per.handle(msg)
    per.handle(_status(6))
    np.testing.assert_allclose(per.team_link(), [1.0, 6.0, 0.0])
