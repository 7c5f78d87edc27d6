"""Every radio equation (the paper's eqs. (4)-(10)) against values computed by hand at Table I."""

from __future__ import annotations

import numpy as np
import pytest

from planner.radio import (
    DWELL_RADIUS_MAX_M,
    aerial_path_loss_db,
    aerial_snr,
    dbm_to_w,
    dwell_radii_m,
    elevation_angle,
    ground_gain,
    ground_snr,
    hover_points,
    los_probability,
    shannon_rate_bps,
    transmission_delay_s,
    user_rates_bps,
)
from planner.scenario import Radio, Scenario, User

TABLE_I = Radio()


def test_noise_power_dbm_to_watts() -> None:
    # -74 dBm = 10^(-10.4) W
    assert dbm_to_w(-74.0) == pytest.approx(3.9810717e-11, rel=1e-7)


def test_elevation_angle_degrees_and_radians() -> None:
    assert elevation_angle(100.0, 100.0) == pytest.approx(90.0)
    assert elevation_angle(100.0, 100.0 * np.sqrt(2)) == pytest.approx(45.0)
    assert elevation_angle(1.0, 2.0, "rad") == pytest.approx(np.pi / 6)


def test_los_probability_eq5() -> None:
    # 1 / (1 + 11.95 exp(-0.136 (90 - 11.95))) = 1 / (1 + 11.95 * 2.4525e-5)
    assert los_probability(90.0, 11.95, 0.136) == pytest.approx(0.99970671, rel=1e-7)
    assert los_probability(45.0, 11.95, 0.136) == pytest.approx(0.88226631, rel=1e-7)
    # read in radians the same geometry is almost surely NLoS: why degrees is the default
    assert los_probability(np.pi / 2, 11.95, 0.136) == pytest.approx(0.01999054, rel=1e-6)


def test_ground_average_gain_eqs4_6() -> None:
    # UAV 100 m straight above: Pr(LoS) 0.99970671; gain = 1e-4 (P + 0.3 (1 - P))
    assert ground_gain(100.0, 100.0, TABLE_I) == pytest.approx(9.9979470e-05, rel=1e-7)


def test_ground_rate_eq7() -> None:
    snr = ground_snr(100.0, 100.0, TABLE_I)
    assert snr == pytest.approx(1.25568537e7, rel=1e-7)  # 5 W * 9.998e-5 / 3.981e-11
    assert shannon_rate_bps(snr, 1e6) == pytest.approx(23.5819718e6, rel=1e-8)


def test_aerial_path_loss_eq8() -> None:
    # 20 log10(4 pi 20 m 35 GHz / c) + 2 dB = 89.3497 + 2
    assert aerial_path_loss_db(20.0, TABLE_I) == pytest.approx(91.349744, abs=1e-5)
    # free-space loss grows 6.02 dB per doubling of distance
    assert aerial_path_loss_db(40.0, TABLE_I) - aerial_path_loss_db(20.0, TABLE_I) == pytest.approx(
        20 * np.log10(2)
    )


def test_aerial_rate_eq9() -> None:
    snr = aerial_snr(20.0, TABLE_I)
    assert snr == pytest.approx(92.044025, rel=1e-6)
    assert shannon_rate_bps(snr, 1e6) == pytest.approx(6.5398416e6, rel=1e-7)


def test_table_i_literally_gives_aerial_users_a_lower_rate() -> None:
    """The paper says aerial links are better; with Table I taken literally they are not."""
    ground = shannon_rate_bps(ground_snr(100.0, 100.0, TABLE_I), 1e6)
    aerial = shannon_rate_bps(aerial_snr(20.0, TABLE_I), 1e6)
    assert aerial < ground / 3


def test_transmission_delay_eq10() -> None:
    assert transmission_delay_s(47.163943, 23.581971e6) == pytest.approx(2.0, rel=1e-6)


def _scenario(users: list[User]) -> Scenario:
    return Scenario(users=tuple(users))


def test_hover_point_above_ground_user_at_altitude_h() -> None:
    sc = _scenario([User("g", "ground", (30.0, -40.0, 0.0), 10.0, 50.0)])
    assert hover_points(sc)[0] == pytest.approx([30.0, -40.0, 100.0])
    assert user_rates_bps(sc)[0] == pytest.approx(23.5819718e6, rel=1e-8)


def test_hover_point_keeps_min_separation_from_aerial_user() -> None:
    # aerial user at 88 m, H = 100: Delta = 12 < 20, so move 16 m outwards (12-16-20)
    sc = _scenario([User("a", "aerial", (30.0, 40.0, 88.0), 10.0, 50.0)])
    p = hover_points(sc)[0]
    assert p == pytest.approx([30.0 + 16 * 0.6, 40.0 + 16 * 0.8, 100.0])
    assert np.linalg.norm(p - np.array([30.0, 40.0, 88.0])) == pytest.approx(20.0)
    assert user_rates_bps(sc)[0] == pytest.approx(6.5398416e6, rel=1e-7)


def test_dwell_radius_is_where_the_link_keeps_its_share_of_the_rate() -> None:
    """An aerial user at H right above the start: its hover point 20 m east of it (the
    minimum separation), so straight east is where the link weakens fastest. By hand,
    from SNR(d) = 92.044 (20 / d)^2 (eq. (9) at 20 m, above): 95 % of log2(1 + SNR(20))
    is kept out to 20 sqrt(92.044 / (2^(0.95 log2 93.044) - 1)) - 20 = 2.43 m: 2.4 m on
    the 0.1 m grid. A ground user 100 m below keeps 95 % beyond the 5 m cap."""
    sc = _scenario([User("a", "aerial", (0.0, 0.0, 100.0), 10.0, 50.0),
                    User("g", "ground", (30.0, -40.0, 0.0), 10.0, 50.0)])
    exact = 20.0 * np.sqrt(92.044025 / (2.0 ** (0.95 * np.log2(93.044025)) - 1.0)) - 20.0
    assert exact == pytest.approx(2.431, abs=1e-3)
    radii = dwell_radii_m(sc, share=0.95)
    assert radii[0] == pytest.approx(np.floor(exact * 10.0) / 10.0)
    assert radii[1] == DWELL_RADIUS_MAX_M
    # stricter shares shrink every radius; the ground link's too, below the cap
    strict = dwell_radii_m(sc, share=0.999)
    assert strict[0] < radii[0] and strict[1] < DWELL_RADIUS_MAX_M
