"""State and plant advance of ``BAUVYaw-v0`` rows: the exact sampled-data step and the position integral.

Part of the task kernel (:mod:`auv_envs.tasks.bauv_yaw`). The step is defined once, as data
built in :class:`_Stepper`: the fused map ``P`` (the true plant's exact maps (4.6) from
``(v, r, psi, beta, 1)`` to the sway speed and heading at the N position nodes ``kT + jT/N``
and to the next yaw rate; the last node is ``x[k+1]``) and the weights ``M`` of the position
quadrature (2.7) (the trapezoidal rule on those exact nodes; N = 5 per fin cycle integrates the
fin harmonics exactly). The position is an accumulator ``A`` (``h e_0 / 2`` at a reset, then
``+= h (e_1 + ... + e_N)``, position ``A - h e_N / 2``), so each step evaluates the integrand
``e = (U cos psi - v sin psi, U sin psi + v cos psi)`` only at its own N nodes: ``M`` maps
``(cos psi, sin psi, v cos psi, v sin psi)`` at the nodes to ``(h sum e, -h e_N / 2)``.

Two evaluations of that data: :class:`BAUVYawRows` for ``n`` rows (one matrix product per step
on the state matrix, the cosines from ``tan(psi/2)``, :mod:`auv_envs.trig`) and
:class:`BAUVYawRow` for one row on Python floats (a NumPy call costs about a microsecond, the
whole single-env step a few). The one row sums each map's products in the order of its inputs,
the arithmetic of the written-out map ``Ad x + Bd beta + du``, so the thesis cases reproduce
bit for bit; batched products may sum in another order: rows agree to round-off.
"""

from __future__ import annotations

import math
import operator
from typing import Any

import numpy as np

from auv_envs.models.bauv import PLANT_FACTOR_NAMES
from auv_envs.models.waves import wave_harmonics
from auv_envs.tasks.bauv_yaw import (
    BETA,
    CMD,
    ERR,
    INPUT_ROWS,
    MAP_INPUTS,
    OBSERVATION_ROWS,
    ONE,
    PSI,
    REF,
    BAUVYawTask,
    PlantMaps,
    V,
    clip_observation,
    model_plant_maps,
)
from auv_envs.trig import cos_sin_from_half_angle

__all__ = ["WAVE_TABLE_ENTRIES", "BAUVYawRow", "BAUVYawRows", "DrawnPlants", "position_rate"]

#: Most entries (2K x n_steps) of the table of a wave sum's oscillator states per step (beyond
#: it, e.g. very long episodes, the sines and cosines are evaluated at every step).
WAVE_TABLE_ENTRIES = 2**19
#: The one-row step reads a wave sum's terms (its plant's W times the table) this many steps at a time.
WAVE_CHUNK = 256


def position_rate(U: float, cos: Any, sin: Any, v_cos: Any, v_sin: Any) -> tuple[Any, Any]:
    """``(dX/dt, dY/dt) = (U cos psi - v sin psi, U sin psi + v cos psi)`` (2.7), floats or arrays."""
    return U * cos - v_sin, U * sin + v_cos


class _Stepper:
    """The maps' layout and the quadrature weights shared by both evaluations."""

    def __init__(self, task: BAUVYawTask, track_position: bool, half_headings: bool) -> None:
        self.task = task
        self.track_position = track_position
        fixed = model_plant_maps(task.fixed_true_model)
        N = fixed.columns.shape[0]
        # Rows of Y = P z, as (node, state) of the maps' columns: the sway speeds at the N nodes, the
        # next yaw rate and heading (so Y[N-1:N+2] is the next (v, r, psi)), then the node headings
        # (halved for tan(psi/2) in the batched evaluation); without the position only the next
        # (v, r, psi): the N = 1 layout.
        if track_position:
            self._nodes = np.r_[0:N, N - 1, N - 1, 0:N]
            self._states = np.r_[np.zeros(N, dtype=int), 1, 2, np.full(N, 2)]
            self._scale = np.r_[np.ones(N + 2), np.full(N, 0.5 if half_headings else 1.0)][:, None, None]
        else:
            self._nodes, self._states, self._scale = np.full(3, N - 1), np.arange(3), np.ones((3, 1, 1))
            N = 1
        self.n_nodes = N
        self.U = task.nominal_model.params.U
        #: Angular frequencies [rad/s] of the wave's harmonics (empty: no wave); each adds one
        #: (sin, cos) pair per step, on W's columns (2j, 2j + 1).
        self.wave_omegas = tuple(2.0 * math.pi * c.frequency for c in wave_harmonics(task.wave))
        self._omega_column = np.array(self.wave_omegas)[:, None]
        #: A sum of harmonics: their (sin, cos) pairs at every step k of an episode, (2K, n_steps),
        #: read by k instead of 2K sines per row and step (None: one harmonic, or the table is too long).
        self.wave_table: np.ndarray | None = None
        if len(self.wave_omegas) > 1 and 2 * len(self.wave_omegas) * task.n_steps <= WAVE_TABLE_ENTRIES:
            self.wave_table = self.wave_oscillators(np.arange(task.n_steps))
        h, U = task.T / N, self.U
        self.node_weight = h
        self.half_step_start = (0.5 * h * U, 0.0)  # h e_0 / 2 at psi = v = 0
        # The integrand's coefficients on (cos, sin, v cos, v sin), then M: h per node into A, -h/2
        # on the last node for the position (the trapezoid's half weight at the step's end).
        K = np.array([position_rate(U, *unit) for unit in np.eye(4)]).T  # (2, 4)
        M = np.zeros((4, 4 * N))
        for b in range(4):
            M[:2, b * N : (b + 1) * N] = (h * K[:, b])[:, None]
            M[2:, (b + 1) * N - 1] = -0.5 * h * K[:, b]
        self.weights = M
        self.fixed = fixed

    def wave_oscillators(self, k: np.ndarray) -> np.ndarray:
        """(2K, len(k)): ``(sin w_j kT, cos w_j kT)`` of the K harmonics (rows 2j, 2j + 1) at steps ``k``."""
        wt = self._omega_column * (k * self.task.T)
        out = np.empty((2 * len(wt), len(k)))
        np.sin(wt, out=out[0::2])
        np.cos(wt, out=out[1::2])
        return out

    def layout(self, maps: PlantMaps, inputs: list[int]) -> tuple[np.ndarray, np.ndarray]:
        """``(P, W)`` of ``maps`` in the row order of the step, plant-last: (rows, len(inputs), m) on
        the map columns ``inputs`` (positions in :data:`MAP_INPUTS`) and (rows, 2K, m) on the wave
        harmonics' (sin, cos)."""
        n_rows, (_, _, n_columns, m) = len(self._nodes), maps.columns.shape
        flat = maps.columns.reshape(-1, m)  # rows (node, state, column)
        start = ((self._nodes * 3 + self._states) * n_columns)[:, None]
        P = flat.take((start + inputs).ravel(), axis=0).reshape(n_rows, len(inputs), m)
        W = flat.take((start + np.arange(len(MAP_INPUTS), n_columns)).ravel(), axis=0).reshape(n_rows, -1, m)
        P *= self._scale
        W *= self._scale
        return P, W


_ONES = np.ones((len(PLANT_FACTOR_NAMES), 1))  # the factors of a plant not drawn from factors

#: Positions in MAP_INPUTS (the maps' columns) of the state-matrix rows the batched product reads.
BATCH_INPUTS = [MAP_INPUTS.index(k) for k in range(INPUT_ROWS.start, INPUT_ROWS.stop)]
#: The one-row step reads the maps in their own order (the written-out map Ad x + Bd beta + du).
ROW_INPUTS = list(range(len(MAP_INPUTS)))


class BAUVYawRows(_Stepper):
    """State of ``n`` rows: the state matrix ``z``, the rows' true-plant maps, the position.

    ``z`` (8, n) holds per row ``(psi - y_m, v, r, psi, r_k, y_m_k, beta, 1)``; the observation
    is the cast of a slice of it. One step is one product ``Y = P z`` (per-row plants: one
    ``einsum``), then the position as one ``(4, 4N) x (4N, n)`` product.
    """

    def __init__(self, task: BAUVYawTask, n: int, *, track_position: bool = True, per_row_plants: bool = False):
        super().__init__(task, track_position, half_headings=True)
        self.n, self.per_row_plants = n, per_row_plants
        P, W = self.layout(self.fixed, BATCH_INPUTS)  # the product reads only the rows z[INPUT_ROWS]
        # info's (bias_deg, force, moment) = slope * beta + offset, (3, n) (a broadcast (3, 1) costs more).
        #: (n, 12): the rows' plant factors (ones for a plant not drawn from factors); None without per-row plants.
        self.factors: np.ndarray | None = None
        #: Entries of one row's plant record (its store column; 0 without per-row plants).
        self.record_size = 0
        if per_row_plants:  # P, the loads and the factors of a row in one column of one store: one copy per reset
            size = P.shape[0] * P.shape[1]
            column = np.concatenate((P.reshape(size, 1), self.fixed.load_slope, self.fixed.load_offset, _ONES))
            self._store = np.repeat(column, n, axis=1)
            self.record_size = len(column)
            self.P = self._store[:size].reshape(P.shape[:2] + (n,))
            self.load_slope, self.load_offset = self._store[size : size + 3], self._store[size + 3 : size + 6]
            self.factors = self._store[size + 6 :].T
            self.W = np.repeat(W, n, axis=2)
        else:
            self.P, self.W = P[:, :, 0], W[:, :, 0]
            self.load_slope = np.repeat(self.fixed.load_slope, n, axis=1)
            self.load_offset = np.repeat(self.fixed.load_offset, n, axis=1)
        N = self.n_nodes
        self._Y = np.empty((P.shape[0], n))  # the step's product (reused: it stays in cache)
        self._G = np.zeros((4 * N, n))
        self._A0 = np.array(self.half_step_start)[:, None]
        self.A = np.repeat(self._A0, n, axis=1)
        self.XY = np.zeros((2, n))
        self._XY_handed_out = False  # whether views of XY left through position() (then start copies it)
        self.z = np.zeros((REF + 1, n))
        self.z[ONE] = 1.0
        self._start_column = self.z[:CMD, :1].copy()
        self.observation_rows = OBSERVATION_ROWS[task.observation_mode]

    def plant_columns(self, maps: PlantMaps) -> tuple[np.ndarray, np.ndarray | None]:
        """The store's columns of the plants ``maps`` (m plants): ``(P, loads, factors)`` stacked
        (rows of the store, m), and the wave terms ``W`` (rows, 2K, m) (None without a wave)."""
        P, W = self.layout(maps, BATCH_INPUTS)
        m = P.shape[-1]
        factors = np.broadcast_to(_ONES, (len(_ONES), m)) if maps.factors is None else maps.factors.T
        stacked = np.concatenate((P.reshape(-1, m), maps.load_slope, maps.load_offset, factors))
        return stacked, (W if self.wave_omegas else None)  # without a wave W is zeros and never read

    def set_plants(self, rows: np.ndarray, maps: PlantMaps) -> None:
        """Rows ``rows`` step the plants ``maps`` (m = len(rows)) from now on (needs ``per_row_plants``)."""
        stacked, W = self.plant_columns(maps)
        self._store[:, rows] = stacked
        if W is not None:
            self.W[:, :, rows] = W

    def install_plants(self, rows: np.ndarray, ahead: DrawnPlants) -> None:
        """Rows ``rows`` step the plants drawn ahead for them in ``ahead`` from now on."""
        self._store[:, rows] = ahead.records[rows].T
        if ahead.W is not None:
            self.W[:, :, rows] = ahead.W[rows].transpose(1, 2, 0)

    def start(self, rows: np.ndarray, r0: np.ndarray) -> None:
        """New episodes in ``rows``: x(0) = 0, position 0, y_m(0) = 0, command sample ``r0`` = r(0)."""
        z = self.z
        z[:CMD, rows] = self._start_column  # error, beta, v, r, psi = 0; the constant row 1
        z[CMD, rows] = r0
        z[REF, rows] = 0.0
        if self.track_position:
            self.A[:, rows] = self._A0
            if self._XY_handed_out:  # arrays handed out in info stay unchanged
                self.XY, self._XY_handed_out = self.XY.copy(), False
            self.XY[:, rows] = 0.0

    def advance(self, beta: np.ndarray, k: np.ndarray) -> None:
        """One decision interval with bias ``beta`` [rad] from step ``k``: the next state, the
        position, and the reference model ``y_m[k+1] = r[k]`` (W_m = 1/z, (4.8)); the error row
        becomes ``psi[k+1] - y_m[k+1]``. The caller then writes ``r[k+1]`` into ``z[CMD]``."""
        z, Y, N = self.z, self._Y, self.n_nodes
        z[BETA] = beta
        if self.per_row_plants:
            np.einsum("rkn,kn->rn", self.P, z[INPUT_ROWS], out=Y)
        else:
            np.matmul(self.P, z[INPUT_ROWS], out=Y)
        if len(self.wave_omegas) == 1:
            wt = self.wave_omegas[0] * (k * self.task.T)
            s, c = np.sin(wt), np.cos(wt)
            W = self.W
            Y += (W[:, 0] * s + W[:, 1] * c) if self.per_row_plants else (W[:, 0:1] * s + W[:, 1:2] * c)
        elif self.wave_omegas:  # a sum of harmonics: the (sin, cos) pairs (2K, n), one product
            sc = self.wave_oscillators(k) if self.wave_table is None else self.wave_table.take(k, axis=1)
            Y += np.einsum("rjn,jn->rn", self.W, sc) if self.per_row_plants else self.W @ sc
        if self.track_position:
            G = self._G  # cos psi, sin psi at the nodes from the rows of psi/2
            cos_sin_from_half_angle(Y[N + 2 :], G[:N], G[N : 2 * N])
            np.multiply(G[: 2 * N].reshape(2, N, -1), Y[:N], out=G[2 * N :].reshape(2, N, -1))  # v cos, v sin
            dA = self.weights @ G
            self.A += dA[:2]
            self.XY, self._XY_handed_out = self.A + dA[2:], False
        z[V : PSI + 1] = Y[N - 1 : N + 2]
        z[REF] = z[CMD]
        np.subtract(z[PSI], z[REF], out=z[ERR])

    def position(self) -> tuple[np.ndarray, np.ndarray]:
        """``(X, Y)`` [m] of every row: views of the current position, kept unchanged by later steps
        and resets (which write a new array once they have been handed out)."""
        self._XY_handed_out = True
        return self.XY[0], self.XY[1]

    def observation(self, check_finite: bool = True) -> np.ndarray:
        """``(n, n_obs)`` float32: the cast of z's observation rows, transposed (column-major)."""
        obs = self.z[self.observation_rows].T.astype(np.float32)
        if check_finite:  # a row terminated in this step: it may be outside the bounds
            obs = clip_observation(obs, self.task.observation_space.high)
        return obs

    def loads(self, beta: np.ndarray) -> np.ndarray:
        """(3, n): ``(bias_deg, force, moment)`` of ``info`` for the biases ``beta``."""
        out = self.load_slope * beta
        out += self.load_offset
        return out


class DrawnPlants:
    """The plants drawn ahead for the next episodes of the rows of a :class:`BAUVYawRows`: one
    row-major record per row, its store column (and wave terms), so that a reset reads each of its
    rows' records as one contiguous block (the live store is plant-last for the step's product;
    copying column to column there costs about twice as much)."""

    def __init__(self, rows: BAUVYawRows) -> None:
        self._rows = rows
        self.records = np.empty((rows.n, rows.record_size))
        self.W = np.empty((rows.n,) + rows.W.shape[:2]) if rows.wave_omegas else None

    def set_plants(self, rows: np.ndarray, maps: PlantMaps) -> None:
        """The next episodes of ``rows`` step the plants ``maps`` (m = len(rows))."""
        stacked, W = self._rows.plant_columns(maps)
        self.records[rows] = stacked.T
        if W is not None:
            self.W[rows] = W.transpose(2, 0, 1)


class BAUVYawRow(_Stepper):
    """One row on Python floats: :class:`BAUVYawRows`'s step for ``n = 1`` from the same maps.

    ``state`` is ``[psi - y_m, v, r, psi, r_k, y_m_k]`` (:attr:`STATE`).
    """

    STATE = ("error", "v", "r", "psi", "psi_cmd", "psi_ref")

    def __init__(self, task: BAUVYawTask, *, track_position: bool = True) -> None:
        super().__init__(task, track_position, half_headings=False)
        self._first = len(self.STATE) - len(task.observation_fields)  # the observation is the state's tail
        self._wave_chunk: list[list[float]] = []  # the plant's wave terms at steps _wave_start + j
        self._wave_start = 0
        self.set_plant(self.fixed)
        self.start(0.0)

    def set_plant(self, maps: PlantMaps) -> None:
        """Step the plant ``maps`` (m = 1) from now on."""
        P, W = self.layout(maps, ROW_INPUTS)
        self._maps = [tuple(row) for row in P[:, :, 0].tolist()]  # (v, r, psi, beta, 1) coefficients
        self._wave = [tuple(row) for row in W[:, :, 0].tolist()]
        self._wave_W, self._wave_chunk = W[:, :, 0], []
        self._loads = list(zip(maps.load_slope[:, 0].tolist(), maps.load_offset[:, 0].tolist(), strict=True))

    def start(self, r0: float) -> None:
        """A new episode: x(0) = 0, position 0, y_m(0) = 0, command sample ``r0`` = r(0)."""
        self.state = [0.0, 0.0, 0.0, 0.0, r0, 0.0]
        self.A = list(self.half_step_start)
        self.XY = (0.0, 0.0)

    def advance(self, beta: float, k: int) -> None:
        """:meth:`BAUVYawRows.advance` for the one row."""
        state, N = self.state, self.n_nodes
        _, v, r, psi, command, _ = state
        Y = [cv * v + cr * r + cp * psi + cb * beta + c1 for cv, cr, cp, cb, c1 in self._maps]
        if len(self.wave_omegas) == 1:
            wt = self.wave_omegas[0] * (k * self.task.T)
            s, c = math.sin(wt), math.cos(wt)
            Y = [y + (w0 * s + w1 * c) for y, (w0, w1) in zip(Y, self._wave, strict=True)]
        elif self.wave_omegas:  # a sum of harmonics: one (sin, cos) pair each
            if self.wave_table is not None:  # W times the table, WAVE_CHUNK steps at a time
                j = k - self._wave_start
                if not 0 <= j < len(self._wave_chunk):
                    self._wave_start, j = k, 0
                    self._wave_chunk = (self._wave_W @ self.wave_table[:, k : k + WAVE_CHUNK]).T.tolist()
                Y = [y + w for y, w in zip(Y, self._wave_chunk[j], strict=True)]
            else:
                t, sc = k * self.task.T, []
                for omega in self.wave_omegas:
                    sc += (math.sin(omega * t), math.cos(omega * t))
                Y = [y + sum(map(operator.mul, w, sc)) for y, w in zip(Y, self._wave, strict=True)]
        if self.track_position:
            U, cos, sin = self.U, math.cos, math.sin
            x_rate = y_rate = 0.0
            for p, u in zip(Y[N + 2 :], Y[:N], strict=True):
                c, s = cos(p), sin(p)
                dx, dy = position_rate(U, c, s, u * c, u * s)
                x_rate += dx
                y_rate += dy
            h, A = self.node_weight, self.A
            A[0] += h * x_rate
            A[1] += h * y_rate
            self.XY = (A[0] - 0.5 * h * dx, A[1] - 0.5 * h * dy)
        v, r, psi = Y[N - 1 : N + 2]
        state[:] = (psi - command, v, r, psi, command, command)  # y_m[k+1] = r[k]; r[k+1] follows

    def observation(self, terminated: bool = False) -> np.ndarray:
        """``(n_obs,)`` float32 from the state (at a termination inside the bounds, :func:`clip_observation`)."""
        obs = np.array(self.state[self._first :], dtype=np.float32)
        return clip_observation(obs, self.task.observation_space.high) if terminated else obs

    def loads(self, beta: float) -> list[float]:
        """``(bias_deg, force, moment)`` of ``info`` for the bias ``beta``."""
        return [s * beta + o for s, o in self._loads]
