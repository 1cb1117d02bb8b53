"""Emulation of the 12 dsPIC boards' firmware, vectorized over boards and TEDs.

What a board does, as docs/protocol.md specifies it, on top of the plant's physics:

* every 5 ms PWM period it applies a signed duty to each TED (the host's command, clamped to
  the hardware maximum, zeroed when disabled, tripped, timed out or faulted, heating zeroed
  above the Seebeck cutoff), samples the undriven terminal voltages with two ADCs (the
  difference is the Seebeck voltage) and the current-sense resistor during the pulse;
* every ``report_divider`` periods it averages the window into a report: mean Seebeck
  voltage of the valid samples, RMS current over the driven time and mean applied duty (so
  that P = i^2 |duty| holds for the window), status flags and per-TED fault masks, and the
  heat-exchanger thermocouple (board 0);
* it watches the host: no valid host frame for 80 ms trips the watchdog (outputs off,
  latched until ClearFaults); no duty command for 250 ms zeroes the duty.

Fault injection (the sim's parameters and service): a board falls silent, a TED channel's
ADC sticks or saturates at a rail (the seed's leakage problem, sec. 2.1), a TED opens, a
noise burst. Frame-level faults (corruption, latency, loss) live in ted_array_sim/link.py.

Pure: numpy and the shared codec's value types; no bus, no clock (times are passed in).
Arrays have the array shape (axes, segments_per_axis) unless noted. The reports come out as
one :class:`ReportBatch` per period (:meth:`BoardFirmware.step_batch`, what the simulation
encodes), or as :class:`BoardReport` values (:meth:`BoardFirmware.step`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from ted_array_driver.core.arrays import BoolArray, FloatArray
from ted_array_driver.core.geometry import DEFAULT_SHAPE, ArrayShape
from ted_array_driver.core.protocol import (
    BOARD_MAX_DUTY,
    COMMAND_TIMEOUT_S,
    MIN_CURRENT_PULSE_S,
    OPEN_TED_CURRENT_A,
    OPEN_TED_PERIODS,
    OVERCURRENT_TRIP_A,
    SEEBECK_CUTOFF_V,
    WATCHDOG_S,
    BoardControl,
    BoardFlag,
    BoardReport,
    DutyCommand,
    Frame,
    HostHeartbeat,
    Profile,
    ReportBatch,
)
from ted_array_sim.physics.plant import Plant, PwmPeriod

PWM_PERIOD_S = Plant.PWM_PERIOD_S


class Fault(IntEnum):
    """Injectable board faults; the values are InjectFault.srv's FAULT_* constants."""

    NONE = 0
    SILENT = 1
    STUCK_ADC = 2
    SATURATED_ADC = 3
    OPEN_TED = 4
    NOISE_BURST = 5
    CORRUPT_FRAMES = 6
    LATENCY = 7


@dataclass(frozen=True)
class FirmwareParams:
    """Board constants (docs/protocol.md, "Watchdogs, enables and board-side limits").

    max_duty: the largest applied duty, leaving the end of the period undriven for sampling.
    watchdog_s / command_timeout_s: host-silence watchdog and duty-command lifetime, s.
    overcurrent_a: channel trip level, A (latched). open_current_a / open_min_duty /
    open_samples: a channel driven with at least open_min_duty but drawing less than
    open_current_a for open_samples periods is open (latched).
    seebeck_cutoff_v: heating is zeroed on a channel whose Seebeck sample exceeds this (an
    over-temperature guard independent of the host, about 93 K above the heat exchanger).
    adc_ref_v, adc_bits: the terminal ADCs (12 bit over 0..3.3 V: 0.8 mV per step).
    adc_noise_v: rms analog noise per terminal sample, V. bias_v: the terminal bias the
    seed's 1 kOhm divider holds (mid-supply). rail_margin_v: a terminal this close to a rail
    is saturated and its sample invalid.
    current_noise_a: rms current-sense noise, A. thermocouple_noise_c: rms, degC.
    thermocouple_board: the board wired to the heat-exchanger thermocouple.
    """

    max_duty: float = BOARD_MAX_DUTY
    watchdog_s: float = WATCHDOG_S
    command_timeout_s: float = COMMAND_TIMEOUT_S
    overcurrent_a: float = OVERCURRENT_TRIP_A
    open_current_a: float = OPEN_TED_CURRENT_A
    open_min_duty: float = MIN_CURRENT_PULSE_S / PWM_PERIOD_S
    open_samples: int = OPEN_TED_PERIODS
    seebeck_cutoff_v: float = SEEBECK_CUTOFF_V
    adc_ref_v: float = 3.3
    adc_bits: int = 12
    adc_noise_v: float = 0.3e-3
    bias_v: float = 1.65
    rail_margin_v: float = 0.02
    current_noise_a: float = 0.004
    thermocouple_noise_c: float = 0.05
    thermocouple_board: int = 0


class BoardFirmware:
    """All boards of the array, each running the protocol's firmware behaviour."""

    def __init__(self, plant: Plant, profile: Profile = Profile.CLASSIC,
                 params: FirmwareParams | None = None, seed: int = 0,
                 shape: ArrayShape = DEFAULT_SHAPE) -> None:
        self.plant = plant
        self.profile = profile
        self.params = params or FirmwareParams()
        self.shape = shape
        n_axes = shape.axes
        self._rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
        p = self.params
        self._lsb_v = p.adc_ref_v / (2 ** p.adc_bits)
        self._full_code = 2 ** p.adc_bits - 1
        self._margin_codes = p.rail_margin_v / self._lsb_v
        #: The plus and the minus terminal are bias_v +- V_S / 2: V_S times these.
        self._half_signs = np.array([0.5, -0.5]).reshape(2, 1, 1)
        #: Mask bit of each TED (bit i = TED i), for the per-board fault masks.
        self._ted_bits = 1 << np.arange(shape.segments_per_axis, dtype=np.int64)
        self._axis_numbers = np.arange(n_axes)               # batches get views of it
        self._axis_numbers.flags.writeable = False
        self._thermocouple_board = np.arange(n_axes) == p.thermocouple_board
        self._flag_conditions = np.zeros((len(_FLAG_VALUES), n_axes), dtype=bool)
        # Host interface state, per board.
        self.enabled = np.zeros(n_axes, dtype=bool)          # power-on: disabled
        self.outputs_enabled = True                          # HOST_HEARTBEAT global enable
        self.watchdog_tripped = np.zeros(n_axes, dtype=bool)
        self.report_divider = np.full(n_axes, profile.default_report_divider, dtype=np.int64)
        self._last_host_s = np.full(n_axes, -math.inf)
        self._last_cmd_s = np.full(n_axes, -math.inf)
        self._rejected = np.zeros(n_axes, dtype=bool)
        self._duty_cmd = shape.full(0.0)
        # Channel latches and per-period state. The three fault masks of the STATUS frame
        # are views of one array, so that one product packs all of them: update them in
        # place only (|=, [...] = False), never rebind them.
        self._channel_faults = np.zeros((3, *shape.shape), dtype=bool)
        self._saturated = self._channel_faults[0]    # this window (cleared with the window)
        self._open = self._channel_faults[1]         # latched until ClearFaults
        self._overcurrent = self._channel_faults[2]  # latched until ClearFaults
        self._open_count = np.zeros(shape.shape, dtype=np.int64)
        self._cutoff = np.zeros(shape.shape, dtype=bool)
        self._last_sample_v = shape.full(0.0)
        self._last_current_a = shape.full(0.0)
        # Report accumulators (one window per board).
        self._periods = np.zeros(n_axes, dtype=np.int64)
        self._counter = np.zeros(n_axes, dtype=np.int64)
        self._sum_v = shape.full(0.0)
        self._n_valid = np.zeros(shape.shape, dtype=np.int64)
        self._sum_i2d = shape.full(0.0)
        self._sum_absd = shape.full(0.0)
        self._sum_d = shape.full(0.0)
        self._sum_hx_c = 0.0
        # Injected faults: masks and the sim time they end at (inf = until cleared). Set
        # them through inject(): it keeps _channel_faults_until_s, the latest end of any
        # channel fault, so that the periods after it skip the fault masks altogether.
        self.silent_until_s = np.full(n_axes, -math.inf)
        self.stuck_until_s = shape.full(-math.inf)
        self.saturated_until_s = shape.full(-math.inf)
        self.open_until_s = shape.full(-math.inf)
        self.noise_until_s = shape.full(-math.inf)
        self.noise_extra_v = shape.full(0.0)
        self._channel_faults_until_s = -math.inf
        self.applied_duty = shape.full(0.0)
        #: (axes,) the STATUS flags of each board's last report (for the sim's truth topic).
        self.last_flags = np.zeros(n_axes, dtype=np.int64)

    # -- host frames ------------------------------------------------------------------------

    def receive(self, frame: Frame, time_s: float) -> None:
        """Act on one decoded host frame received at sim time ``time_s``."""
        if isinstance(frame, HostHeartbeat):
            self._last_host_s[:] = time_s
            self.outputs_enabled = frame.outputs_enabled
        elif isinstance(frame, DutyCommand):
            a = frame.axis
            self._last_host_s[a] = time_s
            self._last_cmd_s[a] = time_s
            self._duty_cmd[a] = frame.duty
        elif isinstance(frame, BoardControl):
            a = frame.axis
            self._last_host_s[a] = time_s
            self.enabled[a] = frame.enable
            if frame.clear_faults:
                self.watchdog_tripped[a] = False
                self._overcurrent[a] = False
                self._open[a] = False
                self._open_count[a] = 0
            if frame.report_divider:
                self.report_divider[a] = frame.report_divider
        # Board frames of other boards on the same bus are not for us: ignored.

    def reject(self, axis: int) -> None:
        """Note an invalid frame addressed to board ``axis`` (COMMAND_REJECTED next report)."""
        if 0 <= axis < self.shape.axes:
            self._rejected[axis] = True

    # -- faults -----------------------------------------------------------------------------

    def inject(self, fault: Fault, axis: int | None, ted: int | None, value: float,
               until_s: float) -> None:
        """Inject a board fault on ``axis`` (None = all) and ``ted`` (None = all) until then.

        Frame-level faults (CORRUPT_FRAMES, LATENCY) are the link's, not the firmware's.
        ``Fault.NONE`` clears every fault of the addressed boards/channels.
        """
        rows = slice(None) if axis is None else axis
        cols = slice(None) if ted is None else ted
        if fault is Fault.NONE:
            self.silent_until_s[rows] = -math.inf
            for arr in (self.stuck_until_s, self.saturated_until_s, self.open_until_s,
                        self.noise_until_s):
                arr[rows, cols] = -math.inf
        elif fault is Fault.SILENT:
            self.silent_until_s[rows] = until_s
        elif fault is Fault.STUCK_ADC:
            self.stuck_until_s[rows, cols] = until_s
        elif fault is Fault.SATURATED_ADC:
            self.saturated_until_s[rows, cols] = until_s
        elif fault is Fault.OPEN_TED:
            self.open_until_s[rows, cols] = until_s
        elif fault is Fault.NOISE_BURST:
            self.noise_until_s[rows, cols] = until_s
            self.noise_extra_v[rows, cols] = value
        else:
            raise ValueError(f'{fault.name} is a link fault, not a board fault')
        self._channel_faults_until_s = max(float(arr.max()) for arr in (
            self.stuck_until_s, self.saturated_until_s, self.open_until_s, self.noise_until_s))

    def silent(self, time_s: float) -> BoolArray:
        """Return (axes,) the boards that send nothing at ``time_s``."""
        return self.silent_until_s > time_s

    # -- the PWM period ----------------------------------------------------------------------

    def step(self) -> list[BoardReport]:
        """Run one PWM period of every board; return the reports completed by it.

        :meth:`step_batch` with the reports as :class:`BoardReport` values.
        """
        batch = self.step_batch()
        return [] if batch is None else batch.to_reports()

    def step_batch(self) -> ReportBatch | None:
        """Run one PWM period of every board; return the reports completed by it, as arrays.

        One row per board whose report window ended with this period, in board order, but
        the silent boards (so the batch may be empty); None if no window ended.
        """
        p = self.params
        t0 = self.plant.time_s
        duty = self._duty_to_apply(t0)
        self.applied_duty = duty
        # Past the end of every channel fault, the fault masks are all False: skip them.
        open_circuit = (self.open_until_s > t0 if t0 < self._channel_faults_until_s
                        else None)
        period: PwmPeriod = self.plant.step(duty, open_circuit)
        t1 = self.plant.time_s
        # The period's noise in one draw (the same numbers as one draw each): the two
        # terminal samples, the current sample, the thermocouple.
        size = self.shape.size
        noise = self._rng.standard_normal(3 * size + 1)
        sample_v, saturated = self._sample_seebeck(
            period, noise[:2 * size].reshape(2, *self.shape.shape), t1)
        abs_duty = np.abs(duty)
        driven = abs_duty >= p.open_min_duty
        current_a = self._sample_current(
            period, duty, driven, noise[2 * size:3 * size].reshape(self.shape.shape))

        abs_current_a = np.abs(current_a)
        self._overcurrent |= abs_current_a > p.overcurrent_a
        weak = driven & (abs_current_a < p.open_current_a)
        self._open_count = np.where(weak, self._open_count + 1, 0)
        self._open |= self._open_count >= p.open_samples
        valid = ~saturated
        self._cutoff = valid & (sample_v > p.seebeck_cutoff_v)

        # Window accumulation: P over the window is sum(i^2 |d|)/n exactly (seed eq. 4).
        np.add(self._sum_v, sample_v, out=self._sum_v, where=valid)   # mean of valid ones
        self._n_valid += valid
        self._sum_i2d += current_a * current_a * abs_duty
        self._sum_absd += abs_duty
        self._sum_d += duty
        self._saturated |= saturated
        self._sum_hx_c += self.plant.heat_exchanger_c + p.thermocouple_noise_c * float(noise[-1])
        self._periods += 1
        due = self._periods >= self.report_divider
        if not np.count_nonzero(due):
            return None
        return self._reports(due, t1)

    def _duty_to_apply(self, time_s: float) -> FloatArray:
        p = self.params
        self.watchdog_tripped |= self.enabled & (time_s - self._last_host_s > p.watchdog_s)
        timed_out = time_s - self._last_cmd_s > p.command_timeout_s
        on = self.enabled & ~(self.watchdog_tripped | timed_out) & self.outputs_enabled
        duty = np.minimum(np.maximum(self._duty_cmd, -p.max_duty), p.max_duty)   # clip
        allowed = on[:, None] & ~(self._overcurrent | (self._cutoff & (duty > 0.0)))
        return np.where(allowed, duty, 0.0)

    def _sample_seebeck(self, period: PwmPeriod, noise: FloatArray,
                        time_s: float) -> tuple[FloatArray, BoolArray]:
        """Sample the two floating terminals at the end of the undriven part of the period.

        ``noise``: (2, axes, segs) standard normal, for the plus and the minus terminal.
        """
        p = self.params
        faults = time_s < self._channel_faults_until_s     # else every fault mask is False
        noise_v: float | FloatArray = p.adc_noise_v
        if faults:
            noise_v = noise_v + np.where(self.noise_until_s > time_s, self.noise_extra_v, 0.0)
        # Both terminals at once: bias_v +- V_S / 2, plus noise.
        terminal_v = self._half_signs * period.seebeck_v
        terminal_v += p.bias_v
        terminal_v += noise_v * noise
        if faults:      # the seed's leakage problem: a floating terminal pulled to a rail
            np.copyto(terminal_v[0], p.adc_ref_v, where=self.saturated_until_s > time_s)
        code = np.rint(terminal_v / self._lsb_v)
        np.minimum(np.maximum(code, 0, out=code), self._full_code, out=code)    # clip
        margin = self._margin_codes
        at_rail = (code <= margin) | (code >= self._full_code - margin)
        saturated = at_rail[0] | at_rail[1]
        sample_v = (code[0] - code[1]) * self._lsb_v
        if faults:
            sample_v = np.where(self.stuck_until_s > time_s, self._last_sample_v, sample_v)
        self._last_sample_v = sample_v
        return sample_v, saturated

    def _sample_current(self, period: PwmPeriod, duty: FloatArray, sampled: BoolArray,
                        noise: FloatArray) -> FloatArray:
        """Sample the current-sense resistor mid-pulse (0 where the TED is not driven).

        A pulse shorter than MIN_CURRENT_PULSE_S gives no sample (``sampled`` False); the
        channel's last sample stands in for it, so its Joule heat still counts in the
        window's P. ``noise``: (axes, segs) standard normal.
        """
        measured = np.abs(period.current_a) + self.params.current_noise_a * noise
        np.copyto(self._last_current_a, measured, where=sampled)
        return np.where(duty != 0.0, self._last_current_a, 0.0)

    def _reports(self, due: BoolArray, time_s: float) -> ReportBatch:
        """Close the report windows of the ``due`` boards: their reports, and new windows."""
        p = self.params
        seebeck = np.divide(self._sum_v, self._n_valid, out=self.shape.full(math.nan),
                            where=self._n_valid > 0)
        current = np.sqrt(np.divide(self._sum_i2d, self._sum_absd, out=self.shape.full(0.0),
                                    where=self._sum_absd > 0.0))
        duty = self._sum_d / self._periods[:, None]
        tb = p.thermocouple_board
        hx_c = np.where(self._thermocouple_board,
                        self._sum_hx_c / max(int(self._periods[tb]), 1), math.nan)
        # Flags (docs/protocol.md, "Fault bits"): the sum of those whose condition holds.
        masks = self._channel_faults @ self._ted_bits        # (3, axes)
        conditions = self._flag_conditions                   # (7, axes), as _FLAG_VALUES
        np.not_equal(masks, 0, out=conditions[:3])
        conditions[3] = self.watchdog_tripped
        np.logical_or(~self.enabled, not self.outputs_enabled, out=conditions[4])
        np.greater(time_s - self._last_cmd_s, p.command_timeout_s, out=conditions[5])
        conditions[6] = self._rejected
        flags = _FLAG_VALUES @ conditions
        self.last_flags[due] = flags[due]
        # The reports of the due boards but the silent ones; a slice when that is all (the
        # usual case: no copies). The batch gets arrays of its own, no views of the state.
        sending = due & ~self.silent(time_s)
        rows = (slice(None) if np.count_nonzero(sending) == self.shape.axes
                else np.flatnonzero(sending))
        batch = ReportBatch(
            axis=self._axis_numbers[rows], counter=self._counter[rows].copy(),
            flags=flags[rows], saturated_mask=masks[0, rows], open_mask=masks[1, rows],
            overcurrent_mask=masks[2, rows], heat_exchanger_c=hx_c[rows],
            report_divider=self.report_divider[rows].copy(), seebeck_v=seebeck[rows],
            current_a=np.minimum(current[rows], 8.18), duty=duty[rows])
        # New windows (the silent boards' too).
        closing = slice(None) if np.count_nonzero(due) == self.shape.axes else due
        self._counter[closing] = (self._counter[closing] + 1) % 16
        for window in (self._rejected, self._periods, self._sum_v, self._n_valid,
                       self._sum_i2d, self._sum_absd, self._sum_d, self._saturated):
            window[closing] = 0
        if due[tb]:
            self._sum_hx_c = 0.0
        return batch


#: Values of the STATUS flags in the row order of the conditions in _reports.
_FLAG_VALUES = np.array([BoardFlag.ADC_SATURATED, BoardFlag.OPEN_TED, BoardFlag.OVER_CURRENT,
                         BoardFlag.WATCHDOG_TRIPPED, BoardFlag.DISABLED,
                         BoardFlag.COMMAND_TIMEOUT, BoardFlag.COMMAND_REJECTED],
                        dtype=np.int64)
