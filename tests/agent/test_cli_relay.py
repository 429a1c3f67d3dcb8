"""``hgam-fly sim``'s relay options reach the team's relay; they are refused without agents."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

from hgam_fly.cli import main


def test_sim_passes_the_relay_options_to_the_mission(monkeypatch, tmp_path):
    seen = {}

    def fake_fly_mission(profile, **kw):
        seen.update(kw)
        metrics = {"C": 0.5, "omega": 0.5, "upsilon": 0.5, "D": 0.5, "F": 1.0}
        return SimpleNamespace(metrics=metrics, steps=700, max_steps=700, cause="time limit", wall_s=1.0,
                               flight_wall_s=1.0, trace=None, run_dir=Path(tmp_path))

    monkeypatch.setattr("hgam_fly.sim.team.fly_mission", fake_fly_mission)
    assert main(["sim", "--uavs", "2m1c", "--policy", "greedy", "--relay-loss", "0.3", "--relay-latency", "0.3"]) == 0
    assert seen["relay_loss"] == 0.3 and seen["relay_latency_s"] == 0.3
    seen.clear()
    assert main(["sim", "--uavs", "2m1c", "--policy", "greedy"]) == 0
    assert "relay_loss" not in seen and "relay_latency_s" not in seen     # the simulator's nominal relay


def test_relay_options_without_agents_are_refused(capsys):
    assert main(["sim", "--no-agents", "--relay-loss", "0.3"]) == 2
    assert "--no-agents" in capsys.readouterr().err


def _fake_flight(seen: dict, tmp_path):
    def fly(profile, **kw):
        seen.update(kw)
        metrics = {"C": 0.5, "omega": 0.5, "upsilon": 0.5, "D": 0.5, "F": 1.0}
        return SimpleNamespace(metrics=metrics, steps=700, max_steps=700, cause="time limit", wall_s=1.0,
                               flight_wall_s=1.0, trace=None, run_dir=Path(tmp_path))
    return fly


def test_sim_passes_its_ports_and_period_to_the_mission_and_to_planner_missions(monkeypatch, tmp_path):
    seen: dict = {}
    monkeypatch.setattr("hgam_fly.sim.team.fly_mission", _fake_flight(seen, tmp_path))
    assert main(["sim", "--policy", "greedy", "--base-port", "16540", "--bind-base-port", "16580",
                 "--period", "0.05"]) == 0
    assert (seen["base_port"], seen["bind_base_port"], seen["period_s"]) == (16540, 16580, 0.05)
    seen.clear()
    monkeypatch.setattr("hgam_fly.sim.mission_flight.fly_autopilot_missions", _fake_flight(seen, tmp_path))
    assert main(["sim", "--policy", "planner-mission", "--bind-base-port", "16580"]) == 0
    assert (seen["base_port"], seen["bind_base_port"]) == (None, 16580)


def test_sim_refuses_the_vehicle_only_options_by_name_with_agents(capsys):
    assert main(["sim", "--policy", "greedy", "--gcs", "127.0.0.1:14550", "--duration", "5"]) == 2
    err = capsys.readouterr().err
    assert "--duration, --gcs" in err and "--no-agents" in err
    assert main(["sim", "--policy", "planner-mission", "--period", "0.05"]) == 2
    assert "--period" in capsys.readouterr().err
