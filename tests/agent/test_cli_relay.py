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
