"""``hgam-fly fly --team`` against our simulator started without agents and without a mission, as
three PX4 SITL instances would be: the agents hear each other only over the team link."""

from __future__ import annotations

import argparse
import json
import threading
import time

import pytest

from hgam_fly.agent.cli import add_fly_arguments
from hgam_fly.agent.squad import fly_team
from hgam_fly.sim.runner import SimConfig, Simulator, make_fleet
from tests.agent.test_flight import _children, _profile_copy
from tests.sim.fakes import free_base_port


def _args(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    add_fly_arguments(parser)
    return parser.parse_args(list(argv))


class _Vehicles:
    """Three vehicles behind their endpoints, no mission, the lockstep clock."""

    def __init__(self):
        self.base = free_base_port(3)
        self.sim = Simulator(make_fleet("2m1c"), SimConfig(realtime=False, period_s=0.05, base_port=self.base,
                                                           bind_base_port=self.base + 2000))
        self.thread = self.sim.start_background(max_wall_s=300.0)

    def close(self):
        self.sim.stop()
        self.thread.join(10.0)
        self.sim.close()


@pytest.fixture
def vehicles():
    v = _Vehicles()
    try:
        yield v
    finally:
        v.close()


def _team_args(tmp_path, vehicles, profile, *extra):
    link = free_base_port(3)
    return _args("--team", "2m1c", "--connect", f"udpin://127.0.0.1:{vehicles.base}", "--profile", str(profile),
                 "--policy", "greedy", "--lockstep", "--arm", "--team-link", f"udp://127.0.0.1:{link}",
                 "--run-dir", str(tmp_path / "team"), "--max-wall", "150", *extra)


@pytest.mark.slow
def test_three_agents_fly_one_mission_over_the_team_link_and_their_worlds_agree(tmp_path, vehicles):
    profile = _profile_copy(tmp_path, max_steps=60)
    before = set(_children())
    summary = fly_team(_team_args(tmp_path, vehicles, profile), progress=lambda line: None)
    assert summary["steps"] == 60 and summary["cause"] == "time limit"
    assert summary["agree"] and summary["disagreements"] == 0 and summary["estimated"] == 0
    digests = {(m["applied"], m["digest"]) for m in summary["members"]}
    assert len(digests) == 1                                      # the same world in every member
    for m in summary["members"]:
        assert m["digests_checked"] > 100 and m["lost"] == []
        assert m["link"]["by_type"]["HGAM_TEAM_STEP"] >= 2 * 60  # every mate's record of every step
    assert summary["metrics"]["C"] > 0.05                         # the MUAVs collected in the shadow world
    assert summary["exit_codes"] == [0, 0, 0]
    time.sleep(0.5)
    assert set(_children()) <= before                             # no agent left behind
    assert json.loads((tmp_path / "team" / "team.json").read_text())["agree"]


@pytest.mark.slow
def test_a_signed_team_link_refuses_a_forger_and_still_agrees(tmp_path, vehicles):
    from hgam_fly.link.team import parse_team_link

    key = tmp_path / "team.key"
    key.write_text("correct horse battery staple\n")
    profile = _profile_copy(tmp_path, max_steps=40)
    args = _team_args(tmp_path, vehicles, profile, "--team-key", str(key))
    plan = parse_team_link(args.team_link, 3)
    stop = threading.Event()

    def forge():                 # an unsigned stranger claiming to be member 2, from another port
        import socket

        from hgam_fly.link.dialect import load_dialect
        from hgam_fly.link.framing import FramePacker

        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        packer = FramePacker(load_dialect().MAVLink(None, srcSystem=3, srcComponent=191))
        while not stop.is_set():
            frame = packer.pack("HGAM_TEAM_STEP", 0, 0, 5, 0, 0, 1.0, 1.0, 0.1, 2, 1, 0)
            for addr in plan.addresses[:2]:
                sock.sendto(frame, addr)
            time.sleep(0.05)
        sock.close()

    thread = threading.Thread(target=forge, daemon=True)
    thread.start()
    try:
        summary = fly_team(args, progress=lambda line: None)
    finally:
        stop.set()
        thread.join(2.0)
    assert summary["agree"] and summary["steps"] == 40
    refused = [m["link"]["refused_unsigned"] for m in summary["members"][:2]]
    assert all(r > 0 for r in refused)


@pytest.mark.slow
def test_a_mate_that_falls_silent_is_lost_in_every_world_and_the_others_fly_on(tmp_path, vehicles):
    """The CUAV's agent is killed mid-mission: the MUAVs' worlds lose it at the same step and agree."""
    profile = _profile_copy(tmp_path, max_steps=80)
    summary = fly_team(_team_args(tmp_path, vehicles, profile), progress=lambda line: None, kill_at_step={2: 50})
    assert summary["killed"] == {2: 50} and summary["agree"] and summary["finished"] == 2
    muavs = summary["members"][:2]
    assert summary["members"][2] is None and all(m is not None for m in muavs)
    assert all(m["lost"] == [2] for m in muavs) and summary["steps"] == 80
    assert len({(m["applied"], m["digest"]) for m in muavs}) == 1
