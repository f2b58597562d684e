"""The responsible-driver rules (IDM following, MOBIL gap check) and the stress keys
(TV behaviour and measurement noise beyond the modelled bounds)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest

from gridmpc_env.config import TVBehaviourConfig, TVModelConfig
from gridmpc_env.env import unwrap
from gridmpc_env.tv_rules import idm_interaction, lane_change_is_safe

RULES = TVBehaviourConfig(responsible=True)
EGO = {"model": "point_mass", "s": 50.0, "d": 1.75, "speed": 25.0, "reference_speed": 25.0}


@dataclass
class Car:
    s: float
    d: float
    v: float
    LENGTH: float = 5.0
    WIDTH: float = 2.0

    def road_velocity(self) -> tuple[float, float]:
        return self.v, 0.0


def test_idm_interaction_matches_its_closed_form() -> None:
    v = 20.0
    desired = RULES.distance + v * RULES.time_gap  # no closing speed: s* = s0 + v T
    assert idm_interaction(v, desired, 0.0, RULES) == pytest.approx(0.0)
    assert idm_interaction(v, 2 * desired, 0.0, RULES) == pytest.approx(0.75 * RULES.comfort_accel)
    closing = 4.0
    star = desired + v * closing / (2 * np.sqrt(RULES.comfort_accel * RULES.comfort_decel))
    assert idm_interaction(v, 50.0, closing, RULES) == pytest.approx(RULES.comfort_accel * (1 - (star / 50.0) ** 2))


@pytest.mark.parametrize(
    ("ev", "safe"),
    [
        (Car(s=102.0, d=5.25, v=25.0), False),  # beside, bodies overlap
        (Car(s=90.0, d=5.25, v=30.0), False),  # 5 m behind and closing: it would brake hard
        (Car(s=20.0, d=5.25, v=25.0), True),  # 75 m behind at the same speed
        (Car(s=107.0, d=5.25, v=25.0), False),  # 2 m ahead: the TV itself would brake hard
        (Car(s=60.0, d=1.75, v=25.0), True),  # in the TV's own lane: not its business
    ],
)
def test_mobil_safety_criterion(ev: Car, safe: bool) -> None:
    tv = Car(s=100.0, d=1.75, v=25.0)
    assert lane_change_is_safe(tv, [ev, tv], (3.5, 7.0), RULES) is safe


def _drive(make_env, tvs: list[dict], responsible: bool, steps: int = 60):
    env = make_env("thesis_linear_lk", ego=EGO, tvs=tvs, tv_behaviour={"responsible": responsible}, duration=30.0)
    base = unwrap(env)
    env.reset(seed=0)
    cruise = base.actions.to_normalized(np.zeros(2))  # the EV holds its speed and lane
    d, crashed = [], False
    for _ in range(steps):
        _, _, terminated, _, info = env.step(cruise)
        d.append(base.tvs[0].d)
        crashed |= info["crashed"]
        if terminated:
            break
    return np.array(d), crashed, base


def test_a_responsible_tv_waits_for_the_gap_beside_the_ev(make_env) -> None:
    # A TV in the next lane, beside the EV at its speed, drawn to change into the EV's lane now.
    beside = [{"s": 51.0, "d": 5.25, "speed": 25.0, "p_lk": 0.5, "p_lc": 0.5, "maneuver": "lc",
               "lc_direction": "right"}]  # fmt: skip
    d, crashed, base = _drive(make_env, beside, responsible=True, steps=30)
    assert not crashed and np.abs(d - 5.25).max() < 0.3  # it keeps its lane
    assert base.tvs[0].maneuver_at(base.time) == "lk"
    d, crashed, _ = _drive(make_env, beside, responsible=False, steps=30)
    assert crashed  # the unruly TV drives into the EV


def test_a_responsible_tv_changes_lanes_once_the_gap_is_open(make_env) -> None:
    # 40 m ahead of the EV and 5 m/s faster: the gap is acceptable from the start.
    ahead = [{"s": 95.0, "d": 5.25, "speed": 30.0, "p_lk": 0.5, "p_lc": 0.5, "maneuver": "lc",
              "lc_direction": "right"}]  # fmt: skip
    d, crashed, base = _drive(make_env, ahead, responsible=True)
    assert not crashed and abs(d[-1] - 1.75) < 0.3
    assert base.tvs[0].lc_committed


def test_a_responsible_tv_brakes_for_the_ev_ahead(make_env) -> None:
    # A faster TV 20 m behind the EV in its lane: IDM brakes it (within -3 m/s^2), no contact.
    behind = [{"s": 25.0, "d": 1.75, "speed": 30.0}]
    _, crashed, base = _drive(make_env, behind, responsible=True, steps=100)
    assert not crashed
    tv, ev = base.tvs[0], base.ego
    assert ev.s - tv.s - 5.0 > RULES.distance and tv.state[1] < 26.0  # it follows at the EV's speed
    _, crashed, _ = _drive(make_env, behind, responsible=False, steps=100)
    assert crashed


def test_violation_scales_the_actual_tvs_but_not_the_planners_model(make_env) -> None:
    env = make_env("thesis_linear_lk", tv_behaviour={"violation": 2.0})
    base = unwrap(env)
    nominal = TVModelConfig()
    np.testing.assert_allclose(base.tv_dynamics.u_min, [nominal.accel[0], nominal.lateral_accel[0]])
    np.testing.assert_allclose(base.actual_tv_dynamics.u_min, [2 * nominal.accel[0], 2 * nominal.lateral_accel[0]])
    np.testing.assert_allclose(base.actual_tv_dynamics.noise_bound, 2 * base.tv_dynamics.noise_bound)
    np.testing.assert_allclose(base.actual_tv_dynamics.k, base.tv_dynamics.k)  # same controller
    env.reset(seed=0)
    assert all(tv.dynamics is base.actual_tv_dynamics for tv in base.tvs)


def test_observation_violation_draws_beyond_the_bound_the_planner_keeps(make_env) -> None:
    env = make_env(
        "thesis_linear_lk", tv_model={"observation_noise": True}, tv_behaviour={"observation_violation": 3.0}
    )
    base = unwrap(env)
    bound = np.array(base.config.tv_model.observation_noise_bound)
    errors = []
    env.reset(seed=0)
    for _ in range(200):
        truth = np.array([tv.state for tv in base.tvs])
        errors.append(np.abs(base.observer.measure(base.tvs, base.np_random) - truth))
    worst = np.max(errors, axis=(0, 1))
    assert worst[0] > bound[0] and worst[0] <= 3 * bound[0] + 1e-9


@pytest.mark.parametrize("key", ["violation", "observation_violation"])
def test_stress_factors_below_one_are_refused(make_env, key: str) -> None:
    with pytest.raises(ValueError, match=f"tv_behaviour.{key}"):
        make_env("thesis_linear_lk", tv_behaviour={key: 0.5})
