"""The driver's health as a person reads it: /diagnostics, and transitions in the log.

:func:`diagnostics` is a function of what the core, the assembler and the link counted; the
node calls it once a second under its lock and publishes the result. :class:`HealthLog`
logs each health transition of the published cycles once (core/health.py finds them).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.impl.rcutils_logger import RcutilsLogger
from rclpy.time import Time

from ted_array_driver.core.cycle import ArrayDriver
from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.health import BUS_SILENT_S, HealthMonitor, Severity
from ted_array_driver.core.protocol import COMMAND_TIMEOUT_S, WATCHDOG_S, BoardFlag
from ted_array_driver.io.can_link import CanLink

#: The value of a board's flags and age before its first report.
NEVER_REPORTED = 'never reported'


@dataclass(frozen=True)
class LinkSnapshot:
    """What the node counted about the bus besides the core: the frames it filtered out."""

    foreign_ids: int              #: frames rejected by their id before the core
    last_foreign_reason: str      #: the codec's reason for the newest of them, if newest
    latency_p50_ms: float
    latency_p99_ms: float
    frame_age_s: float = math.inf  #: since any frame last arrived, s (inf: none yet)


def _values(pairs: tuple[tuple[str, object], ...]) -> list[KeyValue]:
    return [KeyValue(key=k, value=str(v)) for k, v in pairs]


def start_warning(answering: list[int], axes: int, wait_s: float) -> str:
    """Return the start's warning for the boards not in ``answering`` after ``wait_s``.

    '' when every board answered.
    """
    silent = [a for a in range(axes) if a not in answering]
    if len(silent) == axes:
        return (f'no board answers within {wait_s:g} s: check the bus (interface and '
                'channel), power and wiring (taken up when they do)')
    if silent:
        return (f'board(s) {", ".join(map(str, silent))} do not answer within {wait_s:g} s: '
                'check power and wiring (taken up when they do)')
    return ''


def flag_names(flags: BoardFlag | None) -> str:
    """``'NONE'``, ``'ADC_SATURATED|OPEN_TED'``, or ``'never reported'`` (no STATUS yet)."""
    if flags is None:
        return NEVER_REPORTED
    names = [f.name for f in BoardFlag if f and flags & f and f.name]
    return '|'.join(names) or 'NONE'


def _board_problem(flags: BoardFlag, masks: tuple[int, int, int], enabled: bool
                   ) -> tuple[bytes, str]:
    """Return the level and words of what a reporting board says is wrong, or (OK, 'ok')."""
    problems: list[str] = []
    level = DiagnosticStatus.OK
    if flags & BoardFlag.WATCHDOG_TRIPPED:
        level = DiagnosticStatus.ERROR
        problems.append('watchdog tripped: no host frame for '
                        f'{1e3 * WATCHDOG_S:.0f} ms, outputs off until re-armed')
    for mask, what in zip(masks, ('ADC saturated', 'open TED', 'over-current'), strict=True):
        if mask:
            level = max(level, DiagnosticStatus.WARN)
            segments = ', '.join(str(i) for i in range(8) if mask >> i & 1)
            problems.append(f'{what} on segment(s) {segments}')
    for flag, what in ((BoardFlag.COMMAND_TIMEOUT, 'no duty command for '
                        f'{1e3 * COMMAND_TIMEOUT_S:.0f} ms: duty held at zero'),
                       (BoardFlag.COMMAND_REJECTED, 'rejected an invalid host frame'),
                       (BoardFlag.THERMOCOUPLE_FAULT, 'thermocouple open or out of range')):
        if flags & flag:
            level = max(level, DiagnosticStatus.WARN)
            problems.append(what)
    if not problems and flags & BoardFlag.DISABLED:
        problems.append('outputs disabled by the host' if not enabled else
                        'outputs disabled: waiting to be re-armed')
    return level, '; '.join(problems) or 'ok'


def _bus_status(core: ArrayDriver, link: CanLink, extra: LinkSnapshot,
                name: str) -> DiagnosticStatus:
    cfg = core.config
    c = core.counters
    bus = DiagnosticStatus(level=DiagnosticStatus.OK, name=f'{name}: CAN bus',
                           hardware_id=f'{cfg.can.interface}:{cfg.can.channel}')
    decode_errors = c.decode_errors + extra.foreign_ids
    problems: list[str] = []
    if not link.is_open:
        bus.level = DiagnosticStatus.ERROR
        problems.append('bus closed: reopening it')
    elif link.reopening:
        bus.level = DiagnosticStatus.ERROR
        problems.append(f'bus keeps failing: reopened {link.reopens} time(s)')
    age_s = extra.frame_age_s
    if age_s > BUS_SILENT_S:
        bus.level = max(bus.level, DiagnosticStatus.WARN)
        problems.append('no frame received since start' if not math.isfinite(age_s)
                        else f'no frame received for {age_s:.1f} s')
    errors = [f'{n} {what}' for n, what in ((link.send_errors, 'send errors'),
                                            (link.receive_errors, 'receive errors'),
                                            (decode_errors, 'undecodable frames')) if n]
    if errors:
        bus.level = max(bus.level, DiagnosticStatus.WARN)
        problems.append(', '.join(errors) + ' since start')
    bus.message = '; '.join(problems) or 'ok'
    bus.values = _values((
        ('frames_received', c.frames + extra.foreign_ids), ('decode_errors', decode_errors),
        ('last_decode_error', extra.last_foreign_reason or c.last_decode_error),
        ('host_frames_seen', c.foreign_frames),
        ('send_errors', link.send_errors), ('receive_errors', link.receive_errors),
        ('undecodable_frames', link.undecodable_frames), ('bus_reopens', link.reopens),
        ('last_frame_age_s', f'{age_s:.3f}' if math.isfinite(age_s) else 'never'),
        ('cycles', c.cycles), ('late_cycles', c.late_cycles),
        ('latency_p50_ms', f'{extra.latency_p50_ms:.3f}'),
        ('latency_p99_ms', f'{extra.latency_p99_ms:.3f}'),
        ('bus_load_worst_case_pct', f'{100 * core.bus_load:.1f}'),
        ('profile', core.profile.value)))
    return bus


def diagnostics(node_name: str, core: ArrayDriver, link: CanLink, extra: LinkSnapshot,
                now_s: float, stamp: Time) -> DiagnosticArray:
    """Build the DiagnosticArray of the bus and every board at ``now_s`` (monotonic s).

    Each status's message says what is wrong in words (or 'ok'); the values hold the counters.
    """
    cfg = core.config
    counts = core.assembler.counts()
    c = core.counters
    diag = DiagnosticArray()
    diag.header.stamp = stamp.to_msg()
    diag.status.append(_bus_status(core, link, extra, node_name))
    for a in range(cfg.axes):
        status = DiagnosticStatus(name=f'{node_name}: board {a}', hardware_id=f'axis {a}')
        age = now_s - core.last_seen_s[a]
        last = core.last_status[a]
        flags = last.flags if last is not None else None
        if last is None or not math.isfinite(age):
            status.level = DiagnosticStatus.ERROR
            status.message = f'{NEVER_REPORTED}: no report from this board since start'
        elif core.stale[a]:
            status.level = DiagnosticStatus.ERROR
            status.message = f'stale: no report for {age:.1f} s, outputs zeroed'
        else:
            status.level, status.message = _board_problem(
                last.flags, (last.saturated_mask, last.open_mask, last.overcurrent_mask),
                core.enabled)
        status.values = _values((
            ('reports', int(c.reports[a])), ('sequence_gaps', int(counts.gaps[a])),
            ('incomplete_reports', int(counts.abandoned[a])),
            ('duplicate_frames', int(counts.duplicates[a])),
            ('stale_frames', int(counts.stale[a])),
            ('stale_events', int(c.stale_events[a])),
            ('age_s', f'{age:.3f}' if math.isfinite(age) else NEVER_REPORTED),
            ('flags', flag_names(flags))))
        diag.status.append(status)
    return diag


class HealthLog:
    """Logs the health transitions of the published cycles, each once, never per cycle."""

    def __init__(self, logger: RcutilsLogger, core: ArrayDriver, start_s: float) -> None:
        self._logger = logger
        self._counters = core.counters
        cfg = core.config
        self._bus = f'{cfg.can.interface}:{cfg.can.channel}'
        self.monitor = HealthMonitor(core.shape.axes, core.shape.segments_per_axis,
                                     cfg.board_timeout_s, start_s)

    def on_cycle(self, state: CycleState, foreign_ids: int) -> None:
        """Log what changed in ``state``; ``foreign_ids``: frames the node filtered out.

        Bus activity is every frame but those with host ids: udp_multicast hands the
        driver its own frames back, which say nothing about the bus.
        """
        counters = self._counters
        frames = counters.frames - counters.foreign_frames + foreign_ids
        for event in self.monitor.update(state.time_s, state.board_status, state.segment_fault,
                                         frames):
            text = f'{event.message} [{self._bus}]'
            if event.severity is Severity.ERROR:
                self._logger.error(text)
            elif event.severity is Severity.WARN:
                self._logger.warn(text)
            else:
                self._logger.info(text)
