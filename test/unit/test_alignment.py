"""Alignment of readings with the reference thermocouples (core/alignment.py)."""

from __future__ import annotations

import numpy as np
import pytest
from calibration_bags import (
    START_NS,
)
from numpy.testing import assert_allclose, assert_array_equal

from ted_array_driver.core.alignment import (
    ReadingsSeries,
    ReferenceSeries,
    align,
    interpolate_reference,
)
from ted_array_driver.core.errors import CalibrationError
from ted_array_driver.core.geometry import ArrayShape


def linear_series(count: int, offset_ns: int = 0, drop: tuple[int, ...] = (),
                  shape: tuple[int, int] = (1, 2)) -> tuple[ReadingsSeries, ReferenceSeries]:
    """Readings every 20 ms from cycle 0; a reference T = 20 + slope * t at +offset_ns."""
    period = 20_000_000
    stamp = START_NS + np.arange(count, dtype=np.int64) * period
    slope = np.arange(1, shape[0] * shape[1] + 1, dtype=np.float64).reshape(shape)
    ones = np.ones((count, *shape))
    readings = ReadingsSeries(
        stamp_ns=stamp, cycle=np.arange(count, dtype=np.int64), rate_hz=50.0,
        shape=ArrayShape(*shape), heat_exchanger_c=np.full(count, 22.0), seebeck_v=0.1 * ones,
        current_a=2.0 * ones, duty=0.5 * ones, joule_a2=2.0 * ones,
        valid=np.ones((count, *shape), dtype=bool))
    keep = np.setdiff1d(np.arange(count), drop)
    ref_stamp = stamp[keep] + offset_ns
    seconds = (ref_stamp - START_NS) * 1e-9
    reference = ReferenceSeries(ref_stamp, 20.0 + slope * seconds[:, None, None])
    return readings, reference


def test_the_reference_is_interpolated_linearly_between_its_two_neighbours() -> None:
    readings, reference = linear_series(50, offset_ns=7_000_000)
    values, kept, distance_s = interpolate_reference(readings.stamp_ns, reference, 15_000_000)
    assert kept.all()
    seconds = (readings.stamp_ns - START_NS) * 1e-9
    expected = 20.0 + np.array([[1.0, 2.0]]) * seconds[:, None, None]
    # The first reading comes 7 ms before the first reference: that value is held.
    assert_allclose(values[1:], expected[1:], rtol=1e-12)
    assert_allclose(values[0], 20.0 + np.array([[1.0, 2.0]]) * 0.007)
    assert_allclose(distance_s[1:], 0.007, rtol=1e-9)   # nearest: 7 ms after (13 ms before)


def test_a_constant_stamp_offset_within_the_tolerance_keeps_every_reading() -> None:
    readings, reference = linear_series(500, offset_ns=12_000_000)
    recording, stats = align(readings, reference, 0.015)
    assert (stats.aligned, stats.no_reference, stats.missing_cycles) == (500, 0, 0)
    assert stats.median_offset_s == pytest.approx(0.008)
    expected = 20.0 + np.array([[1.0, 2.0]]) * recording.time_s[:, None, None]
    assert_allclose(recording.reference_c[1:], expected[1:], rtol=1e-12)
    assert_allclose(recording.peltier_w, 2.0 * 0.5 * 0.1)   # Q = current_a * duty * seebeck_v


def test_lost_references_are_bridged_and_readings_too_far_from_one_are_dropped() -> None:
    readings, reference = linear_series(100, offset_ns=5_000_000, drop=(40, 41, 42))
    values, kept, _ = interpolate_reference(readings.stamp_ns, reference, 15_000_000)
    # References at +5 ms of cycles 39 and 43 remain: cycles 40 (15 ms) and 43 (5 ms before)
    # are within the tolerance and interpolated across the 80 ms gap; 41 and 42 are not.
    assert_array_equal(np.flatnonzero(~kept), [41, 42])
    seconds = (readings.stamp_ns - START_NS) * 1e-9
    expected = 20.0 + np.array([[1.0, 2.0]]) * seconds[:, None, None]
    assert_allclose(values[kept][1:], expected[kept][1:], rtol=1e-12)
    recording, stats = align(readings, reference, 0.015)
    assert (stats.aligned, stats.no_reference) == (98, 2)
    assert not recording.usable[41:43].any() and recording.usable[43:].all()


def test_lost_readings_are_invalid_samples_on_a_uniform_cycle_grid() -> None:
    readings, reference = linear_series(100)
    keep = np.setdiff1d(np.arange(100), [10, 11, 50])
    lossy = ReadingsSeries(*(getattr(readings, f)[keep] if np.ndim(getattr(readings, f)) else
                             getattr(readings, f) for f in (
        'stamp_ns', 'cycle', 'rate_hz', 'shape', 'heat_exchanger_c', 'seebeck_v', 'current_a',
        'duty', 'joule_a2', 'valid')))
    recording, stats = align(lossy, reference)
    assert recording.n_samples == 100 and recording.rate_hz == 50.0
    assert_allclose(np.diff(recording.time_s), 0.02)
    assert_array_equal(np.flatnonzero(~recording.usable[:, 0, 0]), [10, 11, 50])
    assert (stats.readings, stats.aligned, stats.missing_cycles) == (97, 97, 3)


def test_a_nan_thermocouple_spoils_only_its_own_segment() -> None:
    readings, reference = linear_series(100, offset_ns=5_000_000)
    reference.temperature_c[30, 0, 1] = np.nan
    recording, _ = align(readings, reference)
    # Reading 30 is 5 ms from the NaN reference and 15 ms from the next: interpolation gives
    # NaN, the nearest is NaN: that sample of that segment only is unusable.
    assert_array_equal(np.argwhere(~recording.usable), [[30, 0, 1]])


def test_a_cycle_counter_that_goes_back_is_a_restart_and_refused() -> None:
    readings, reference = linear_series(100)
    cycle = readings.cycle.copy()
    cycle[60:] -= 60
    order = np.argsort(cycle, kind='stable')
    restarted = ReadingsSeries(
        readings.stamp_ns[order], cycle[order], 50.0, readings.shape,
        readings.heat_exchanger_c[order], readings.seebeck_v[order], readings.current_a[order],
        readings.duty[order], readings.joule_a2[order], readings.valid[order])
    with pytest.raises(CalibrationError, match='cycle counter goes back .* the driver '
                                               'restarted during the recording'):
        align(restarted, reference)
