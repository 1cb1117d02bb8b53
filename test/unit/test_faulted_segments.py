"""A faulted segment is off and flagged, and keeps its estimate while readings arrive."""

from __future__ import annotations

import math

import numpy as np

from ted_array_driver.core.cycle_state import SegmentFault
from ted_array_driver.core.segments import Phase
from ted_array_sim.firmware import Fault
from ted_array_sim.loopback import Loopback

AXIS, SEG = 2, 3


def test_an_open_ted_is_off_and_flagged_and_its_estimate_follows_it_cooling() -> None:
    loop = Loopback(seed=4)
    loop.driver.set_goals([AXIS], [8])
    loop.run(8.0)
    assert loop.states[-1].phase[AXIS, SEG] == Phase.HOT
    loop.sim.inject(Fault.OPEN_TED, AXIS, SEG, 0.0, math.inf)
    loop.run(5.0)
    faulted = [s for s in loop.states if s.segment_fault[AXIS, SEG] & SegmentFault.OPEN]
    assert len(faulted) > 100
    for state in faulted:
        assert state.phase[AXIS, SEG] == Phase.FAULT and state.duty[AXIS, SEG] == 0.0
    temps = np.array([s.temperature_c[AXIS, SEG] for s in faulted])
    assert np.isfinite(temps).all()                  # the board still sends V_S
    truth = loop.sim.plant.sma_temp_c[AXIS, SEG]
    assert temps[-1] < temps[0] - 5.0                # it is seen cooling down
    assert abs(temps[-1] - truth) < 5.0


def test_a_segment_without_readings_has_no_estimate() -> None:
    loop = Loopback(seed=4)
    loop.run(1.0)
    loop.sim.inject(Fault.SATURATED_ADC, AXIS, SEG, 0.0, math.inf)   # every sample invalid
    loop.run(2.0)
    state = loop.states[-1]
    assert state.segment_fault[AXIS, SEG] & SegmentFault.SATURATED
    assert math.isnan(state.temperature_c[AXIS, SEG])
    others = np.ones(state.temperature_c.shape, bool)
    others[AXIS, SEG] = False
    assert np.isfinite(state.temperature_c[others]).all()


def test_a_window_with_samples_at_an_adc_rail_is_no_reading() -> None:
    # The board's mean leaves the samples at the rail out, so the rest are biased: such a
    # window is flagged SATURATED and is not a reading, though its V_S is a number.
    loop = Loopback(seed=4)
    loop.run(1.0)
    loop.sim.inject(Fault.SATURATED_ADC, AXIS, SEG, 0.0, 0.006)   # 1 of a window's 4 samples
    loop.run(0.2)
    flagged = [s for s in loop.states if s.segment_fault[AXIS, SEG] & SegmentFault.SATURATED]
    assert flagged
    for state in flagged:
        assert math.isfinite(state.seebeck_v[AXIS, SEG])       # the mean of the others
        assert not state.valid[AXIS, SEG]
    assert loop.states[-1].valid[AXIS, SEG]                    # and back once it has gone
