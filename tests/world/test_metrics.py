"""The paper's five episode metrics and their 95% intervals (hgam_fly/world/metrics.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hgam_fly.world.metrics import METRICS, episode_metrics, jain_index, mean_ci95, summarize

BATTERY = 100.0


def metrics(poi_data0=(1.0, 0.5, 0.0, 0.8), poi_data=(0.0, 0.25, 0.0, 0.8), poi_on=(True, True, True, False),
            e_init=(100.0, 100.0), e_con=(50.0, 150.0), e_chg=(0.0, 100.0), c_active=(30,), length=120):
    return episode_metrics(
        np.asarray(poi_data0, dtype=np.float64), np.asarray(poi_data, dtype=np.float64),
        np.asarray(poi_on, dtype=bool), np.asarray(e_init, dtype=np.float64),
        np.asarray(e_con, dtype=np.float64), np.asarray(e_chg, dtype=np.float64),
        np.asarray(c_active, dtype=np.int64), length, BATTERY,
    )


# The default episode, by hand. PoIs: 0 fully collected (1.0 -> 0), 1 half (0.5 -> 0.25),
# 2 held no data, 3 never appeared. Counted: PoIs 0 and 1, initial 1.5, collected 1.25.
# MUAVs: 0 used 50 of 100 and got no charge; 1 used 150 of 100 + 100 charged.


def test_collection_ratio_is_collected_over_initial_data_of_appeared_pois():
    assert metrics()["C"] == pytest.approx(1.25 / 1.5)


def test_omega_is_jain_over_collected_fractions():
    # collected fractions [1.0, 0.5]: (1.5)^2 / (2 * 1.25) = 0.9.
    # (The printed remaining-fraction formula would give [0, 0.5] -> 0.25 / (2 * 0.25) = 0.5.)
    assert metrics()["omega"] == pytest.approx(0.9)


def test_omega_of_everything_collected_is_one():
    assert metrics(poi_data=(0.0, 0.0, 0.0, 0.8))["omega"] == pytest.approx(1.0)


def test_upsilon_is_mean_consumed_over_available_energy():
    # mean(50 / (100 + 0), 150 / (100 + 100)) = mean(0.5, 0.75) = 0.625
    assert metrics()["upsilon"] == pytest.approx(0.625)


def test_d_is_mean_share_of_steps_spent_charging():
    assert metrics()["D"] == pytest.approx(30 / 120)
    # two CUAVs: mean(30 / 120, 60 / 120) = 0.375
    assert metrics(c_active=(30, 60))["D"] == pytest.approx(0.375)


def test_d_is_nan_without_cuavs():
    assert math.isnan(metrics(c_active=())["D"])


def test_f_is_jain_over_charged_energy_in_batteries():
    # Ec / Emax = [0, 1]: 1 / (2 * 1) = 0.5
    assert metrics()["F"] == pytest.approx(0.5)
    # [0.5, 1.0]: 2.25 / (2 * 1.25) = 0.9
    assert metrics(e_chg=(50.0, 100.0))["F"] == pytest.approx(0.9)
    # nobody charged: all-zero, 1 by convention
    assert metrics(e_chg=(0.0, 0.0))["F"] == 1.0


def test_an_episode_of_zero_length_is_counted_as_one_step():
    assert metrics(c_active=(0,), length=0)["D"] == 0.0


def test_every_metric_is_reported():
    assert tuple(metrics()) == METRICS == ("C", "omega", "upsilon", "D", "F")


@pytest.mark.parametrize(("values", "expected"), [
    ([1.0, 1.0, 1.0], 1.0), ([1.0, 0.0, 0.0], 1.0 / 3.0), ([1.0, 2.0], 0.9), ([0.0, 0.0, 0.0], 1.0), ([], 1.0),
])
def test_jain_index_of_known_vectors(values, expected):
    assert jain_index(np.asarray(values)) == pytest.approx(expected)


# --- mean and 95% interval -----------------------------------------------------------------------


def test_mean_ci95_of_one_two_three():
    # mean 2, sample std 1, t(0.975, 2 dof) = 4.303 -> half-width 4.303 / sqrt(3) = 2.484
    out = mean_ci95([1.0, 2.0, 3.0])
    assert out["mean"] == pytest.approx(2.0)
    assert out["ci95"] == pytest.approx(4.303 / math.sqrt(3.0))
    assert out["n"] == 3


def test_mean_ci95_drops_nans():
    # [1, 3]: mean 2, std sqrt(2), t(1 dof) = 12.706 -> 12.706 * sqrt(2) / sqrt(2)
    out = mean_ci95([1.0, math.nan, 3.0])
    assert out["n"] == 2
    assert out["mean"] == pytest.approx(2.0)
    assert out["ci95"] == pytest.approx(12.706)


def test_mean_ci95_of_one_value_has_no_interval_and_of_none_no_mean():
    one = mean_ci95([0.5])
    assert one["mean"] == 0.5 and math.isnan(one["ci95"]) and one["n"] == 1
    none = mean_ci95([math.nan])
    assert math.isnan(none["mean"]) and none["n"] == 0


def test_mean_ci95_uses_the_normal_quantile_beyond_thirty_degrees_of_freedom():
    # 40 values alternating 0, 1: sample std sqrt(40 * 0.25 / 39); half-width 1.96 * std / sqrt(40)
    x = [0.0, 1.0] * 20
    std = math.sqrt(40 * 0.25 / 39)
    assert mean_ci95(x)["ci95"] == pytest.approx(1.96 * std / math.sqrt(40))


def test_summarize_gives_every_metric_over_episodes():
    episodes = [dict.fromkeys(METRICS, v) for v in (1.0, 2.0, 3.0)]
    out = summarize(episodes)
    assert set(out) == set(METRICS)
    assert out["C"]["mean"] == pytest.approx(2.0)
    assert out["F"]["ci95"] == pytest.approx(4.303 / math.sqrt(3.0))
