"""Physics against independent references: eq. 2.1-2.3, eq. 2.5 (highway-env's own
Vehicle), the TV's LQR lane change, its bounds, and the curved road's frame."""

from __future__ import annotations

import copy

import numpy as np
import pytest
from highway_env.vehicle.kinematics import Vehicle

from gridmpc_env.config import TVModelConfig
from gridmpc_env.env import unwrap
from gridmpc_env.tv_model import TVDynamics

DT = 0.2


def _ab(dt: float) -> tuple[np.ndarray, np.ndarray]:
    """eq. 2.3 typed in from the thesis, independent of gridmpc_env.tv_model."""
    a = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1]], dtype=float)
    b = np.array([[0.5 * dt**2, 0], [dt, 0], [0, 0.5 * dt**2], [0, dt]], dtype=float)
    return a, b


def test_point_mass_ev_follows_eq_2_1_exactly(make_env) -> None:
    env = make_env("thesis_linear_lk", tvs=[])
    base = unwrap(env)
    env.reset(seed=0)
    a, b = _ab(DT)
    x = np.array([10.0, 26.0, 1.75, 0.0])
    rng = np.random.default_rng(0)
    for _ in range(40):
        u = np.array([rng.uniform(-2, 2), rng.uniform(-0.3, 0.3)])
        env.step(base.actions.to_normalized(u))
        x = a @ x + b @ u
        np.testing.assert_allclose(base.ego.state, x, rtol=0, atol=1e-9)


def test_tv_follows_eq_2_11_with_its_applied_acceleration(make_env) -> None:
    env = make_env("thesis_bicycle_lc")
    base = unwrap(env)
    env.reset(seed=3)
    a, b = _ab(DT)
    tv = base.tvs[0]
    for _ in range(30):
        x = tv.state.copy()
        env.step(np.array([0.4, 0.0]))
        np.testing.assert_allclose(tv.state, a @ x + b @ tv.accel, atol=1e-9)


def test_bicycle_ev_matches_highway_env_vehicle(make_env) -> None:
    """eq. 2.5 on a straight road is highway-env's Vehicle.step (l_f = l_r = L/2)."""
    env = make_env("thesis_bicycle_lc", tvs=[])
    base = unwrap(env)
    env.reset(seed=0)
    reference = Vehicle(None, [10.0, -1.75], heading=0.0, speed=26.0)  # highway-env frame: y down
    rng = np.random.default_rng(1)
    dt_sub = 1.0 / base.config.simulation_frequency
    for _ in range(50):
        accel, steer = rng.uniform(-2.0, 2.0), rng.uniform(-0.02, 0.02)
        env.step(base.actions.to_normalized(np.array([accel, steer])))
        # highway-env's y points down, so a left steer is a negative steering angle there.
        reference.act({"acceleration": accel, "steering": -steer})
        for _ in range(base.config.substeps):
            reference.step(dt_sub)
        s, v, d, phi = base.ego.state
        assert (s, -d, phi, v) == pytest.approx(
            (reference.position[0], reference.position[1], -reference.heading, reference.speed), abs=1e-9
        )


def test_tv_lane_change_reaches_and_settles_in_adjacent_lane(make_env) -> None:
    env = make_env("thesis_bicycle_lc", tvs=[{"s": 40.0, "d": 1.75, "speed": 27.0, "p_lk": 0.0, "p_lc": 1.0}])
    base = unwrap(env)
    env.reset(seed=0)
    d = []
    for _ in range(100):  # 20 s, no collision: the EV stays behind
        env.step(base.actions.to_normalized(np.array([0.0, 0.0])))
        d.append(base.tvs[0].state[2])
    d = np.array(d)
    assert d.max() < 5.25 + 0.15  # no big overshoot
    reached = np.argmax(np.abs(d - 5.25) < 0.15) * DT
    assert 5.0 < reached < 12.0  # bounded lateral acceleration: a lane change takes seconds
    assert np.abs(d[-25:] - 5.25).max() < 0.15  # settled for the last 5 s (noise only)


def test_tv_acceleration_never_leaves_its_bounds_even_with_noise(make_env) -> None:
    noisy = {"noise_std": [3.0, 1.0]}  # ten and twenty times the default noise
    env = make_env("thesis_curved_two_tv", tv_model=noisy)
    base = unwrap(env)
    env.reset(seed=5)
    cfg = base.config.tv_model
    accels, lat_speeds = [], []
    for _ in range(150):
        _, _, terminated, _, _ = env.step(np.array([0.5, 0.0]))
        accels += [tv.accel.copy() for tv in base.tvs]
        lat_speeds += [tv.state[3] for tv in base.tvs]
        if terminated:
            break
    accels = np.array(accels)
    assert accels[:, 0].min() >= cfg.accel[0] - 1e-12 and accels[:, 0].max() <= cfg.accel[1] + 1e-12
    assert accels[:, 1].min() >= cfg.lateral_accel[0] - 1e-12 and accels[:, 1].max() <= cfg.lateral_accel[1] + 1e-12
    assert np.abs(lat_speeds).max() <= cfg.lateral_speed[1] + 1e-12
    # the noise really is large: the bounds are reached
    assert accels[:, 1].max() == pytest.approx(cfg.lateral_accel[1])


def test_truncated_noise_stays_within_w_max() -> None:
    dyn = TVDynamics.from_config(TVModelConfig(), DT)
    rng = np.random.default_rng(0)
    w = np.array([dyn.sample_noise(rng) for _ in range(20000)])
    assert np.all(np.abs(w) <= dyn.noise_bound)
    np.testing.assert_allclose(w.std(axis=0), dyn.noise_std, rtol=0.05)  # truncation at 3 sigma barely narrows


def test_lqr_gains_have_structure_of_eq_2_13_and_stabilize() -> None:
    dyn = TVDynamics.from_config(TVModelConfig(), DT)
    k = dyn.k
    assert k[0, 0] == k[0, 2] == k[0, 3] == k[1, 0] == k[1, 1] == 0.0
    assert k[0, 1] < 0 and k[1, 2] < 0 and k[1, 3] < 0
    # closed loop A + B K: s integrates v (eigenvalue 1), the rest strictly stable
    eig = np.sort(np.abs(np.linalg.eigvals(dyn.closed_loop)))
    assert eig[-1] == pytest.approx(1.0) and eig[-2] < 1.0


def test_lqr_gain_is_the_riccati_optimum() -> None:
    """Cross-check against a brute-force finite-horizon Riccati recursion."""
    dyn = TVDynamics.from_config(TVModelConfig(), DT)
    w = TVModelConfig().lqr
    a2, b2 = np.array([[1, DT], [0, 1]]), np.array([[0.5 * DT**2], [DT]])
    q, r = np.diag([w.lateral, w.lateral_speed]), np.array([[w.lateral_accel]])
    p = q.copy()
    for _ in range(5000):
        k = np.linalg.solve(r + b2.T @ p @ b2, b2.T @ p @ a2)
        p = q + a2.T @ p @ (a2 - b2 @ k)
    np.testing.assert_allclose(-dyn.k[1, 2:], k[0], rtol=1e-8)


def test_curved_road_curvature_and_lane_centre_keeps_d(make_env) -> None:
    env = make_env("thesis_curved_two_tv")
    base = unwrap(env)
    geometry = base.geometry
    assert geometry.curvature(199.9) == 0.0
    assert geometry.curvature(np.array([200.0, 500.0, 1400.0])).tolist() == [0.002] * 3
    # highway-env's own lane centre (an independent parametrization of the arc) maps to
    # a constant d in our road frame, and its arc length to s along the right edge.
    lane = base.road.network.get_lane(("b", "c", geometry.highway_lane_id(0)))
    for longitudinal in np.linspace(0.0, 1000.0, 21):
        x, y_down = lane.position(longitudinal, 0.0)
        s, d = geometry.to_road(x, -y_down)
        assert d == pytest.approx(1.75, abs=1e-9)
        assert s == pytest.approx(200.0 + longitudinal / (1 - 0.002 * 1.75), abs=1e-6)


def test_bicycle_drives_along_the_arc_at_constant_d(make_env) -> None:
    """Steady cornering on the arc (eq. 2.7): course along the lane, yaw rate = v K_lane."""
    env = make_env("thesis_curved_two_tv", tvs=[], ego={"s": 300.0})
    base = unwrap(env)
    env.reset(seed=0)
    ego = base.ego
    kappa, d0, l_r = 0.002, 1.75, ego.l_r
    alpha = np.arcsin(l_r * kappa / (1 - kappa * d0))  # phi_dot = 0 with the course on the lane
    delta = np.arctan(2.0 * np.tan(alpha))  # inverse of eq. 2.7e with l_f = l_r
    ego.state = np.array([300.0, 26.0, d0, -alpha])
    lane = base.road.network.get_lane(("b", "c", base.geometry.highway_lane_id(0)))
    for _ in range(100):
        env.step(base.actions.to_normalized(np.array([0.0, delta])))
        assert ego.state[2] == pytest.approx(d0, abs=1e-9)
    # and the world pose lies on highway-env's drawn lane centre
    _, lateral = lane.local_coordinates(ego.position)
    assert lateral == pytest.approx(0.0, abs=1e-6)


def test_frame_round_trip_on_curved_road(make_env) -> None:
    base = unwrap(make_env("thesis_curved_two_tv"))
    rng = np.random.default_rng(0)
    s = rng.uniform(0, 1500, 500)
    d = rng.uniform(0, 7, 500)
    xy = base.geometry.to_world(s, d)
    back = base.geometry.to_road(xy[:, 0], xy[:, 1])
    np.testing.assert_allclose(back[:, 0], s, atol=1e-8)
    np.testing.assert_allclose(back[:, 1], d, atol=1e-8)


def test_env_copy_is_independent(make_env) -> None:
    env = make_env("thesis_linear_lk")
    env.reset(seed=0)
    clone = copy.deepcopy(unwrap(env))
    env.step(np.array([1.0, 0.0]))
    assert clone.ego.state[0] == pytest.approx(10.0)


def test_compiled_tv_rollout_agrees_with_numpy_and_with_stepping() -> None:
    """The compiled prediction rollout against its numpy form (to rounding) and against the
    TV model stepped by hand with the clipped LQR input (eq. 2.11-2.12)."""
    dyn = TVDynamics.from_config(TVModelConfig(), DT)
    a, b = _ab(DT)
    rng = np.random.default_rng(11)
    for _ in range(300):
        n = int(rng.integers(0, 9))
        xi0 = rng.normal([200.0, 25.0, 5.0, 0.0], [100.0, 5.0, 2.0, 0.5], (n, 4))
        refs = rng.normal([200.0, 27.0, 5.0, 0.0], [100.0, 5.0, 2.0, 0.1], (n, 4))
        refs[rng.random(n) < 0.3] = np.nan  # bias only (a worst-case extreme)
        bias = rng.normal(0.0, 2.0, (n, 2)) * (rng.random((n, 1)) < 0.5)
        paths = dyn.rollout(xi0, 13, refs, bias)
        np.testing.assert_allclose(paths, dyn.rollout_numpy(xi0, 13, refs, bias), rtol=0, atol=1e-9)
        for r in range(n):
            xi = xi0[r].copy()
            for h in range(13):
                feedback = dyn.k @ (xi - refs[r]) if not np.isnan(refs[r, 0]) else np.zeros(2)
                low, high = dyn.input_bounds(xi)
                xi = a @ xi + b @ np.clip(feedback + bias[r], low, high)
                np.testing.assert_allclose(paths[r, h + 1], xi, rtol=0, atol=1e-9)
