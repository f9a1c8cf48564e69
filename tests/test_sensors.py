"""The sensor stage on its own: float and row paths agree, the delay line shifts, the noise stream."""

from __future__ import annotations

import numpy as np
import pytest

from auv_envs.settings import SettingError
from auv_envs.tasks.sensors import (
    BLOCK,
    FIRST_BLOCK,
    MAX_ABS_NORMAL,
    FloatSensor,
    RowSensor,
    check_field_map,
    episode_keys,
    sensor_spec,
    standard_normal_pairs,
)

FIELDS = ("a", "b", "c")
BOUNDS = dict.fromkeys(FIELDS, 1.0)


def spec(noise=None, bias=None, delay=0):
    return sensor_spec(
        FIELDS, check_field_map("noise", noise, FIELDS, BOUNDS), check_field_map("bias", bias, FIELDS, BOUNDS), delay
    )


def signals(n_steps: int, n_rows: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).normal(size=(n_steps + 1, len(FIELDS), n_rows))


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_rows_equal_float_rows_bit_for_bit(delay: int) -> None:
    s = spec({"a": 0.1, "c": 0.3}, {"b": 0.5}, delay)
    n, steps = 3, BLOCK + 40  # past one noise block
    values = signals(steps, n)
    u = np.random.default_rng(1).random((n, s.draws))
    rows = RowSensor(s, n)
    rows.prepare(np.arange(n), u)
    rows.start(np.arange(n), values[0])
    singles = [FloatSensor(s) for _ in range(n)]
    first = [f.start(u[i], tuple(values[0, :, i].tolist())) for i, f in enumerate(singles)]
    assert np.array_equal(rows.observed(), np.array(first).T)
    for k in range(1, steps + 1):
        rows.record(values[k], np.full(n, k))
        got = [f.measure(tuple(values[k, :, i].tolist()), k) for i, f in enumerate(singles)]
        assert np.array_equal(rows.observed(), np.array(got).T), k


def test_delay_is_a_shift_and_repeats_the_first_measurement() -> None:
    d = 3
    values = signals(50, 1)[:, :, 0]
    plain, delayed = FloatSensor(spec({"a": 0.2}, delay=0)), FloatSensor(spec({"a": 0.2}, delay=d))
    u = np.array([0.25])
    out0 = [plain.start(u, tuple(values[0]))] + [plain.measure(tuple(values[k]), k) for k in range(1, 51)]
    outd = [delayed.start(u, tuple(values[0]))] + [delayed.measure(tuple(values[k]), k) for k in range(1, 51)]
    for k in range(51):
        assert outd[k] == out0[max(k - d, 0)]


def test_bias_is_constant_in_an_episode_and_within_its_bound() -> None:
    s = spec(bias={"a": 0.4, "c": 0.1})
    f = FloatSensor(s)
    u = np.array([0.9, 0.05])
    m0 = f.start(u, (0.0, 0.0, 0.0))
    assert m0 == pytest.approx((-0.4 + 0.8 * 0.9, 0.0, -0.1 + 0.2 * 0.05), abs=1e-15)
    for k in range(1, 20):
        m = f.measure((1.0, 2.0, 3.0), k)
        assert m == (1.0 + m0[0], 2.0, 3.0 + m0[2])


def test_off_means_no_draws() -> None:
    s = spec()
    assert not s.active and s.draws == 0
    assert spec(delay=2).draws == 0 and spec(delay=2).active
    assert spec({"a": 0.1}, {"a": 0.1, "b": 0.2}).draws == 3


@pytest.mark.parametrize(
    ("noise", "delay", "match"),
    [
        ({"x": 0.1}, 0, "unknown field"),
        ({"a": -0.1}, 0, r"noise\['a'\]"),
        ({"a": float("nan")}, 0, r"noise\['a'\]"),
        ({"a": 2.0}, 0, r"noise\['a'\]"),
        ([0.1], 0, "must be a dict"),
        (None, -1, "measurement_delay"),
        (None, 1.5, "measurement_delay"),
        (None, True, "measurement_delay"),
    ],
)
def test_bad_settings_name_the_field(noise, delay, match) -> None:
    with pytest.raises(SettingError, match=match):
        spec(noise, delay=delay)


def test_counter_based_normals_are_standard_normal() -> None:
    """Kolmogorov-Smirnov against N(0, 1) of the cos and the sin parts and of both, their
    correlation, the lag-1 correlation along the counter and across episodes, each at a
    false-alarm rate of 1e-4 (a fixed seed: deterministic)."""
    from scipy import stats

    keys = episode_keys(np.random.default_rng(5).random(64))
    pairs = standard_normal_pairs(keys[None, :], np.arange(1000, dtype=np.uint64)[:, None])  # (2, counter, episode)
    assert pairs.dtype == np.float32 and pairs.shape == (2, 1000, 64)
    z = np.moveaxis(pairs, 0, -1).astype(float)  # (counter, episode, cos/sin)
    for part in (z[..., 0], z[..., 1], z):
        assert stats.kstest(part.ravel(), "norm").pvalue > 1e-4
    bound = stats.norm.ppf(1 - 0.5e-4)
    assert abs(np.corrcoef(z[..., 0].ravel(), z[..., 1].ravel())[0, 1]) < bound / np.sqrt(z[..., 0].size)
    seq = z.transpose(1, 0, 2).reshape(64, 2000).T  # (normal number, episode): cos, sin, cos, ...
    rho = np.corrcoef(seq[:-1].ravel(), seq[1:].ravel())[0, 1]
    assert abs(rho) < bound / np.sqrt(seq[1:].size)
    across = np.corrcoef(seq[:, :-1].ravel(), seq[:, 1:].ravel())[0, 1]  # neighbouring episodes
    assert abs(across) < bound / np.sqrt(seq[:, 1:].size)
    # one episode's numbers alone are the same numbers (a pure function of key and counter)
    assert np.array_equal(standard_normal_pairs(keys[3], np.arange(10, dtype=np.uint64)), pairs[:, :10, 3])


def test_every_normal_is_within_max_abs_normal() -> None:
    """All 2^23 radii (every mantissa of 2 - A) and all 2^23 angles, as the generator computes them:
    the largest radius is MAX_ABS_NORMAL (at 2 - A = 2^-23), |cos|, |sin| <= 1, and no radius is
    NaN (2 - A > 0)."""
    unit = (np.arange(2**23, dtype=np.uint32) | np.uint32(0x3F800000)).view(np.float32)  # [1, 2)
    rho = np.sqrt(np.float32(-2.0) * np.log(np.float32(2.0) - unit))
    assert np.isfinite(rho).all() and float(rho.max()) == MAX_ABS_NORMAL == float(rho[-1])
    assert MAX_ABS_NORMAL == pytest.approx(np.sqrt(46 * np.log(2.0)), rel=1e-6)
    theta = unit * np.float32(2.0 * np.pi)
    assert np.abs(np.cos(theta)).max() <= 1.0 and np.abs(np.sin(theta)).max() <= 1.0
    s = spec({"a": 0.3}, {"a": 0.2})
    assert s.max_error()[0] >= 0.2 + np.float32(0.3) * MAX_ABS_NORMAL and s.max_error()[1:] == (0.0, 0.0)


def test_pairs_fill_the_noisy_fields_in_order() -> None:
    """Step k, noisy field j: the cos (j even) or sin (j odd) part of hash k P + j // 2, scaled
    by float32(std), added to value + bias (three noisy fields: P = 2, one sine unused)."""
    s = spec({"a": 0.1, "b": 0.2, "c": 0.3}, {"b": 0.5})
    u = np.array([0.3, 0.7])
    f = FloatSensor(s)
    values = signals(40, 1)[:, :, 0]
    got = [f.start(u, tuple(values[0]))] + [f.measure(tuple(values[k]), k) for k in range(1, 41)]
    key = episode_keys(u[-1:])
    pairs = np.moveaxis(standard_normal_pairs(key, np.arange(2 * 41, dtype=np.uint64)), 0, -1).reshape(41, 4)
    std = np.float32([0.1, 0.2, 0.3])
    bias = np.array([0.0, -0.5 + 1.0 * 0.3, 0.0])
    want = (values + bias) + (pairs[:, :3] * std).astype(float)
    assert np.array_equal(np.array(got), want)


def test_rows_started_at_different_steps_equal_float_rows() -> None:
    """Rows whose episodes start at different steps (and across the single env's first noise
    block), drawn ahead before they start, as the vector env does: each equals a FloatSensor."""
    s = spec({"a": 0.1, "b": 0.2, "c": 0.3}, {"a": 0.2}, 1)
    n, steps = 4, 2 * FIRST_BLOCK + 9
    lengths = [3, 8, 9, FIRST_BLOCK + 1]  # row i restarts every lengths[i] steps
    values = signals(steps, n, seed=2)
    rng = np.random.default_rng(3)
    rows, singles = RowSensor(s, n), [FloatSensor(s) for _ in range(n)]
    u = rng.random((n, s.draws))
    rows.prepare(np.arange(n), u)
    rows.start(np.arange(n), values[0])
    want = [f.start(u[i], tuple(values[0, :, i].tolist())) for i, f in enumerate(singles)]
    assert np.array_equal(rows.observed(), np.array(want).T)
    k = np.zeros(n, dtype=np.int64)
    for t in range(1, steps + 1):
        k += 1
        rows.record(values[t], k)
        ending = np.flatnonzero(k == np.array(lengths))
        got = [f.measure(tuple(values[t, :, i].tolist()), int(k[i])) for i, f in enumerate(singles)]
        if len(ending):  # the next episodes: drawn ahead, then started (values of this step)
            u_next = rng.random((len(ending), s.draws))
            rows.prepare(ending, u_next)
            rows.start(ending, values[t])
            for j, i in enumerate(ending.tolist()):
                got[i] = singles[i].start(u_next[j], tuple(values[t, :, i].tolist()))
            k[ending] = 0
        assert np.array_equal(rows.observed(), np.array(got).T), t
