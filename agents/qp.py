"""The MPC as a sparse QP for OSQP, set up once and updated every solve.

Variables z = [x_1 .. x_N, u_0 .. u_{N-1}] with x in R^4 ([s, v, d, v_d or phi]) and
u in R^2. Constraints, in this row order:

1. dynamics   x_{k+1} - A_k x_k - B_k u_k = c_k   (x_0 enters the bounds of k = 0),
2. state bounds on x_1 .. x_N (terminal-set bounds go here too),
3. input bounds on u_0 .. u_{N-1},
4. the admissible region of every step, a_kr . [s_k, d_k] <= b_kr, r = 1..4 (eq. 2.14g),
5. :data:`TERMINAL_ROWS` rows s_N + c_j v_N <= b_j (the FMPC's terminal set, the SMPC's
   optional rear bound; unused rows inactive).

The sparsity never changes: dynamics blocks are stored dense (explicit zeros included)
so that time-varying linearizations only update values.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import osqp
import scipy.sparse as sp

from agents.settings import SolverSettings

NX, NU, NR = 4, 2, 4
"""State size, input size, half-spaces per region."""
TERMINAL_ROWS = 8
"""Rows of the terminal condition on (s_N, v_N) (the stopping condition's pieces)."""
_SOLVED = {int(osqp.SolverStatus.OSQP_SOLVED), int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)}


class QPResult(NamedTuple):
    x: np.ndarray
    """States x_1 .. x_N, shape (N, 4)."""
    u: np.ndarray
    """Inputs u_0 .. u_{N-1}, shape (N, 2)."""
    status: str
    solved: bool
    """The solver reports (possibly inaccurately) solved; the caller still verifies."""
    iterations: int


class MPCQP:
    """One OSQP instance for an N-step MPC with diagonal weights."""

    def __init__(self, horizon: int, q: np.ndarray, r: np.ndarray, s: np.ndarray, settings: SolverSettings) -> None:
        """
        Args:
            horizon: N.
            q, r, s: diagonals of Q (4,), R (2,) and the terminal S (4,).
            settings: OSQP options.
        """
        self.n = horizon
        n = horizon
        self.n_x, self.n_u = n * NX, n * NU
        self.n_z = self.n_x + self.n_u
        diag = np.concatenate([np.tile(q, n - 1), s, np.tile(r, n)])
        self.p_diag = diag
        self.p = sp.diags(diag).tocsc()
        rows, cols, slots = self._pattern()
        self.n_rows = int(rows.max()) + 1
        a = sp.coo_matrix((np.arange(1, len(rows) + 1, dtype=float), (rows, cols)), shape=(self.n_rows, self.n_z))
        a = a.tocsc()
        order = a.data.astype(np.int64) - 1  # CSC position -> slot
        self.perm = np.argsort(order)  # slot -> CSC position
        self.slots = slots
        n = horizon
        self.slot_a = np.array([slots["A"][(k, i, j)] for k in range(1, n) for i in range(NX) for j in range(NX)])
        self.slot_b = np.array([slots["B"][(k, i, j)] for k in range(n) for i in range(NX) for j in range(NU)])
        self.slot_rs = np.array([slots["Rs"][(k, r)] for k in range(n) for r in range(NR)])
        self.slot_rd = np.array([slots["Rd"][(k, r)] for k in range(n) for r in range(NR)])
        self.slot_tv = np.array([slots["Tv"][(j,)] for j in range(TERMINAL_ROWS)])
        self.values = np.zeros(len(rows))
        self._fixed_values()
        a.data = self.values[order].copy()
        self.a = a
        self.lower = np.zeros(self.n_rows)
        self.upper = np.zeros(self.n_rows)
        self.solver = osqp.OSQP()
        self.solver.setup(
            self.p, np.zeros(self.n_z), a, np.full(self.n_rows, -np.inf), np.full(self.n_rows, np.inf),
            eps_abs=settings.eps_abs, eps_rel=settings.eps_rel, max_iter=settings.max_iter,
            polishing=settings.polish, warm_starting=True, verbose=False,
        )  # fmt: skip
        self._order = order
        self._q = np.zeros(self.n_z)
        self._start = np.zeros(self.n_z)
        self._infinity = float(self.solver.constant("OSQP_INFTY"))
        native = getattr(self.solver, "_solver", None)
        calls = ("update_data_vec", "update_data_mat", "warm_start", "solve", "info", "solution")
        self._native = native if native is not None and all(hasattr(native, c) for c in calls) else None
        """The OSQP extension object behind the Python wrapper: updated and solved directly,
        the wrapper's per-call bookkeeping (a namespace of every info field, the derivative
        cache) costs as much as a small solve's iterations. The same calls with the same
        numbers (``tests/agents/test_models_and_qp.py`` compares both paths)."""
        self._dynamics_set: tuple[np.ndarray, np.ndarray] | None = None
        """The read-only A_k, B_k whose values ``values`` holds (a linear model's)."""

    # --- layout --------------------------------------------------------------------
    def xi(self, k: int) -> int:
        """Column of x_k's first entry, k = 1..N."""
        return (k - 1) * NX

    def ui(self, k: int) -> int:
        """Column of u_k's first entry, k = 0..N-1."""
        return self.n_x + k * NU

    @property
    def row_dyn(self) -> int:
        return 0

    @property
    def row_state(self) -> int:
        return self.n * NX

    @property
    def row_input(self) -> int:
        return 2 * self.n * NX

    @property
    def row_region(self) -> int:
        return 2 * self.n * NX + self.n * NU

    @property
    def row_terminal(self) -> int:
        return self.row_region + self.n * NR

    def _pattern(self) -> tuple[np.ndarray, np.ndarray, dict[str, dict[tuple[int, ...], int]]]:
        rows: list[int] = []
        cols: list[int] = []
        slots: dict[str, dict[tuple[int, ...], int]] = {}

        def add(kind, key, row, col):
            slots.setdefault(kind, {})[key] = len(rows)
            rows.append(row)
            cols.append(col)

        n = self.n
        for k in range(n):  # dynamics row block k: x_{k+1} - A_k x_k - B_k u_k
            for i in range(NX):
                row = k * NX + i
                add("eye", (k, i), row, self.xi(k + 1) + i)
                if k > 0:
                    for j in range(NX):
                        add("A", (k, i, j), row, self.xi(k) + j)
                for j in range(NU):
                    add("B", (k, i, j), row, self.ui(k) + j)
        for k in range(n):
            for i in range(NX):
                add("xb", (k, i), self.row_state + k * NX + i, self.xi(k + 1) + i)
            for j in range(NU):
                add("ub", (k, j), self.row_input + k * NU + j, self.ui(k) + j)
        for k in range(n):
            for r in range(NR):
                row = self.row_region + k * NR + r
                add("Rs", (k, r), row, self.xi(k + 1) + 0)
                add("Rd", (k, r), row, self.xi(k + 1) + 2)
        for j in range(TERMINAL_ROWS):
            add("Ts", (j,), self.row_terminal + j, self.xi(n) + 0)
            add("Tv", (j,), self.row_terminal + j, self.xi(n) + 1)
        return np.array(rows), np.array(cols), slots

    def _fixed_values(self) -> None:
        for kind in ("eye", "xb", "ub", "Ts"):
            for slot in self.slots[kind].values():
                self.values[slot] = 1.0

    # --- per solve -----------------------------------------------------------------
    def solve(
        self,
        x0: np.ndarray,
        dynamics: tuple[np.ndarray, np.ndarray, np.ndarray],
        x_ref: np.ndarray,
        bounds_x: tuple[np.ndarray, np.ndarray],
        bounds_u: tuple[np.ndarray, np.ndarray],
        region_a: np.ndarray,
        region_b: np.ndarray,
        guess: tuple[np.ndarray, np.ndarray] | None = None,
        terminal_rows: np.ndarray | None = None,
    ) -> QPResult:
        """Update the numbers and solve.

        Args:
            x0: current state (4,).
            dynamics: A_k (N, 4, 4), B_k (N, 4, 2), c_k (N, 4).
            x_ref: reference states for x_1..x_N (N, 4).
            bounds_x: lower / upper bounds on x_1..x_N, each (N, 4).
            bounds_u: lower / upper bounds on u_0..u_{N-1}, each (N, 2).
            region_a, region_b: half-spaces per step, (N, 4, 2) and (N, 4).
            guess: (x_1..x_N, u_0..u_{N-1}) to warm-start from.
            terminal_rows: (m, 2) rows (c_j, b_j) of s_N + c_j v_N <= b_j, m <= TERMINAL_ROWS;
                None or fewer leave the rest inactive.
        """
        a_k, b_k, c_k = dynamics
        n = self.n
        v = self.values
        held = self._dynamics_set
        if held is None or held[0] is not a_k or held[1] is not b_k or plain_form:
            v[self.slot_a] = -np.asarray(a_k[1:]).ravel()
            v[self.slot_b] = -np.asarray(b_k).ravel()
            # A linear model passes the same read-only matrices every solve: their values stay.
            read_only = not (np.asarray(a_k).flags.writeable or np.asarray(b_k).flags.writeable)
            self._dynamics_set = (a_k, b_k) if read_only else None
        v[self.slot_rs] = region_a[..., 0].ravel()
        v[self.slot_rd] = region_a[..., 1].ravel()
        rhs = c_k.copy()
        rhs[0] += a_k[0] @ x0
        lo, up = self.lower, self.upper
        lo[: n * NX] = up[: n * NX] = rhs.ravel()
        lo[self.row_state : self.row_input] = bounds_x[0].ravel()
        up[self.row_state : self.row_input] = bounds_x[1].ravel()
        lo[self.row_input : self.row_region] = bounds_u[0].ravel()
        up[self.row_input : self.row_region] = bounds_u[1].ravel()
        lo[self.row_region :] = -np.inf
        up[self.row_region : self.row_terminal] = region_b.ravel()
        rows = np.zeros((0, 2)) if terminal_rows is None else np.asarray(terminal_rows, dtype=float).reshape(-1, 2)
        if len(rows) > TERMINAL_ROWS:
            raise ValueError(f"at most {TERMINAL_ROWS} terminal rows, got {len(rows)}")
        used = len(rows)  # the unused rows stay inactive: 0 s_N + ... <= inf
        v[self.slot_tv[:used]], v[self.slot_tv[used:]] = rows[:, 0], 0.0
        up[self.row_terminal : self.row_terminal + used] = rows[:, 1]
        up[self.row_terminal + used : self.row_terminal + TERMINAL_ROWS] = np.inf
        if (lo > up).any() or (up == -np.inf).any() or (lo == np.inf).any():  # an empty set: infeasible, no solve
            nan = np.full(self.n_z, np.nan)
            return QPResult(nan[: self.n_x].reshape(n, NX), nan[self.n_x :].reshape(n, NU), "empty bounds", False, 0)
        q = self._q  # zero on the inputs
        q[: self.n_x] = -self.p_diag[: self.n_x] * x_ref.ravel()
        start = None
        if guess is not None:
            start = self._start
            start[: self.n_x], start[self.n_x :] = guess[0].ravel(), guess[1].ravel()
        x, status, status_name, iterations = self._solve(q, lo, up, v[self._order], start)
        solved = status in _SOLVED and x is not None and bool(np.isfinite(x).all())
        z = x if solved and x is not None else np.full(self.n_z, np.nan)
        return QPResult(z[: self.n_x].reshape(n, NX), z[self.n_x :].reshape(n, NU), status_name, solved, iterations)

    def _solve(self, q, lo, up, a_values, start) -> tuple[np.ndarray | None, int, str, int]:
        """OSQP on the updated numbers: (solution, status code, status, iterations). A failed
        solve is a status, never an exception."""
        native = self._native
        if native is None or plain_form:
            self.solver.update(q=q, l=lo, u=up, Ax=a_values)
            if start is not None:
                self.solver.warm_start(x=start)
            res = self.solver.solve(raise_error=False)
            return res.x, int(res.info.status_val), str(res.info.status), int(res.info.iter)
        # what OSQP.update, warm_start and solve do, without their bookkeeping
        native.update_data_vec(q=q, l=np.maximum(lo, -self._infinity), u=np.minimum(up, self._infinity))
        native.update_data_mat(P_x=None, P_i=None, A_x=a_values, A_i=None)
        if start is not None:
            native.warm_start(start, None)
        native.solve()
        info = native.info
        return native.solution.x, int(info.status_val), str(info.status), int(info.iter)


plain_form = False
"""Write every value and solve through OSQP's public wrapper instead (the tests' reference)."""
