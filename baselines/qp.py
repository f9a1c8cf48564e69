"""Dense convex QPs of fixed structure for the MPC baselines: DAQP or OSQP, warm-started.

``minimize 1/2 x^T H x + f^T x  subject to  lower <= (x, G x) <= upper``: the Hessian ``H``
(positive definite) and the constraint matrix ``G`` are fixed when the solver is built; each
solve gives new ``f`` and bounds (the MPC's state, target and disturbance estimate). The first
``n`` bounds are simple bounds on ``x``, the others bound the rows of ``G``.

Each solve first tries the unconstrained minimizer ``-H^-1 f`` (one cached Cholesky solve):
when it satisfies every bound it *is* the solution (the KKT conditions hold with all
multipliers zero) and no solver runs. Otherwise the backend solves the QP, warm-started from
the previous solve (DAQP keeps its active set in its workspace; OSQP keeps its iterates and
factorization and only gets the new vectors). ``solve`` returns ``(x, ok)``; ``ok`` is False
when the backend reports anything but success or the result is not finite (the caller falls
back, nothing raises).

Why DAQP by default: on the MPC problems of this package (20 box-bounded variables for the
BAUV; 31 variables and 60 soft-constraint rows for the dive plane; with an actuator rate limit
also N - 1 rate rows) the dual active-set method solves to machine precision in a few
iterations: about 100-130 us (BAUV) and 120-150 us (dive plane) per constrained decision,
against 0.5-2 ms and several ms for OSQP at the tolerance (1e-9, polished) that meets the 1e-6
agreement with a second solver (benchmarks/bench_mpc.py prints both). OSQP stays available
(``solver="osqp"``); on some dive-plane instances with rate rows it stops at its iteration
limit (a failed solve, the caller's fallback).
"""

from __future__ import annotations

import importlib
from typing import Any

import numpy as np
import scipy.linalg

__all__ = ["SOLVERS", "DenseQP", "missing_solver_message"]

#: Backends by name; the first is the default.
SOLVERS = ("daqp", "osqp")
_FEASIBILITY_TOLERANCE = 1e-10


def missing_solver_message(name: str) -> str:
    return f"the QP solver {name!r} is not installed: pip install 'auv-envs[mpc]' (or pip install {name})"


def _import(name: str) -> Any:
    try:
        return importlib.import_module(name)
    except ImportError:
        raise ImportError(missing_solver_message(name)) from None


class DenseQP:
    """A QP with fixed ``H (n, n)`` and ``G (m, n)``; :meth:`solve` for new ``f``, ``lower``, ``upper``."""

    def __init__(self, H: np.ndarray, G: np.ndarray | None = None, solver: str = "daqp") -> None:
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {SOLVERS}, got {solver!r}")
        self.H = 0.5 * (np.asarray(H, dtype=float) + np.asarray(H, dtype=float).T)
        self.n = self.H.shape[0]
        self.G = np.zeros((0, self.n)) if G is None else np.asarray(G, dtype=float).reshape(-1, self.n)
        self.m = self.G.shape[0]
        self.solver = solver
        self._cholesky = scipy.linalg.cho_factor(self.H)
        self._module = _import(solver)
        self._model: Any = None  # built at the first constrained solve
        #: Solves that needed the backend (the unconstrained minimizer was infeasible).
        self.backend_solves = 0

    def __getstate__(self) -> dict[str, Any]:
        # The backend module and its workspace cannot be pickled: a copy (pickle, deepcopy, a worker
        # process) re-imports the module and builds its workspace at its next constrained solve.
        # The solution is the same QP's optimum; only the warm start (the iterations) differs.
        state = self.__dict__.copy()
        state["_module"] = None
        state["_model"] = None
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._module = _import(self.solver)

    def _setup(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        if self.solver == "daqp":
            model = self._module.Model()
            model.setup(self.H, f, self.G, upper, lower, np.zeros(self.n + self.m, dtype=np.int32))
        else:
            sparse = importlib.import_module("scipy.sparse")
            model = self._module.OSQP()
            A = sparse.csc_matrix(np.vstack([np.eye(self.n), self.G]))
            model.setup(
                sparse.csc_matrix(np.triu(self.H)),
                f,
                A,
                lower,
                upper,
                verbose=False,
                warm_starting=True,
                polishing=True,
                eps_abs=1e-9,
                eps_rel=1e-9,
                max_iter=20000,
            )
        self._model = model

    def solve(self, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, bool]:
        """``(x, ok)`` for the cost vector ``f (n,)`` and bounds ``(n + m,)`` (``+-inf`` allowed)."""
        x = -scipy.linalg.cho_solve(self._cholesky, f)
        values = np.concatenate([x, self.G @ x]) if self.m else x
        if np.all(values >= lower - _FEASIBILITY_TOLERANCE) and np.all(values <= upper + _FEASIBILITY_TOLERANCE):
            return x, bool(np.isfinite(x).all())
        self.backend_solves += 1
        finite_lower = np.maximum(lower, -1e30)  # the backends take large finite numbers for no bound
        finite_upper = np.minimum(upper, 1e30)
        try:
            if self._model is None:
                self._setup(f, finite_lower, finite_upper)
            elif self.solver == "daqp":
                self._model.update(f=f, bupper=finite_upper, blower=finite_lower)
            else:
                self._model.update(q=f, l=finite_lower, u=finite_upper)
            if self.solver == "daqp":
                x, _fval, flag, _info = self._model.solve()
                ok = flag >= 1
            else:
                result = self._model.solve(raise_error=False)
                x, ok = result.x, result.info.status == "solved"
        except Exception:  # a backend error is a failed solve (the caller falls back)
            self._model = None
            return np.zeros(self.n), False
        x = np.asarray(x, dtype=float).copy()
        return x, bool(ok and np.isfinite(x).all())
