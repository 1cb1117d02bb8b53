"""The driver's control cycle, without ROS: board frames in, duty commands and state out.

One :class:`ArrayDriver` owns the codec, the report assembler, the estimators (seed eq. 5
and eq. 23), the segment planner, the controller and the safety gate, and runs them once
per estimation cycle. The cycle is paced by the boards' data: it runs when every board that
is not stale has delivered its report of the cycle (or when a board's next report arrives
first, or a deadline passes), so it runs unchanged against real boards and against a
simulator running faster than real time. The node (ted_array_driver/ros/driver_node.py) feeds it
frames and wall-clock times, sends what it returns and converts the state to messages.

Arrays have the array shape (axes, segments_per_axis); per-axis arrays shape (axes,).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from can import Message

from ted_array_driver.core.arrays import FloatArray
from ted_array_driver.core.calibration_file import WireCalibration, thermal_calibration
from ted_array_driver.core.config import DriverConfig
from ted_array_driver.core.control import TemperatureController
from ted_array_driver.core.cycle_state import (
    BoardState,
    Counters,
    CycleResult,
    CycleState,
    Readings,
    SegmentFault,
)
from ted_array_driver.core.errors import ConfigError, ProtocolError
from ted_array_driver.core.estimation import (
    Decimator,
    EstimatorParams,
    SegmentStatus,
    static_estimate,
)
from ted_array_driver.core.estimation.thermal import make_estimator
from ted_array_driver.core.estimation.wire import wire_prior
from ted_array_driver.core.excitation import ExcitationProgram
from ted_array_driver.core.geometry import SAMPLE_RATE_HZ, SEGMENTS_PER_AXIS, ArrayShape
from ted_array_driver.core.protocol import (
    COMMAND_TIMEOUT_S,
    BoardFlag,
    BoardReport,
    BoardStatus,
    Codec,
    DriveFrame,
    Profile,
    ReportAssembler,
    SeebeckFrame,
    bus_load,
)
from ted_array_driver.core.safety import guard_temperatures, implausible, limit_duty
from ted_array_driver.core.segments import Phase, SegmentPlanner

#: A segment whose Seebeck reading repeats bit for bit this many reports is stuck: with
#: the ADC noise of a real channel (several LSB per report) that never happens otherwise.
STUCK_REPORTS = 25
#: The heat-exchanger temperature is held this long when its board's reading is missing
#: (the plate's time constant is tens of seconds), s.
HEAT_EXCHANGER_HOLD_S = 2.0
#: A reference temperature older than this cannot be used for feedback, s.
REFERENCE_MAX_AGE_S = 0.25
#: Re-arm (enable + clear faults) a board that reports disabled or tripped at most this often.
REARM_INTERVAL_S = 0.2
#: BOARD_CONTROL is repeated at this interval even without a change (docs/protocol.md), s.
CONTROL_INTERVAL_S = 1.0
#: The host heartbeat period, s (docs/protocol.md).
HEARTBEAT_INTERVAL_S = 0.02
#: A segment whose estimate is held may go on heating for this many missed readings: one
#: unseen cycle of full heating raises a wire by 3-4 degC, which the held estimate misses.
HELD_HEATING_STEPS = 1
#: Configurations that load the bus more than this are refused.
MAX_BUS_LOAD = 0.9
#: A report that lost frames is handed over partial once its first frame is this old, in
#: report periods: longer than one board's frames take on the bus (6 frames, < 1 ms at
#: 1 Mbit/s), well before the cycle's deadline (0.5 periods), which takes the rest.
PARTIAL_REPORT_AGE_PERIODS = 0.2


def _mask_table() -> npt.NDArray[np.uint8]:
    # [mask byte, kind] -> per-TED fault bits, so a status decodes with three lookups.
    bits = (np.arange(256)[:, None] >> np.arange(SEGMENTS_PER_AXIS)) & 1
    kinds = np.array([SegmentFault.SATURATED, SegmentFault.OPEN, SegmentFault.OVER_CURRENT])
    table: npt.NDArray[np.uint8] = (bits[:, None, :] * kinds[None, :, None]).astype(np.uint8)
    return table


_FAULT_OF_MASK = _mask_table()
_NAN_ROW = (math.nan,) * SEGMENTS_PER_AXIS
# The flags as plain ints: an IntFlag's & and | build enum members, ~4 us each, 12 boards
# at every cycle and heartbeat.
_WATCHDOG_TRIPPED = int(BoardFlag.WATCHDOG_TRIPPED)
_DISABLED = int(BoardFlag.DISABLED)
_NO_MASKS = (0, 0, 0)


class ArrayDriver:
    """Estimation and control of the whole array, one cycle per estimation period.

    Lost frames (a marginal cable loses whole frames, and a classic report is six):

    * **Partial reports.** A report that misses frames is handed over by the assembler
      (:meth:`ReportAssembler.flush`) once its first frame is PARTIAL_REPORT_AGE_PERIODS
      old, or when its cycle closes, and joins the cycle being assembled like a whole one.
      A TED's reading is valid when its SEEBECK and its DRIVE frame arrived, with the
      report's STATUS or, if that is lost, the board's previous one (latched masks). A V_S
      whose DRIVE frame is lost still feeds the estimator, with P and Q of the duty last
      commanded (the board applies it until the next command or its command timeout) at
      the TED's last measured current; that changes the estimate through the slow pole
      only (eq. 23: d0 = c0 d_ss), while V_S carries the fast response. Such a reading is
      not ``valid`` (no static estimate: eq. 5 weighs P fully).
    * **Gaps.** Without its V_S a segment is propagated by eq. 23 with its last V_S and
      the commanded P and Q: HELD up to ``max_hold_s``, then INVALID (NaN) but still
      propagated, and resumed from that state when readings return within the estimator's
      ``max_bridge_s``; only after a longer gap is it re-initialised from eq. 5 (see
      :mod:`ted_array_driver.core.estimation`).
    * **Commands on a held estimate.** The held estimate cannot see what heating does to
      the wire (the fast part of the response is in V_S: at full duty 3-4 degC per cycle),
      so a HELD segment is heated at most as much as in its last OK cycle, and only for
      HELD_HEATING_STEPS missed readings; from then on until a reading returns it may be
      cooled or left alone, never heated. Cooling is not restricted: a held estimate errs
      high while cooling. An INVALID segment gets zero (not observable: the safety gate
      zeroes it). The same holds while a calibration program plays.
    """

    def __init__(self, config: DriverConfig, params: EstimatorParams, now_s: float,
                 wire: WireCalibration | None = None) -> None:
        self.config = config
        self.shape = ArrayShape(config.axes, SEGMENTS_PER_AXIS)
        shape = self.shape.shape
        if params.shape != shape:
            raise ConfigError(f'calibration shape {params.shape} does not match the array '
                              f'{shape}')
        rate = config.estimation_rate_hz
        self.profile = Profile.FD if config.can.fd else Profile.CLASSIC
        # Classic CAN: the boards average down to the estimation rate. CAN FD: they report
        # every 200 Hz sample and the host decimates (seed sec. 2.1: 200 -> 50 Hz).
        if self.profile is Profile.FD:
            self.report_divider = 1
        else:
            self.report_divider = int(round(SAMPLE_RATE_HZ / rate))
        report_rate_hz = SAMPLE_RATE_HZ / self.report_divider
        self.host_factor = int(round(report_rate_hz / rate))
        load = bus_load(boards=config.axes, report_rate_hz=report_rate_hz,
                        profile=self.profile, nominal_bitrate=config.can.bitrate,
                        data_bitrate=config.can.data_bitrate)
        self.bus_load = load.fraction
        if load.fraction > MAX_BUS_LOAD:
            raise ConfigError(
                f'{config.axes} boards reporting at {report_rate_hz:g} Hz need '
                f'{100 * load.fraction:.0f}% of the {self.profile.value} bus: use CAN FD or a '
                'lower estimation_rate_hz')
        if not math.isclose(params.rate_hz, rate):
            params = params.at_rate(rate)
        self.report_period_s = 1.0 / report_rate_hz
        self._partial_age_s = PARTIAL_REPORT_AGE_PERIODS * self.report_period_s
        self.codec = Codec(config.axes, self.profile)
        self.assembler = ReportAssembler(config.axes, self.report_period_s)
        self.decimator = Decimator(self.host_factor, self.shape) if self.host_factor > 1 else None
        alloy = wire_prior(self.shape, config.segments.transformation_c)
        self.estimator = make_estimator(config.estimator, params, config.max_hold_s,
                                        *thermal_calibration(wire, alloy))
        self.params = params
        self.planner = SegmentPlanner(shape, config.segments)
        self.controller = TemperatureController(shape, config.control)
        self.enabled = config.start_enabled
        self.counters = Counters(reports=np.zeros(config.axes, np.int64),
                                 stale_events=np.zeros(config.axes, np.int64))
        axes = config.axes
        self.last_seen_s = np.full(axes, -math.inf)
        self.stale = np.ones(axes, dtype=bool)
        self.last_status: list[BoardStatus | None] = [None] * axes
        self._cycle = 0
        self._override_c = self.shape.full(math.nan)
        self._reference_c = self.shape.full(math.nan)
        self._reference_s = -math.inf
        self._hx_c = math.nan
        self._hx_s = -math.inf
        # The sub-cycle being assembled: one report per board.
        self._have = np.zeros(axes, dtype=bool)
        self._sub_started_s = math.inf
        self._sub_time_s = now_s
        # The reports of the sub-cycle, one per board (None: none yet); they become arrays
        # once, when it closes (12 small numpy writes per report cost more than the rest).
        self._reports: list[BoardReport | None] = [None] * axes
        self._channel_fault = np.zeros(shape, dtype=np.uint8)
        self._prev_seebeck = self.shape.full(math.nan)
        self._same_count = np.zeros(shape, dtype=np.int64)
        self._ready: list[Readings] = []
        self._rearm_s = np.full(axes, -math.inf)
        self._control_s = -math.inf
        self._heartbeat_counter = 0
        self._last_cycle_s = now_s
        self._excitation: ExcitationProgram | None = None
        self._excitation_step = 0
        # What the boards are known to apply, for the segments whose readings are lost.
        self._sent_duty = self.shape.full(0.0)          # the last duty commanded
        self._sent_s = -math.inf                        # ... at this time
        self._ok_duty = self.shape.full(0.0)            # ... in the last OK cycle
        self._drive_current_a = self.shape.full(0.0)    # the last current measured driven
        self._last_seebeck_v = self.shape.full(0.0)     # the last V_S the estimator used

    # -- configuration and commands from ROS -------------------------------------------------

    def set_config(self, config: DriverConfig) -> None:
        """Swap in a new run-time configuration (read-only parts must not change)."""
        old = self.config
        fixed = ('can', 'axes', 'estimation_rate_hz', 'calibration_file', 'start_enabled',
                 'frame_id', 'estimator')
        changed = [name for name in fixed if getattr(config, name) != getattr(old, name)]
        if changed:
            raise ConfigError(f'read-only parameter(s) cannot change at run time: '
                              f'{", ".join(changed)}')
        self.estimator.set_alloy(old.segments.transformation_c, config.segments.transformation_c)
        self.config = config
        self.planner.set_params(config.segments)
        self.controller.set_params(config.control)

    def set_goals(self, axes: npt.ArrayLike, hot_segments: npt.ArrayLike) -> None:
        """Set per-axis goals, or raise ValueError with the reason (nothing changes then)."""
        axis = np.asarray(axes)
        count = np.asarray(hot_segments)
        if axis.ndim != 1 or count.ndim != 1 or axis.shape != count.shape:
            raise ValueError(f'axis and hot_segments must have equal lengths, got '
                             f'{axis.size} and {count.size}')
        if axis.size and not (np.issubdtype(axis.dtype, np.integer)
                              and np.issubdtype(count.dtype, np.integer)):
            raise ValueError('axis and hot_segments must be integers')
        bad = axis[(axis < 0) | (axis >= self.config.axes)]
        if bad.size:
            raise ValueError(f'axis {int(bad[0])} out of range 0..{self.config.axes - 1}')
        over = count[(count < 0) | (count > SEGMENTS_PER_AXIS)]
        if over.size:
            raise ValueError(f'hot_segments {int(over[0])} out of range 0..{SEGMENTS_PER_AXIS}')
        if np.unique(axis).size != axis.size:
            raise ValueError('an axis appears twice')
        self.planner.set_goals(axis.astype(np.int64), count.astype(np.int64))

    def set_override(self, setpoint_c: npt.ArrayLike) -> None:
        """Set manual setpoints (NaN = not overridden), or raise ValueError with the reason."""
        values = np.asarray(setpoint_c, dtype=np.float64)
        if values.shape != self.shape.shape:
            raise ValueError(f'setpoint override needs {self.shape.size} values '
                             f'({self.shape.axes} x {self.shape.segments_per_axis})')
        finite = values[~np.isnan(values)]
        lo, hi = self.config.safety.min_temp_c, self.config.safety.max_temp_c
        if finite.size and (not np.isfinite(finite).all() or finite.min() < lo
                            or finite.max() > hi):
            raise ValueError(f'override setpoints must be NaN or within {lo:g}..{hi:g} degC')
        self._override_c = values.copy()

    def set_reference(self, temp_c: npt.ArrayLike, now_s: float) -> None:
        """Store reference thermocouple temperatures (feedback 'reference'), or ValueError."""
        values = np.asarray(temp_c, dtype=np.float64)
        if values.shape != self.shape.shape:
            raise ValueError(f'reference needs {self.shape.size} values')
        self._reference_c = values.copy()
        self._reference_s = now_s

    def set_enabled(self, enabled: bool) -> list[Message]:
        """Enable or disable the outputs; return the frames that make it so at once."""
        self.enabled = enabled
        self.controller.reset()
        self._control_s = -math.inf
        if not enabled:
            self._sent_duty.fill(0.0)
        frames = [self.heartbeat()]
        if not enabled:
            frames += self.codec.encode_duty_commands(np.zeros(self.shape.shape))
        return frames + self.board_controls(clear_faults=enabled)

    def start_excitation(self, program: ExcitationProgram) -> None:
        """Play a calibration program instead of the controller, from the next cycle."""
        if not math.isclose(program.rate_hz, self.config.estimation_rate_hz):
            raise ConfigError(f'excitation program at {program.rate_hz:g} Hz, driver at '
                              f'{self.config.estimation_rate_hz:g} Hz')
        self._excitation = program
        self._excitation_step = 0
        self.controller.reset()

    def stop_excitation(self) -> None:
        """Stop a running calibration program; control resumes with the current goals."""
        self._excitation = None
        self.controller.reset()

    @property
    def excitation(self) -> ExcitationProgram | None:
        """The calibration program being played, or None."""
        return self._excitation

    # -- periodic frames ----------------------------------------------------------------------

    def heartbeat(self) -> Message:
        """Return the next HOST_HEARTBEAT frame (send every HEARTBEAT_INTERVAL_S)."""
        self._heartbeat_counter = (self._heartbeat_counter + 1) % 256
        return self.codec.encode_heartbeat(self._heartbeat_counter, self.enabled)

    def board_controls(self, clear_faults: bool = False) -> list[Message]:
        """BOARD_CONTROL for every board: the host's enable and the report divider."""
        return [self.codec.encode_board_control(a, self.enabled, clear_faults,
                                                self.report_divider)
                for a in range(self.config.axes)]

    def housekeeping(self, now_s: float) -> list[Message]:
        """Frames due at ``now_s`` besides the cycle's commands: control repeats, re-arming."""
        frames: list[Message] = []
        if now_s - self._control_s >= CONTROL_INTERVAL_S:
            self._control_s = now_s
            frames += self.board_controls(clear_faults=False)
        if self.enabled:
            for a, status in enumerate(self.last_status):
                if (status is None or self.stale[a]
                        or not int(status.flags) & (_DISABLED | _WATCHDOG_TRIPPED)
                        or now_s - self._rearm_s[a] < REARM_INTERVAL_S):
                    continue
                self._rearm_s[a] = now_s
                frames.append(self.codec.encode_board_control(
                    a, True, True, self.report_divider))
        return frames

    # -- frames in, cycles out ----------------------------------------------------------------

    def receive(self, msg: Message, now_s: float) -> None:
        """Take one frame from the bus; malformed and foreign frames are counted, not fatal."""
        self.counters.frames += 1
        try:
            frame = self.codec.decode(msg)
        except ProtocolError as exc:
            self.counters.decode_errors += 1
            self.counters.last_decode_error = str(exc)
            return
        if isinstance(frame, (BoardStatus, SeebeckFrame, DriveFrame, BoardReport)):
            # Reports that lost frames first, so that they keep their place before the next.
            if now_s - self.assembler.oldest_start_s >= self._partial_age_s:
                self._take_partial_reports(now_s)
            report = self.assembler.feed(frame, now_s)
        else:
            self.counters.foreign_frames += 1   # another host's frame on our bus
            return
        if report is not None:
            self._on_report(report, now_s)

    def _take_partial_reports(self, now_s: float) -> None:
        for report, time_s in self.assembler.flush(now_s, self._partial_age_s):
            self._on_report(report, time_s)

    def _on_report(self, report: BoardReport, now_s: float) -> None:
        a = report.axis
        if self._have[a]:
            # This board's next report came before the cycle was complete: close it.
            self._close_subcycle(now_s)
        returning = self._store_report(report, now_s)
        if not returning and np.all(self._have | self.stale):
            self._close_subcycle(now_s)

    def _store_report(self, report: BoardReport, now_s: float) -> bool:
        """Put a board's report into the sub-cycle; return whether the board was stale."""
        a = report.axis
        self.counters.reports[a] += 1
        self.last_seen_s[a] = max(self.last_seen_s[a], now_s)
        # A board that (re)appears joins the cycle being assembled; the cycle then waits for
        # the others until the deadline instead of closing on this board alone.
        returning = bool(self.stale[a])
        self.stale[a] = False
        self.last_status[a] = report.status
        status = report.status
        if a == self.config.heat_exchanger_board and math.isfinite(status.heat_exchanger_c):
            self._hx_c = status.heat_exchanger_c
            self._hx_s = now_s
        self._reports[a] = report
        if not self._have.any():
            self._sub_started_s = now_s
            self._sub_time_s = now_s
        self._have[a] = True
        self._sub_time_s = max(self._sub_time_s, now_s)
        return returning

    def _close_subcycle(self, now_s: float) -> None:
        if not self._have.any():
            return
        # The deadline of this cycle: what the boards still missing have sent of their
        # reports belongs to it, however little.
        for report, time_s in self.assembler.flush(now_s, 0.0, ~self._have):
            self._store_report(report, time_s)
        reports = self._reports
        nan = _NAN_ROW
        seebeck_v = np.array([nan if r is None else r.seebeck_v for r in reports])
        current_a = np.array([nan if r is None else r.current_a for r in reports])
        duty = np.array([nan if r is None else r.duty for r in reports])
        masks = np.array([_NO_MASKS if r is None else (
            r.status.saturated_mask, r.status.open_mask, r.status.overcurrent_mask)
            for r in reports], dtype=np.intp)
        self._reports = [None] * len(reports)
        self._channel_fault = (_FAULT_OF_MASK[masks[:, 0], 0] | _FAULT_OF_MASK[masks[:, 1], 1]
                               | _FAULT_OF_MASK[masks[:, 2], 2])
        # A TED's reading needs its Seebeck and its DRIVE frame (a partial report has NaN
        # where a frame is missing; the applied duty of a whole report is never NaN). An
        # open or over-current channel's V_S is still a reading: its estimate goes on
        # (flagged by its fault bits, which keep it out of control). A window with samples
        # at an ADC rail is not: its mean is of the samples off the rail only, biased.
        seebeck_ok = (np.isfinite(seebeck_v)
                      & ((self._channel_fault & SegmentFault.SATURATED) == 0))
        valid = seebeck_ok & np.isfinite(duty)
        # Stuck channels: the same Seebeck reading, bit for bit, report after report.
        have = self._have[:, None]
        same = have & (seebeck_v == self._prev_seebeck)
        self._same_count = np.where(same, self._same_count + 1, 0)
        np.copyto(self._prev_seebeck, seebeck_v, where=have)
        with np.errstate(invalid='ignore'):
            # The Peltier work Q = i duty V_S (W) the TED does against its Seebeck EMF.
            peltier = current_a * duty * seebeck_v
        if self.decimator is None:
            with np.errstate(invalid='ignore'):
                joule = current_a * current_a * np.abs(duty)
            self._ready.append(Readings(
                self._sub_time_s, seebeck_v, joule, peltier, duty, current_a, valid,
                seebeck_ok))
        else:
            window = self.decimator.push(seebeck_v, current_a, duty, valid)
            if window is not None:
                with np.errstate(invalid='ignore', divide='ignore'):
                    current = np.sqrt(window.joule_a2 / np.abs(window.duty))
                self._ready.append(Readings(
                    self._sub_time_s, window.seebeck_v, window.joule_a2, window.peltier_w,
                    window.duty, np.nan_to_num(current), window.valid, window.valid))
        self._have[:] = False
        self._sub_started_s = math.inf

    @property
    def ready(self) -> bool:
        """Whether a cycle's readings are complete and :meth:`poll` would run it."""
        return bool(self._ready)

    def poll(self, now_s: float) -> list[CycleResult]:
        """Run the cycles whose readings are in; call after receiving and periodically."""
        newly_stale = ~self.stale & (now_s - self.last_seen_s > self.config.board_timeout_s)
        if newly_stale.any():
            self.stale |= newly_stale
            self.counters.stale_events += newly_stale
        self._take_partial_reports(now_s)
        if self._have.any() and (
                np.all(self._have | self.stale)
                or now_s - self._sub_started_s > 0.5 * self.report_period_s):
            self.counters.late_cycles += int(not np.all(self._have | self.stale))
            self._close_subcycle(now_s)
        if (not self._ready and self.stale.all()
                and now_s - self._last_cycle_s >= self.report_period_s * self.host_factor):
            # No board is talking: keep cycling on empty readings, so that the state (every
            # board stale, zero duty) is still published and every output stays commanded off.
            nan = self.shape.full(math.nan)
            none = np.zeros(self.shape.shape, dtype=bool)
            self._ready.append(Readings(now_s, nan, nan, nan, nan, nan, none, none))
        results = [self._run_cycle(readings) for readings in self._ready]
        self._ready.clear()
        return results

    # -- the cycle ----------------------------------------------------------------------------

    def _heat_exchanger(self, now_s: float) -> float:
        if now_s - self._hx_s > HEAT_EXCHANGER_HOLD_S:
            return math.nan
        return self._hx_c

    def _drive_inputs(self, readings: Readings) -> tuple[FloatArray, FloatArray]:
        """Return P (A^2) and Q (W) for the estimator, the drive of lost DRIVE frames filled in.

        Where a reading's DRIVE frame (or the whole report) is lost, the board applied the
        duty last commanded (it holds a command until the next one or its COMMAND_TIMEOUT_S
        timeout; docs/protocol.md): P and Q are that duty's, at the TED's last measured
        drive current and with the reading's V_S, or else the last V_S the estimator used.
        """
        lost = np.isnan(readings.duty)
        if not lost.any():
            return readings.joule_a2, readings.peltier_w
        sent = self._sent_duty if readings.time_s - self._sent_s <= COMMAND_TIMEOUT_S else 0.0
        duty = np.where(lost, sent, readings.duty)
        current = np.where(lost, self._drive_current_a, readings.current_a)
        seebeck = np.where(np.isfinite(readings.seebeck_v), readings.seebeck_v,
                           self._last_seebeck_v)
        with np.errstate(invalid='ignore'):
            joule = np.where(lost, current * current * np.abs(duty), readings.joule_a2)
            peltier = np.where(lost, current * duty * seebeck, readings.peltier_w)
        return joule, peltier

    def _run_cycle(self, readings: Readings) -> CycleResult:
        cfg = self.config
        seebeck, joule, valid = readings.seebeck_v, readings.joule_a2, readings.valid
        # Cycle times never go back (an idle cycle of a silent bus is stamped at the poll,
        # which may be later than the last report of the next real cycle): consumers order
        # cycles by them.
        time_s = max(readings.time_s, self._last_cycle_s)
        self._last_cycle_s = time_s
        self._cycle += 1
        self.counters.cycles += 1
        dt_s = 1.0 / cfg.estimation_rate_hz
        hx_c = self._heat_exchanger(time_s)
        stuck = self._same_count >= STUCK_REPORTS
        joule_in, peltier_in = self._drive_inputs(readings)
        usable = readings.seebeck_ok & ~stuck
        estimate = self.estimator.step(hx_c, joule_in, seebeck, usable, peltier_w=peltier_in)
        with np.errstate(invalid='ignore'):
            driven = np.isfinite(readings.current_a) & (np.abs(readings.duty) > 0.0)
        np.copyto(self._drive_current_a, readings.current_a, where=driven)
        np.copyto(self._last_seebeck_v, seebeck, where=usable)
        dynamic_c = estimate.temp_c.copy()
        static_c = static_estimate(hx_c, joule, seebeck, self.params,
                                   peltier_w=readings.peltier_w)
        static_c[~valid | stuck] = math.nan

        fault = self._channel_fault.copy()
        # A missing reading is not a fault while the estimator bridges it (HELD, at most
        # max_hold_s): dropping the segment from control and its tendon's hot set for one
        # lost frame would make the planner switch segments back and forth.
        fault[estimate.status == SegmentStatus.INVALID] |= np.uint8(SegmentFault.INVALID_SAMPLE)
        fault[stuck] |= np.uint8(SegmentFault.STUCK)
        fault[implausible(dynamic_c) | implausible(static_c)] |= np.uint8(SegmentFault.IMPLAUSIBLE)
        fault[self.stale] |= np.uint8(SegmentFault.STALE)

        board = self._board_states()
        axis_ok = board == BoardState.OK
        if cfg.feedback == 'dynamic':
            feedback_c = dynamic_c
        elif cfg.feedback == 'static':
            feedback_c = static_c
        elif time_s - self._reference_s <= REFERENCE_MAX_AGE_S:
            feedback_c = self._reference_c
        else:
            feedback_c = self.shape.full(math.nan)
        # Observable segments have their phases tracked; active ones are also driven.
        observable = (fault == 0) & np.isfinite(feedback_c) & np.isfinite(dynamic_c)
        active = observable & axis_ok[:, None]
        # The estimate's uncertainty belongs to the dynamic estimate alone, and to a fresh
        # reading: a held estimate (no reading) has its phase changed after the dwell.
        fresh = estimate.status == SegmentStatus.OK
        sigma_c = np.where(fresh, self.estimator.sigma_c, math.nan) if (
            cfg.feedback == 'dynamic') else None
        plan = self.planner.update(feedback_c, observable, dt_s, sigma_c)
        setpoint = np.where(np.isnan(self._override_c), plan.setpoint_c, self._override_c)
        setpoint[~observable] = math.nan
        program = self._excitation
        if program is None:
            duty = self.controller.update(setpoint, feedback_c, active & self.enabled, dt_s)
        else:
            # Calibration: open-loop duties of the excitation program, through the same gate.
            duty = program.duty(self._excitation_step)
            self._excitation_step += 1
            if self._excitation_step >= program.steps:
                self._excitation = None
        temps = guard_temperatures(cfg.feedback, dynamic_c, self.estimator.face_c,
                                   self.estimator.sigma_c, static_c, feedback_c)
        # Heating on a held estimate: no more than the last valid cycle commanded, and only
        # while the gap is at most HELD_HEATING_STEPS readings long (class docstring).
        held = estimate.status == SegmentStatus.HELD
        if held.any():
            heat_cap = np.where(estimate.hold_steps <= HELD_HEATING_STEPS,
                                np.maximum(self._ok_duty, 0.0), 0.0)
            duty = np.where(held, np.minimum(duty, heat_cap), duty)
        duty, refused = limit_duty(duty, temps, active, axis_ok, self.enabled, cfg.safety)
        np.copyto(self._ok_duty, duty, where=estimate.status == SegmentStatus.OK)
        np.copyto(self._sent_duty, duty)
        self._sent_s = time_s
        fault[refused] |= np.uint8(SegmentFault.OVER_TEMPERATURE)
        commands = self.codec.encode_duty_commands(duty)
        phase = plan.phase.copy()
        # Heating refused at the limit is the limit working, not a fault of the segment.
        phase[(fault & ~np.uint8(SegmentFault.OVER_TEMPERATURE)) != 0] = Phase.FAULT
        state = CycleState(
            cycle=self._cycle, time_s=time_s, enabled=self.enabled, feedback=cfg.feedback,
            rate_hz=cfg.estimation_rate_hz, heat_exchanger_c=hx_c, temperature_c=dynamic_c,
            static_temperature_c=static_c, setpoint_c=setpoint, seebeck_v=seebeck,
            current_a=readings.current_a, duty=duty, applied_duty=readings.duty,
            joule_a2=joule, peltier_w=readings.peltier_w, valid=valid,
            phase=phase, segment_fault=fault, austenite_fraction=self.estimator.fraction.copy(),
            temperature_sigma_c=self.estimator.sigma_c.copy(),
            goal=self.planner.goal.copy(),
            hot_segments=plan.hot_segments, board_status=board.astype(np.uint8),
            reached=plan.reached, reachable=plan.reachable,
            excitation_step=self._excitation_step if program is not None else -1)
        return CycleResult(commands, state)

    def _board_states(self) -> npt.NDArray[np.int64]:
        states = np.full(self.config.axes, BoardState.OK, dtype=np.int64)
        for a, status in enumerate(self.last_status):
            if self.stale[a] or status is None:
                states[a] = BoardState.STALE
            elif int(status.flags) & _WATCHDOG_TRIPPED:
                states[a] = BoardState.FAULT
            elif int(status.flags) & _DISABLED or not self.enabled:
                states[a] = BoardState.DISABLED
        return states
