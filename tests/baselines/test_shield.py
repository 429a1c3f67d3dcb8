"""The action shield's flight stages (brake, battery hold) against hand-worked cases and the
property the brake must always keep."""

import json

import numpy as np
import pytest

from hgam_fly.baselines.shield import BRAKE_MARGIN, HOLD_BELOW, Shield
from hgam_fly.profile import load_profile
from hgam_fly.resources import resource_dir

VIEW = 4.0
BRAKE = {"radius": 0.2, "step_length": 0.13, "hover_below_norm": 0.05, "full_step_norm": 0.5, "margin": 0.08}


def _brake_only() -> Shield:
    """Steering that never turns (safe 1e-6 units) in front of the brake: the brake alone."""
    return Shield(16, VIEW, 1e-6, brake=BRAKE)


def _obs(ranges: dict[int, float], energy: float = 1.0) -> np.ndarray:
    """One MUAV observation: 16 laser ranges (beam k at 2 pi k / 16) over the view range, free
    unless given, then the remaining energy at index 16."""
    obs = np.ones(17)
    for beam, r in ranges.items():
        obs[beam] = r / VIEW
    obs[16] = energy
    return obs


@pytest.mark.parametrize("wall, action, expected", [
    # a full step (0.13) ends 0.35 - 0.13 = 0.22 from the wall, inside 0.2 + 0.08; half of it
    # (0.065) ends at 0.285: flown, with the norm of a half step, 0.05 + 0.5 * 0.45 = 0.275
    (0.35, (1.0, 0.0), (0.275, 0.0)),
    # 0.30 - 0.13, - 0.065 and - 0.0325 all end inside 0.28: hover
    (0.30, (1.0, 0.0), (0.0, 0.0)),
    # 0.5 - 0.13 = 0.37 keeps clear: the action is flown as it is
    (0.50, (1.0, 0.0), (1.0, 0.0)),
    # a half step (norm 0.275, 0.065 units) at 0.30: its half ends at 0.2675, its quarter
    # (0.01625) at 0.28375: flown with norm 0.05 + 0.125 * 0.45 = 0.10625
    (0.30, (0.275, 0.0), (0.10625, 0.0)),
    # a hover stays a hover
    (0.21, (0.01, 0.0), (0.01, 0.0)),
])
def test_the_brake_shortens_a_step_towards_a_wall_by_hand(wall, action, expected):
    out = _brake_only()(_obs({0: wall}), np.array(action), role="muav")
    np.testing.assert_allclose(out, expected, atol=1e-12)


def test_the_brake_lets_a_uav_fly_away_from_what_is_close_behind_it():
    # the surface 0.25 behind (beam 8, -x): after a full step +x it is 0.38 away
    out = _brake_only()(_obs({8: 0.25}), np.array([1.0, 0.0]))
    np.testing.assert_allclose(out, [1.0, 0.0])


def test_the_battery_hold_stops_a_low_muav_and_nothing_else():
    shield = Shield(16, VIEW, 1e-6, battery_hold={"below": 0.05, "energy_at": 16})
    act = np.array([0.6, 0.8])
    np.testing.assert_allclose(shield(_obs({}, energy=0.04), act, role="muav"), [0.0, 0.0])
    np.testing.assert_allclose(shield(_obs({}, energy=0.06), act, role="muav"), act)
    np.testing.assert_allclose(shield(_obs({}, energy=0.04), act, role="cuav"), act)   # CUAVs have no such field


def test_whatever_the_brake_flies_keeps_every_seen_surface_clear():
    rng = np.random.default_rng(7)
    shield = _brake_only()
    dirs = shield.dirs
    k = 4000
    ranges = np.where(rng.random((k, 16)) < 0.3, rng.uniform(0.1, 1.0, (k, 16)), VIEW)
    obs = np.concatenate([ranges / VIEW, np.ones((k, 1))], axis=1)
    act = rng.uniform(-1.0, 1.0, (k, 2))
    out = shield(obs, act)
    norm_in, norm_out = np.linalg.norm(act, axis=1), np.linalg.norm(out, axis=1)
    frac = np.clip((norm_out - 0.05) / 0.45, 0.0, 1.0)
    move = out / np.maximum(norm_out, 1e-12)[:, None] * (frac * 0.13)[:, None]
    hits = ranges[..., None] * dirs                                           # (K, N, 2)
    gap = np.linalg.norm(hits - move[:, None, :], axis=-1)
    gap = np.where(ranges < VIEW, gap, np.inf).min(axis=1)
    flew = frac > 0
    assert flew.sum() > k // 3 and (~flew).sum() > 0       # both outcomes occur in the sample
    assert np.all(gap[flew] > 0.2 + 0.08)
    assert np.all(norm_out <= np.maximum(norm_in, 0.0) + 1e-12)              # never a longer step
    # the direction is the (steered) actor's own
    both = flew & (norm_in > 1e-9)
    cos = (out[both] * act[both]).sum(1) / (norm_out[both] * norm_in[both])
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)


def test_stages_travel_in_the_manifest_and_old_manifests_fly_without_them():
    prof = load_profile("paper-2m1c")
    flight = Shield.from_profile(prof, flight=True)
    back = Shield.from_dict(json.loads(json.dumps(flight.to_dict())))
    assert back.brake == flight.brake and back.hold == flight.hold
    assert back.brake["margin"] == BRAKE_MARGIN and back.hold == (HOLD_BELOW, 21)
    trained = Shield.from_profile(prof)
    assert trained.brake is None and trained.hold is None
    assert Shield.from_dict(trained.to_dict()).brake is None


def test_the_shipped_paper_specialists_fly_with_brake_and_hold():
    for name in ("paper-2m1c-hgam", "paper-2m1c-hgam-s0", "paper-2m1c-hgam-s1", "paper-2m1c-hgam-s2"):
        manifest = json.loads((resource_dir("policies") / name / "manifest.json").read_text())
        shield = Shield.from_dict(manifest["action"]["shield"])
        assert shield.brake is not None and shield.hold is not None, name
        energy = next(f for f in manifest["observation"]["muav"]["fields"] if f["name"] == "energy")
        assert shield.hold[1] == energy["start"], name


def test_the_cli_offers_the_shields_stage_sets():
    from hgam_fly.baselines.shield import STAGES
    from hgam_fly.cli.train import SHIELD_STAGES

    assert SHIELD_STAGES == STAGES


def test_a_manifest_stage_missing_a_field_is_refused_by_name():
    from hgam_fly.errors import PolicyError

    d = Shield.from_profile(load_profile("paper-2m1c"), flight=True).to_dict()
    del d["brake"]["margin"]
    with pytest.raises(PolicyError, match=r"action\.shield\.brake .* lacks margin"):
        Shield.from_dict(d)
