"""EV prediction models reproduce the env (Assumption 4); the QP equals an independent solve."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.optimize import minimize

from agents.ev_model import BicycleModel, PointMassModel, make_model
from agents.mpc import Terminal
from agents.qp import MPCQP
from agents.settings import SolverSettings
from gridmpc_env.env import unwrap


@pytest.mark.parametrize(("scenario", "start_s"), [("thesis_linear_lk", 10.0), ("thesis_bicycle_lc", 10.0),
                                                   ("thesis_curved_two_tv", 185.0)])  # fmt: skip
def test_model_reproduces_the_env(scenario: str, start_s: float) -> None:
    env = gym.make("gridmpc-highway-v0", scenario=scenario, config={"tvs": []})
    base = unwrap(env)
    env.reset(seed=0)
    base.ego.state[0] = start_s  # the curved case crosses the start of the arc at 200 m
    model = make_model(base)
    assert isinstance(model, PointMassModel if base.config.ego.model == "point_mass" else BicycleModel)
    rng = np.random.default_rng(0)
    x = base.ego.state.copy()
    for _ in range(40):
        u = rng.uniform(model.u_min * 0.6, model.u_max * 0.6)
        predicted = model.step(x, u)
        env.step(base.actions.to_normalized(u))
        np.testing.assert_allclose(base.ego.state, predicted, atol=1e-9)
        x = base.ego.state.copy()


@pytest.mark.parametrize("scenario", ["thesis_linear_lk", "thesis_bicycle_lc"])
def test_rollouts_equal_stepping_bit_for_bit(scenario: str) -> None:
    """The compiled point-mass rollout and the bicycle's mapaccum give exactly the states of
    numpy's A x + B u (point mass) and of the casadi step function (bicycle), step by step."""
    model = make_model(unwrap(gym.make("gridmpc-highway-v0", scenario=scenario)))
    rng = np.random.default_rng(3)
    for _ in range(200):
        x0 = rng.normal([300.0, 25.0, 3.0, 0.0], [200.0, 5.0, 2.0, 0.05])
        u = rng.uniform(model.u_min, model.u_max, (int(rng.integers(1, 25)), 2))
        stepped = [x0]
        for uk in u:
            prev = stepped[-1]
            stepped.append(model.a @ prev + model.b @ uk if isinstance(model, PointMassModel)
                           else np.asarray(model.f(prev, uk, 40.0)).ravel())  # fmt: skip
        assert np.array_equal(model.rollout(x0, u, 40.0), np.array(stepped))


def test_bicycle_linearization_through_the_buffer_equals_casadis_call() -> None:
    """The buffered Jacobian map gives the bits of calling the casadi function with DMs."""
    model = BicycleModel(unwrap(gym.make("gridmpc-highway-v0", scenario="random_curved_bicycle")))
    rng = np.random.default_rng(5)
    n = 12
    for _ in range(50):
        x = rng.normal([10.0, 25.0, 3.0, 0.0], [5.0, 5.0, 2.0, 0.05], (n + 1, 4))
        u = rng.normal([0.0, 0.0], [2.0, 0.03], (n, 2))
        s = float(rng.uniform(0.0, 400.0))
        a, b, c = model.linearize(x, u, s)
        f, jx, ju = model.f_jac.map(n)(x[:n].T, u.T, s)
        a_dm = np.asarray(jx).reshape(4, n, 4).transpose(1, 0, 2)
        b_dm = np.asarray(ju).reshape(4, n, 2).transpose(1, 0, 2)
        c_dm = np.asarray(f).T - np.einsum("kij,kj->ki", a_dm, x[:n]) - np.einsum("kij,kj->ki", b_dm, u)
        assert np.array_equal(a, a_dm) and np.array_equal(b, b_dm) and np.array_equal(c, c_dm)


def test_bicycle_linearization_matches_finite_differences() -> None:
    base = unwrap(gym.make("gridmpc-highway-v0", scenario="thesis_curved_two_tv"))
    model = BicycleModel(base)
    x = np.array([[250.0, 27.0, 2.0, 0.01]])
    u = np.array([[0.5, 0.01]])
    a, b, c = model.linearize(x, u)
    eps = 1e-6
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = eps
        fd = (model.step(x[0] + dx, u[0]) - model.step(x[0] - dx, u[0])) / (2 * eps)
        np.testing.assert_allclose(a[0][:, j], fd, atol=1e-6)
    np.testing.assert_allclose(a[0] @ x[0] + b[0] @ u[0] + c[0], model.step(x[0], u[0]), atol=1e-9)


def test_tiny_qp_equals_an_independent_solution() -> None:
    """The sparse OSQP problem against scipy's SLSQP on the condensed (input-only) problem."""
    n, dt = 5, 0.2
    a = np.array([[1, dt, 0, 0], [0, 1, 0, 0], [0, 0, 1, dt], [0, 0, 0, 1.0]])
    b = np.array([[0.5 * dt * dt, 0], [dt, 0], [0, 0.5 * dt * dt], [0, dt]])
    q, r = np.array([0.0, 1.0, 0.6, 1.0]), np.array([0.5, 4.0])
    qp = MPCQP(n, q, r, 5 * q, SolverSettings(eps_abs=1e-8, eps_rel=1e-8))
    x0 = np.array([0.0, 26.0, 1.75, 0.0])
    x_ref = np.tile([0.0, 30.0, 5.25, 0.0], (n, 1))
    bounds_x = np.tile([-np.inf, 0.0, 1.0, -1.5], (n, 1)), np.tile([np.inf, 40.0, 6.0, 1.5], (n, 1))
    bounds_u = np.tile([-6.0, -1.0], (n, 1)), np.tile([3.0, 1.0], (n, 1))
    region_a = np.tile(np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]]), (n, 1, 1))
    region_b = np.tile([1e3, 1e3, 4.0, -1.0], (n, 1))  # d in [1, 4]: the reference 5.25 is cut off
    dyn = (np.tile(a, (n, 1, 1)), np.tile(b, (n, 1, 1)), np.zeros((n, 4)))
    res = qp.solve(x0, dyn, x_ref, bounds_x, bounds_u, region_a, region_b)
    assert res.solved

    def roll(u):
        x, out = x0, []
        for k in range(n):
            x = a @ x + b @ u[2 * k : 2 * k + 2]
            out.append(x)
        return np.array(out)

    def cost(u):
        e = roll(u) - x_ref
        w = np.tile(q, (n, 1))
        w[-1] = 5 * q
        return np.sum(w * e * e) + np.sum(np.tile(r, n) * u * u)

    cons = [
        {"type": "ineq", "fun": lambda u: 4.0 - roll(u)[:, 2]},
        {"type": "ineq", "fun": lambda u: roll(u)[:, 2] - 1.0},
        {"type": "ineq", "fun": lambda u: 1.5 - np.abs(roll(u)[:, 3])},
    ]
    ref = minimize(cost, np.zeros(2 * n), method="SLSQP", bounds=[(-6, 3), (-1, 1)] * n, constraints=cons,
                   options={"ftol": 1e-14, "maxiter": 1000})  # fmt: skip
    np.testing.assert_allclose(res.u, ref.x.reshape(n, 2), atol=1e-5)
    assert res.x[:, 2].max() <= 4.0 + 1e-6  # the region bound is active


def test_infeasible_qp_is_reported_not_raised() -> None:
    n = 4
    qp = MPCQP(n, np.array([0.0, 1, 1, 1]), np.array([1.0, 1]), np.array([0.0, 1, 1, 1]), SolverSettings())
    a = np.tile(np.eye(4), (n, 1, 1))
    b = np.zeros((n, 4, 2))
    region_a = np.tile(np.array([[0.0, 1.0], [0.0, -1.0], [1.0, 0.0], [-1.0, 0.0]]), (n, 1, 1))
    region_b = np.tile([1.0, 1.0, 1e3, 1e3], (n, 1))  # d in [-1, 1] but d stays at 5
    res = qp.solve(
        np.array([0.0, 0.0, 5.0, 0.0]), (a, b, np.zeros((n, 4))), np.zeros((n, 4)),
        (np.full((n, 4), -np.inf), np.full((n, 4), np.inf)), (np.full((n, 2), -1.0), np.full((n, 2), 1.0)),
        region_a, region_b,
    )  # fmt: skip
    assert not res.solved and "infeasible" in res.status


def test_contradictory_bounds_are_infeasible_without_a_solve() -> None:
    n = 3
    qp = MPCQP(n, np.array([0.0, 1, 1, 1]), np.array([1.0, 1]), np.array([0.0, 1, 1, 1]), SolverSettings())
    lower, upper = np.full((n, 4), -np.inf), np.full((n, 4), np.inf)
    lower[-1, 0], upper[-1, 0] = 10.0, 5.0  # s_N >= 10 and s_N <= 5
    res = qp.solve(
        np.zeros(4), (np.tile(np.eye(4), (n, 1, 1)), np.zeros((n, 4, 2)), np.zeros((n, 4))), np.zeros((n, 4)),
        (lower, upper), (np.full((n, 2), -1.0), np.full((n, 2), 1.0)), np.zeros((n, 4, 2)), np.ones((n, 4)),
    )  # fmt: skip
    assert not res.solved and res.status == "empty bounds"


def _violation_numpy(states, u, a, b, bounds_x, bounds_u, half_s, half_d, rows, tol) -> tuple[int, int]:
    """The verification as numpy states it (the code before the compiled kernel)."""
    if len(rows) and np.max(states[-1, 0] + rows[:, 0] * states[-1, 1] - rows[:, 1]) > tol:
        return 1, len(states) - 1
    bad = (states < bounds_x[0] - tol) | (states > bounds_x[1] + tol)
    if bad.any():
        return 2, int(np.argmax(bad.any(axis=1)))
    if np.any(u < bounds_u[0] - tol) or np.any(u > bounds_u[1] + tol):
        return 3, int(np.argmax(((u < bounds_u[0] - tol) | (u > bounds_u[1] + tol)).any(axis=1)))
    lhs = a[..., 0] * states[:, None, 0] + a[..., 1] * states[:, None, 2]
    lhs = lhs + np.abs(a[..., 0]) * half_s[:, None] + np.abs(a[..., 1]) * half_d[:, None]
    outside = np.any(lhs > b + tol, axis=1)
    return (4, int(np.argmax(outside))) if outside.any() else (0, 0)


def test_compiled_verification_equals_numpy_on_random_trajectories() -> None:
    from agents.mpc import _violation_kernel

    rng = np.random.default_rng(8)
    codes = set()
    for _ in range(3000):
        n = 12
        states = rng.normal([10.0, 25.0, 3.0, 0.0], [20.0, 5.0, 1.5, 0.5], (n, 4))
        u = rng.normal(0.0, 2.0, (n, 2))
        lo_x, hi_x = np.tile([-np.inf, 0.0, 1.0, -1.0], (n, 1)), np.tile([np.inf, 40.0, 6.0, 1.0], (n, 1))
        lo_u, hi_u = np.tile([-6.0, -3.0], (n, 1)), np.tile([3.0, 3.0], (n, 1))
        normals = rng.normal(size=(n, 4, 2))
        a = normals / np.linalg.norm(normals, axis=-1, keepdims=True)
        b = np.einsum("hrc,hc->hr", a, states[:, [0, 2]]) + rng.uniform(-0.5, 8.0, (n, 4))
        half_s, half_d = np.full(n, 2.5), np.full(n, 1.0)
        rows = rng.normal([0.5, 60.0], [0.3, 30.0], (int(rng.integers(0, 9)), 2))
        if rng.random() < 0.3:  # a trajectory inside everything
            states, u = np.clip(states, lo_x, hi_x), np.clip(u, lo_u, hi_u)
            b, rows = b + 10.0, rows[:0]
        want = _violation_numpy(states, u, a, b, (lo_x, hi_x), (lo_u, hi_u), half_s, half_d, rows, 1e-6)
        assert _violation_kernel(states, u, a, b, lo_x, hi_x, lo_u, hi_u, half_s, half_d, rows, 1e-6) == want
        codes.add(want[0])
    assert codes == {0, 1, 2, 3, 4}


@pytest.mark.parametrize("scenario", ["thesis_linear_lk", "thesis_bicycle_lc"])
def test_direct_osqp_calls_equal_the_public_wrapper(scenario: str, monkeypatch: pytest.MonkeyPatch) -> None:
    # MPCQP updates and solves OSQP's extension object directly (and keeps a linear model's
    # dynamics values in place): the same solutions, bit for bit, as the public calls.
    import agents.qp
    from agents import make_agent

    def drive(public: bool) -> list[tuple]:
        monkeypatch.setattr(agents.qp, "plain_form", public)
        env = gym.make("gridmpc-highway-v0", scenario=scenario)
        agent = make_agent("smpc_fmpc", env)
        obs, _ = env.reset(seed=3)
        agent.reset(seed=3)
        trace = []
        for _ in range(25):
            action, _ = agent.predict(obs)
            step = agent.last_step_info
            trajectory = step["smpc_trajectory"].tobytes()
            trace.append((action.tobytes(), trajectory, step["smpc_reason"], step["fmpc_reason"]))
            obs, _, terminated, truncated, _ = env.step(action)
            if terminated or truncated:
                break
        env.close()
        return trace

    assert drive(public=False) == drive(public=True)


def test_compiled_braking_rollouts_equal_the_loops(monkeypatch: pytest.MonkeyPatch) -> None:
    # The point mass's terminal-law and braking rollouts (failsafe guesses) run compiled:
    # the same floats as the Python loops, from across lane lines, beyond the road's edges,
    # stopping within the horizon and with the lateral input at its bounds.
    import agents.failsafe
    from agents import make_agent

    env = gym.make("gridmpc-highway-v0", scenario="thesis_linear_lk")
    failsafe = make_agent("smpc_fmpc", env).failsafe
    terminal = Terminal(30.0, np.zeros((0, 2)), -np.inf, 0.0, 0.0, (-np.inf, np.inf))
    rng = np.random.default_rng(9)
    for _ in range(300):
        x0 = rng.normal([300.0, 15.0, 3.5, 0.0], [100.0, 10.0, 3.0, 1.5])
        x0[1] = abs(x0[1]) * (rng.random() < 0.9)
        n, centre = int(rng.integers(1, 16)), float(rng.choice([1.75, 5.25, rng.uniform(-1, 9)]))
        terminal = terminal._replace(max_speed=float(rng.uniform(0, 30)), d_band=(centre - 0.3, centre + 0.3))
        results = []
        for plain in (False, True):
            monkeypatch.setattr(agents.failsafe, "plain_loops", plain)
            results.append([failsafe.braking_into(x0, n, None), failsafe.braking_into(x0, n, centre),
                            failsafe.braking_rollout(x0, n, terminal)])  # fmt: skip
        for compiled, loop in zip(*results, strict=True):
            assert np.array_equal(compiled[0], loop[0]) and np.array_equal(compiled[1], loop[1])
    env.close()
