"""The driver core against the simulated hand, in one process (ted_array_sim.loopback)."""

from __future__ import annotations

import pathlib
from collections.abc import Callable

import numpy as np
import pytest
from can import Message

from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.cycle_state import BoardState, CycleState, SegmentFault
from ted_array_driver.core.errors import ConfigError
from ted_array_driver.core.estimation import SegmentStatus
from ted_array_driver.core.protocol import ReportPart, report_frame_id
from ted_array_driver.core.segments import Phase
from ted_array_sim.experiments import calibration_loop as ex
from ted_array_sim.firmware import Fault
from ted_array_sim.link import LinkFaults
from ted_array_sim.loopback import Loopback, default_driver_config

REPO = pathlib.Path(__file__).resolve().parents[2]


@pytest.fixture(scope='module')
def warm() -> Loopback:
    loop = Loopback(seed=5)
    loop.run(1.0)
    return loop


def test_the_cycle_runs_at_the_estimation_rate_with_every_board_ok(warm) -> None:
    rates = [s.time_s for s in warm.states[-20:]]
    np.testing.assert_allclose(np.diff(rates), 0.02, atol=1e-9)
    last = warm.states[-1]
    assert (last.board_status == BoardState.OK).all()
    assert not last.segment_fault.any()
    assert np.isfinite(last.temperature_c).all() and np.isfinite(last.heat_exchanger_c)


def test_a_tendon_goes_hot_and_back_cold_segment_by_segment() -> None:
    loop = Loopback(seed=2)
    loop.driver.set_goals([3], [8])
    loop.run(25.0)
    state = loop.states[-1]
    assert state.hot_segments[3] == 8 and state.reached[3]
    assert (state.phase[3] == Phase.HOT).all()
    assert (state.phase[np.arange(12) != 3] == Phase.COLD).all()
    loop.driver.set_goals([3], [0])
    loop.run(25.0)
    state = loop.states[-1]
    assert state.hot_segments[3] == 0 and (state.phase[3] == Phase.COLD).all()


def test_a_silent_board_goes_stale_within_150_ms_and_recovers_by_itself() -> None:
    loop = Loopback(seed=3)
    loop.run(1.0)
    silenced_at = loop.sim.time_s
    loop.sim.inject(Fault.SILENT, 5, None, 0.0, 0.5)
    stale_at = []

    def watch(lp: Loopback, state) -> None:
        if state.board_status[5] == BoardState.STALE and not stale_at:
            stale_at.append(state.time_s)
            assert (state.board_status[np.arange(12) != 5] == BoardState.OK).all()
            assert (state.segment_fault[5] & SegmentFault.STALE).all()
            assert not state.duty[5].any()

    loop.run(1.5, watch)
    assert stale_at and stale_at[0] - silenced_at <= 0.15
    assert loop.states[-1].board_status[5] == BoardState.OK


@pytest.mark.parametrize('axes, counts, reason', [
    ([12], [1], 'axis 12 out of range'), ([0], [9], 'hot_segments 9'),
    ([0, 1], [1], 'equal lengths'), ([2, 2], [1, 1], 'twice')])
def test_invalid_goals_are_rejected_whole_and_change_nothing(warm, axes, counts, reason) -> None:
    before = warm.driver.planner.goal.copy()
    with pytest.raises(ValueError, match=reason):
        warm.driver.set_goals(axes, counts)
    np.testing.assert_array_equal(warm.driver.planner.goal, before)


def test_disabling_zeroes_every_command_at_once() -> None:
    loop = Loopback(seed=4)
    loop.driver.set_goals(list(range(12)), [8] * 12)
    loop.run(2.0)
    assert loop.states[-1].duty.any()
    for msg in loop.driver.set_enabled(False):
        loop.sim.deliver(msg)
    loop.run(0.1)
    assert not loop.states[-1].duty.any()
    assert (loop.states[-1].board_status == BoardState.DISABLED).all()
    assert not loop.sim.firmware.applied_duty.any()


def test_a_run_time_change_is_validated_as_a_whole() -> None:
    loop = Loopback(seed=4)
    with pytest.raises(ConfigError, match='cold setpoint'):
        loop.reconfigure(cold_setpoint_c=95.0)
    with pytest.raises(ConfigError, match='read-only'):
        loop.driver.set_config(default_driver_config(axes=6))
    loop.reconfigure(kp_per_c=0.05)
    assert loop.driver.controller.params.kp_per_c == 0.05


# -- lost frames ----------------------------------------------------------------------------

CALIBRATION = REPO / 'config' / 'calibration' / 'sim_seed1.yaml'


class FrameFilter:
    """Between the simulated boards and the driver: drops the frames ``drop`` picks."""

    def __init__(self, loop: Loopback, drop: Callable[[Message], bool]) -> None:
        self._step = loop.sim.step
        self.drop = drop
        self.dropped = 0
        loop.sim.step = self

    def __call__(self) -> list[Message]:
        frames = self._step()
        kept = [m for m in frames if not self.drop(m)]
        self.dropped += len(frames) - len(kept)
        return kept


def first_cycle(loop: Loopback) -> CycleState:
    while not (done := loop.step()):
        pass
    return done[0]


def test_a_report_that_lost_frames_reaches_its_cycle_with_what_arrived() -> None:
    loop = Loopback(seed=5)
    loop.run(1.0)
    lost = {report_frame_id(2, ReportPart.SEEBECK_B), report_frame_id(4, ReportPart.DRIVE_A)}
    link = FrameFilter(loop, lambda m: m.arbitration_id in lost)
    before = loop.states[-1]
    while not link.dropped:                        # one report period: both frames go
        loop.step()
    link.drop = lambda m: False
    assert link.dropped == 2
    state = first_cycle(loop)
    # One cycle per report period, on time: not delayed to the deadline, none skipped.
    assert state.time_s == pytest.approx(before.time_s + 0.02)
    assert loop.driver.counters.late_cycles == 0
    assert (state.board_status == BoardState.OK).all() and not state.segment_fault.any()
    assert state.valid[2, :4].all() and not state.valid[2, 4:].any()
    assert not state.valid[4, :3].any() and state.valid[4, 3:].all()
    assert np.isfinite(state.temperature_c).all()
    status = loop.driver.estimator.output.status
    # Without V_S: held. Without the drive: V_S still used, with the duty commanded.
    assert (status[2, 4:] == SegmentStatus.HELD).all()
    assert (status[4] == SegmentStatus.OK).all()
    counts = loop.driver.assembler.counts()
    assert counts.partial[2] == 1 and counts.partial[4] == 1 and counts.abandoned.sum() == 2


def test_a_held_segment_is_not_heated_past_its_first_missed_reading() -> None:
    loop = Loopback(seed=2)
    loop.driver.set_goals([3], [8])
    loop.run(0.3)
    assert loop.states[-1].duty[3].min() > 0.0        # heating every segment of axis 3
    seebeck = {report_frame_id(3, ReportPart.SEEBECK_A),
               report_frame_id(3, ReportPart.SEEBECK_B)}
    link = FrameFilter(loop, lambda m: m.arbitration_id in seebeck)
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    estimator = loop.driver.estimator

    def watch(lp: Loopback, state: CycleState) -> None:
        rows.append((estimator.output.status[3].copy(), estimator.output.hold_steps[3].copy(),
                     state.duty[3].copy()))

    loop.run(0.09, watch)                              # 4 readings lost
    link.drop = lambda m: False
    loop.run(0.1, watch)
    assert link.dropped == 8
    last_ok = loop.states[-len(rows) - 1].duty[3]
    assert [int(r[1][0]) for r in rows[:5]] == [1, 2, 3, 4, 0]
    assert (rows[0][0] == SegmentStatus.HELD).all() and (rows[0][2] <= last_ok).all()
    for status, _hold, duty in rows[1:4]:
        assert (status == SegmentStatus.HELD).all() and (duty <= 0.0).all()
    assert (rows[4][0] == SegmentStatus.OK).all() and rows[-1][2].min() > 0.0   # heating again


def test_after_a_board_was_silent_for_a_second_its_estimates_resume_from_the_model() -> None:
    loop = Loopback(params=Calibration.load(CALIBRATION).params, seed=1)
    loop.driver.set_goals(np.arange(12), [8] * 12)
    loop.run(6.0)
    loop.sim.inject(Fault.SILENT, 5, None, 0.0, 1.0)
    rows: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray]] = []
    loop.run(4.0, lambda lp, st: rows.append((
        st.board_status[5], st.temperature_c[5].copy(), st.static_temperature_c[5].copy(),
        lp.sim.plant.sma_temp_c[5].copy(), st.duty[5].copy())))
    stale = [i for i, r in enumerate(rows) if r[0] == BoardState.STALE]
    assert stale and rows[stale[-1] + 1][0] == BoardState.OK
    back = stale[-1] + 1
    _, estimate_c, static_c, truth_c, _ = rows[back]
    # The model ran on through the second: close to the wire, where eq. 5 is far off.
    assert np.abs(estimate_c - truth_c).max() < 3.0
    assert np.abs(static_c - truth_c).min() > 6.0
    errors = np.array([r[1] - r[3] for r in rows[back:back + 100]])
    heating = np.array([r[4] > 0.0 for r in rows[back:back + 100]])
    assert np.sqrt(np.mean(errors ** 2)) < 4.0
    assert (-errors[heating]).max() < 10.0


# The bounds README documents ("Faults and safety"), in simulated time: one clock, so that
# the figure is the link's and the estimator's, not how a loaded machine scheduled the sim
# and the driver (test/system/test_faults.py runs the same cases over a real bus between
# real processes). Measured: RMS 0.31-0.35 degC in each case, 0.35 without faults.
@pytest.mark.parametrize('faults, rms_bound_c', [
    (LinkFaults(drop=0.01), 1.0),
    (LinkFaults(drop=0.10), 1.2),
    (LinkFaults(duplicate=0.05), 1.0),
    (LinkFaults(reorder=0.05), 1.0),
    (LinkFaults(latency_s=0.015), 1.0),
])
def test_a_lossy_link_keeps_the_estimates_within_the_documented_bounds(
        faults, rms_bound_c) -> None:
    loop = Loopback(params=Calibration.load(CALIBRATION).params, seed=1, link_faults=faults)
    loop.keep_states = False
    errors: list[np.ndarray] = []

    def record(lp: Loopback, state: CycleState) -> None:
        if state.time_s >= 2.5:          # from 2 s after the goals, as the system test
            errors.append(state.temperature_c - lp.sim.plant.sma_temp_c)

    loop.run(0.5)
    loop.driver.set_goals(np.arange(12), [2, 4, 6, 8, 1, 3, 5, 7, 2, 4, 6, 8])
    loop.run(12.0, record)
    err = np.stack(errors)
    assert len(errors) >= 0.9 * 10.0 * loop.config.estimation_rate_hz
    assert np.isfinite(err).mean() > 0.95
    err = err[np.isfinite(err)]
    assert np.sqrt(np.mean(err ** 2)) <= rms_bound_c
    # The faults were there, and the driver counted what it could see of them.
    link, counts = loop.sim.link, loop.driver.assembler.counts()
    assert (link.dropped > 0) == (faults.drop > 0) and (link.reordered > 0) == (faults.reorder > 0)
    assert (link.duplicated > 0) == (faults.duplicate > 0)
    if faults.drop:
        assert counts.abandoned.sum() + counts.gaps.sum() > 0
    if faults.duplicate:
        assert counts.duplicates.sum() > 0


def test_with_a_tenth_of_the_board_frames_lost_the_estimates_stay_close_and_safe() -> None:
    loop = Loopback(params=Calibration.load(CALIBRATION).params, seed=1,
                    link_faults=LinkFaults(drop=0.1))
    loop.keep_states = False
    recorder = ex.Recorder()
    rows: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

    def record(lp: Loopback, state: CycleState) -> None:
        recorder(lp, state)
        rows.append((state.duty.copy(), state.temperature_c.copy(),
                     lp.sim.plant.sma_temp_c.copy()))

    rng = np.random.default_rng(1)    # experiments.cycle_goals(loop, 60.0, seed=1), recorded
    for start_s in range(0, 60, 8):
        loop.driver.set_goals(np.arange(12), rng.integers(0, 9, 12))
        loop.run(min(8.0, 60.0 - start_s), record)
    trace = recorder.trace()
    errors = ex.estimate_errors(trace)
    assert errors.rms_c < 3.0 and errors.samples > 0.6 * trace.valid.size
    assert trace.valid.mean() > 0.7                # whole reports alone: ~0.53
    duty, estimate_c, truth_c = (np.stack(x) for x in zip(*rows, strict=True))
    heating = (duty > 0.0) & np.isfinite(estimate_c)
    assert heating.any() and (truth_c - estimate_c)[heating].max() < 10.0
    assert truth_c.max() < loop.config.safety.max_temp_c
    assert loop.driver.assembler.counts().partial.sum() > 1000
