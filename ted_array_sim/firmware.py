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
* it watches the host: no valid host frame for 100 ms trips the watchdog (outputs off,
  latched until ClearFaults); no duty command for 100 ms zeroes the duty.

Fault injection (the sim's parameters and service): a board falls silent, a TED channel's
ADC sticks or saturates at a rail (the seed's leakage problem, sec. 2.1), a TED opens, a
noise burst. Frame-level faults (corruption, latency, loss) live in ted_array_sim/link.py.

Pure: numpy and the shared codec's value types; no bus, no clock (times are passed in).
Arrays have the array shape (axes, segments_per_axis) unless noted.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import IntEnum

import numpy as np
import numpy.typing as npt

from ted_array_driver.geometry import DEFAULT_SHAPE, ArrayShape
from ted_array_driver.protocol import (
    BOARD_MAX_DUTY,
    MIN_CURRENT_PULSE_S,
    OPEN_TED_CURRENT_A,
    OPEN_TED_PERIODS,
    OVERCURRENT_TRIP_A,
    SEEBECK_CUTOFF_V,
    WATCHDOG_S,
    BoardControl,
    BoardFlag,
    BoardReport,
    BoardStatus,
    DutyCommand,
    Frame,
    HostHeartbeat,
    Profile,
    summary_flags,
)
from ted_array_sim.plant import Plant, PwmPeriod

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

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
    command_timeout_s: float = WATCHDOG_S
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
        self._lsb_v = self.params.adc_ref_v / (2 ** self.params.adc_bits)
        # Host interface state, per board.
        self.enabled = np.zeros(n_axes, dtype=bool)          # power-on: disabled
        self.outputs_enabled = True                          # HOST_HEARTBEAT global enable
        self.watchdog_tripped = np.zeros(n_axes, dtype=bool)
        self.report_divider = np.full(n_axes, profile.default_report_divider, dtype=np.int64)
        self._last_host_s = np.full(n_axes, -math.inf)
        self._last_cmd_s = np.full(n_axes, -math.inf)
        self._rejected = np.zeros(n_axes, dtype=bool)
        self._duty_cmd = shape.full(0.0)
        # Channel latches and per-period state.
        self._overcurrent = np.zeros(shape.shape, dtype=bool)
        self._open = np.zeros(shape.shape, dtype=bool)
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
        self._saturated = np.zeros(shape.shape, dtype=bool)
        self._sum_hx_c = 0.0
        # Injected faults: masks and the sim time they end at (inf = until cleared).
        self.silent_until_s = np.full(n_axes, -math.inf)
        self.stuck_until_s = shape.full(-math.inf)
        self.saturated_until_s = shape.full(-math.inf)
        self.open_until_s = shape.full(-math.inf)
        self.noise_until_s = shape.full(-math.inf)
        self.noise_extra_v = shape.full(0.0)
        self.applied_duty = shape.full(0.0)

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

    def silent(self, time_s: float) -> BoolArray:
        """Return (axes,) the boards that send nothing at ``time_s``."""
        return self.silent_until_s > time_s

    # -- the PWM period ----------------------------------------------------------------------

    def _duty_to_apply(self, time_s: float) -> FloatArray:
        p = self.params
        tripped_now = self.enabled & (time_s - self._last_host_s > p.watchdog_s)
        self.watchdog_tripped |= tripped_now
        timed_out = time_s - self._last_cmd_s > p.command_timeout_s
        on = self.enabled & ~self.watchdog_tripped & ~timed_out & self.outputs_enabled
        duty = np.clip(self._duty_cmd, -p.max_duty, p.max_duty)
        duty = np.where(on[:, None] & ~self._overcurrent, duty, 0.0)
        duty[self._cutoff & (duty > 0.0)] = 0.0
        return duty

    def step(self) -> list[BoardReport]:
        """Run one PWM period of every board; return the reports completed by it."""
        p = self.params
        t0 = self.plant.time_s
        duty = self._duty_to_apply(t0)
        self.applied_duty = duty
        open_circuit = self.open_until_s > t0
        period: PwmPeriod = self.plant.step(duty, open_circuit)
        t1 = self.plant.time_s
        sample_v, saturated = self._sample_seebeck(period, t1)
        current_a = self._sample_current(period, duty)

        driven = np.abs(duty) >= p.open_min_duty
        self._overcurrent |= np.abs(current_a) > p.overcurrent_a
        weak = driven & (np.abs(current_a) < p.open_current_a)
        self._open_count = np.where(weak, self._open_count + 1, 0)
        self._open |= self._open_count >= p.open_samples
        valid = ~saturated
        self._cutoff = valid & (sample_v > p.seebeck_cutoff_v)

        # Window accumulation: P over the window is sum(i^2 |d|)/n exactly (seed eq. 4).
        self._sum_v += np.where(valid, sample_v, 0.0)
        self._n_valid += valid
        self._sum_i2d += current_a * current_a * np.abs(duty)
        self._sum_absd += np.abs(duty)
        self._sum_d += duty
        self._saturated |= saturated
        self._sum_hx_c += self.plant.heat_exchanger_c + p.thermocouple_noise_c * float(
            self._rng.standard_normal())
        self._periods += 1
        due = self._periods >= self.report_divider
        if not due.any():
            return []
        return self._reports(np.flatnonzero(due), t1)

    def _sample_seebeck(self, period: PwmPeriod, time_s: float) -> tuple[FloatArray, BoolArray]:
        """Sample the two floating terminals at the end of the undriven part of the period."""
        p = self.params
        noise = p.adc_noise_v + np.where(self.noise_until_s > time_s, self.noise_extra_v, 0.0)
        half = 0.5 * period.seebeck_v
        plus = p.bias_v + half + noise * self._rng.standard_normal(self.shape.shape)
        minus = p.bias_v - half + noise * self._rng.standard_normal(self.shape.shape)
        # The seed's leakage problem: a floating terminal pulled to a rail.
        leaking = self.saturated_until_s > time_s
        plus = np.where(leaking, p.adc_ref_v, plus)
        lsb, full = self._lsb_v, 2 ** p.adc_bits - 1
        code_plus = np.clip(np.round(plus / lsb), 0, full)
        code_minus = np.clip(np.round(minus / lsb), 0, full)
        margin = p.rail_margin_v / lsb
        saturated = ((code_plus <= margin) | (code_plus >= full - margin)
                     | (code_minus <= margin) | (code_minus >= full - margin))
        sample_v = (code_plus - code_minus) * lsb
        stuck = self.stuck_until_s > time_s
        sample_v = np.where(stuck, self._last_sample_v, sample_v)
        self._last_sample_v = sample_v
        return sample_v, saturated

    def _sample_current(self, period: PwmPeriod, duty: FloatArray) -> FloatArray:
        """Sample the current-sense resistor mid-pulse (0 where the TED is not driven).

        A pulse shorter than MIN_CURRENT_PULSE_S gives no sample; the channel's last sample
        stands in for it, so its Joule heat still counts in the window's P.
        """
        noise = self.params.current_noise_a * self._rng.standard_normal(self.shape.shape)
        sampled = np.abs(duty) >= self.params.open_min_duty
        measured = np.abs(period.current_a) + noise
        np.copyto(self._last_current_a, measured, where=sampled)
        return np.where(duty != 0.0, np.where(sampled, measured, self._last_current_a), 0.0)

    def _reports(self, boards: npt.NDArray[np.intp], time_s: float) -> list[BoardReport]:
        p = self.params
        n = self._periods[:, None].astype(np.float64)
        with np.errstate(invalid='ignore', divide='ignore'):
            seebeck = np.where(self._n_valid > 0, self._sum_v / self._n_valid, np.nan)
            current = np.where(self._sum_absd > 0.0,
                               np.sqrt(self._sum_i2d / self._sum_absd), 0.0)
        duty = self._sum_d / n
        hx_c = self._sum_hx_c / max(int(self._periods[p.thermocouple_board]), 1)
        timed_out = time_s - self._last_cmd_s > p.command_timeout_s
        reports = []
        silent = self.silent(time_s)
        for a in boards:
            flags = BoardFlag.NONE
            if self.watchdog_tripped[a]:
                flags |= BoardFlag.WATCHDOG_TRIPPED
            if not (self.enabled[a] and self.outputs_enabled):
                flags |= BoardFlag.DISABLED
            if timed_out[a]:
                flags |= BoardFlag.COMMAND_TIMEOUT
            if self._rejected[a]:
                flags |= BoardFlag.COMMAND_REJECTED
            sat = _mask(self._saturated[a])
            opn = _mask(self._open[a])
            ovc = _mask(self._overcurrent[a])
            status = BoardStatus(
                axis=int(a), counter=int(self._counter[a]),
                flags=summary_flags(flags, sat, opn, ovc), saturated_mask=sat, open_mask=opn,
                overcurrent_mask=ovc,
                heat_exchanger_c=float(hx_c) if a == p.thermocouple_board else math.nan,
                report_divider=int(self.report_divider[a]))
            if not silent[a]:
                reports.append(BoardReport(
                    axis=int(a), counter=int(self._counter[a]), status=status,
                    seebeck_v=tuple(seebeck[a].tolist()),
                    current_a=tuple(np.minimum(current[a], 8.18).tolist()),
                    duty=tuple(duty[a].tolist())))
            self._counter[a] = (self._counter[a] + 1) % 16
            self._rejected[a] = False
            self._reset_window(int(a))
        return reports

    def _reset_window(self, a: int) -> None:
        self._periods[a] = 0
        self._sum_v[a] = 0.0
        self._n_valid[a] = 0
        self._sum_i2d[a] = 0.0
        self._sum_absd[a] = 0.0
        self._sum_d[a] = 0.0
        self._saturated[a] = False
        if a == self.params.thermocouple_board:
            self._sum_hx_c = 0.0


def _mask(bits: BoolArray) -> int:
    """Pack 8 booleans into a byte, bit i = TED i."""
    return int(np.dot(bits.astype(np.int64), 1 << np.arange(bits.size)))
