"""The driver as a process against the sim process: CPU, latency, timing on the bus, faults.

The installed ``sim`` and ``driver`` executables on udp_multicast (the system-test harness,
test/system/hand.py), the hand controller cycling all 12 tendons' goals every 2 s, and a
listener on the bus in a process of its own (test/system/helpers/bus_listener.py, analysed
by test/system/bus_timing.py): what the boards see, not what the driver says.

Figures, for 12 boards at 50 Hz (``_50hz``) and for the CAN FD profile, reports and
estimation at 200 Hz (``_200hz_fd``), each over RUN_S after WARMUP_S:

- driver_cpu_pct: the driver process's CPU (all threads), % of one core;
- driver_cpu_pct_transport: a bare python-can udp_multicast process in the driver's place
  (test/system/helpers/bare_transport.py) receiving the same traffic (the boards' frames
  and the echo of its own) and sending as many frames as the driver, in the same run; the
  ratio driver / transport is driver_cpu_ratio;
- driver_latency_p50_ms / _p99_ms (at 50 Hz without a suffix): the driver's own measure
  (/diagnostics, its last 2000 cycles): kernel receive time of a cycle's last report
  frame -> its duty commands sent;
  bus_latency_p50_ms / _p99_ms: the same seen by the listener (last report frame of a
  cycle -> first duty command after it), bus_cycles_without_command: cycles it saw no
  command for (skipped);
- late_cycles: cycles the driver closed with a report missing (/diagnostics);
- duty_cmds_per_window_max: the most duty commands one board received between two of its
  reports (1 = never a replayed command);
- host_silence_max_ms: the longest gap between consecutive host frames on the bus;
- driver_frames_received_per_s: what the driver's bus delivered (reports and its echo).

driver_starts_*: the sim running, the driver started DRIVER_STARTS times and stopped after
START_RUN_S each: host_silence_max_ms over the starts (from its first host frame to the stop;
the boards' watchdog trips at 80 ms), duty_cmds_per_window_max. host_silence_max_ms and
duty_cmds_per_window_max without a suffix: the largest over the runs and the starts.

And faults:

- watchdog_off_ms_after_driver_kill: SIGKILL the driver while segments heat; time until
  the sim's applied duty (truth at 200 Hz, stamped by the sim) is zero on every segment;
  median of KILLS (the boards' watchdog is 100 ms after the last host frame);
- stale_detect_ms: FAULT_SILENT injected on a board; time from the inject_fault request to
  the stamp of the first ArrayState reporting it BOARD_STALE; median of SILENCES
  (board_timeout_s is 100 ms);
- flood_*: a flood of rejected frames at FLOOD_HZ (10x the bus rate, see test_flood.py)
  for FLOOD_S: the rate achieved (flood_rate_hz), the share of the flood's frames the
  driver counted (flood_counted_fraction) and the kernel dropped for its socket
  (flood_dropped_fraction), missed and late cycles per 1000 due, the driver's CPU, the
  estimate error; with the boards' acceptance filters emulated on the sim's socket
  (test/system/flood.py). flood_unfiltered_*: the same flood with the sim receiving all
  of it as well (python-can has no id filter in the kernel), which is what 2 cores
  cannot carry: the sim's time rate (1.0 = real time) and the missed cycles per 1000.

Run: ``scripts/in_netns.sh python -m bench bench_system`` (needs the netns: udp_multicast).
On a 2-core machine every figure depends on what else runs: the load average during the
run is printed with the figures.
"""

from __future__ import annotations

import json
import os
import signal
import statistics
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

TEST = Path(__file__).resolve().parents[1] / 'test'
for _path in (TEST, TEST / 'system'):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import numpy as np  # noqa: E402
from bus_timing import (  # noqa: E402
    BusRecord,
    cycle_latencies_s,
    duty_commands_per_window,
    host_silence_max_s,
)
from flood import run_flood  # noqa: E402
from hand import AXES, SystemHand  # noqa: E402
from measure import CpuMeter, GoalCycler, stamp_s  # noqa: E402
from support import REPO, Proc, wait_for  # noqa: E402
from ted_array_msgs.msg import ArrayState  # noqa: E402
from ted_array_msgs.srv import InjectFault  # noqa: E402

WARMUP_S = 10.0
RUN_S = 60.0                 # >= the 2000 latencies the driver keeps (40 s at 50 Hz)
TRANSPORT_WINDOW_S = 20.0
DRIVER_STARTS = 20
START_RUN_S = 5.0
KILLS = 5
SILENCES = 7
FLOOD_HZ = 36000.0
FLOOD_S = 20.0
HELPERS = REPO / 'test' / 'system' / 'helpers'
FD = {'can_fd': True, 'estimation_rate_hz': 200.0}


def _load() -> str:
    return ' '.join(f'{v:.1f}' for v in os.getloadavg())


class Listener:
    """The bus listener process; ``record()`` stops it and returns what it received."""

    def __init__(self, channel: str, folder: Path) -> None:
        self.path = folder / f'bus_{time.monotonic_ns()}.npz'
        self.proc = Proc.python(str(HELPERS / 'bus_listener.py'), channel, str(self.path))
        assert wait_for(lambda: 'listening' in self.proc.output()[1], 30.0), self.proc.output()
        self.summary: dict[str, int] = {}

    def record(self) -> BusRecord:
        finished = self.proc.stop(signal.SIGINT, timeout_s=120.0)
        assert finished.returncode == 0, finished.stderr[-2000:]
        self.summary = json.loads(finished.stdout)
        return BusRecord.load(self.path)


@contextmanager
def _listening(hand: SystemHand) -> Iterator[Listener]:
    with tempfile.TemporaryDirectory(prefix='bench_bus_') as tmp:
        listener = Listener(hand.channel, Path(tmp))
        try:
            yield listener
        finally:
            if listener.proc.alive():
                listener.proc.stop(signal.SIGINT)


def _bus_figures(record: BusRecord, windows: list[tuple[float, float]],
                 suffix: str) -> dict[str, float]:
    per_window = duty_commands_per_window(record, AXES)
    figures = {
        f'host_silence_max_ms{suffix}': 1e3 * host_silence_max_s(record, windows),
        f'duty_cmds_per_window_max{suffix}': float(per_window.max(initial=0)),
    }
    return figures


def cpu_and_latency(fd: bool) -> dict[str, float]:
    """The driver's CPU beside the bare transport's, its latency and its timing on the bus."""
    suffix = '_200hz_fd' if fd else '_50hz'
    lat = '_200hz_fd' if fd else ''       # the 50 Hz latency figures keep their old names
    hand = SystemHand(driver=FD if fd else None, sim={'truth_rate_hz': 10.0, 'can_fd': fd})
    try:
        hand.start()
        with _listening(hand) as listener:
            goals = GoalCycler(hand).start()
            time.sleep(WARMUP_S)
            assert hand.driver is not None
            pid = hand.driver.popen.pid
            diag0 = hand.diagnostic_values('CAN bus')
            window_start = time.time()
            cpu = CpuMeter(pid).start()
            time.sleep(RUN_S)
            driver_cpu = cpu.stop()
            window_end = time.time()
            time.sleep(1.1)
            diag = hand.diagnostic_values('CAN bus')
            goals.stop()
            # The transport alone, in the driver's place; the boards keep reporting.
            hand.driver.stop(signal.SIGINT)
            args = [hand.channel, str(TRANSPORT_WINDOW_S), str(AXES)] + (['--fd'] if fd else [])
            with Proc.python(str(HELPERS / 'bare_transport.py'), *args) as bare:
                finished = bare.wait(TRANSPORT_WINDOW_S + 30.0)
            record = listener.record().between(window_start, window_end)
        bare_report = json.loads(finished.stdout)
        transport_cpu = 100.0 * bare_report['cpu_s'] / bare_report['elapsed_s']
        frames_per_s = (int(diag['frames_received']) - int(diag0['frames_received'])) / (
            RUN_S + 1.1)
        late = int(diag['late_cycles']) - int(diag0['late_cycles'])
        latencies, uncommanded = cycle_latencies_s(record)
        figures = {
            f'driver_cpu_pct{suffix}': driver_cpu,
            f'driver_cpu_pct{suffix}_transport': transport_cpu,
            f'driver_cpu_ratio{suffix}': driver_cpu / transport_cpu,
            f'driver_latency_p50_ms{lat}': float(diag['latency_p50_ms']),
            f'driver_latency_p99_ms{lat}': float(diag['latency_p99_ms']),
            f'bus_latency_p50_ms{suffix}': 1e3 * float(np.percentile(latencies, 50)),
            f'bus_latency_p99_ms{suffix}': 1e3 * float(np.percentile(latencies, 99)),
            f'bus_cycles_without_command{suffix}': float(uncommanded),
            f'late_cycles{suffix}': float(late),
            f'driver_frames_received_per_s{lat}': frames_per_s,
            **_bus_figures(record, [(window_start, window_end)], suffix),
        }
        print(f'   driver{suffix}: CPU {driver_cpu:.1f}% (bare transport '
              f'{transport_cpu:.1f}%, ratio {driver_cpu / transport_cpu:.2f}); latency p50 '
              f'{diag["latency_p50_ms"]} ms, p99 {diag["latency_p99_ms"]} ms (on the bus '
              f'{figures[f"bus_latency_p50_ms{suffix}"]:.2f} / '
              f'{figures[f"bus_latency_p99_ms{suffix}"]:.2f} ms, {uncommanded} cycles without '
              f'a command); {frames_per_s:.0f} frames/s received, {late} late cycles; host '
              f'silence max {figures[f"host_silence_max_ms{suffix}"]:.1f} ms, duty commands '
              f'per window max {figures[f"duty_cmds_per_window_max{suffix}"]:.0f}; listener '
              f'{listener.summary} (load {_load()})', flush=True)
        return figures
    finally:
        hand.close()


def driver_starts() -> dict[str, float]:
    """Start the driver DRIVER_STARTS times against a running sim; its frames on the bus."""
    hand = SystemHand()
    try:
        hand.start_sim()
        with _listening(hand) as listener:
            windows = []
            for _ in range(DRIVER_STARTS):
                started = time.time()
                hand.start_driver()
                hand.wait_state(lambda s: s.cycle > 10 and all(
                    b == ArrayState.BOARD_OK for b in s.board_status), 30.0, 'every board ok',
                    since=started)
                time.sleep(max(0.0, started + START_RUN_S - time.time()))
                stopped = time.time()
                assert hand.driver is not None
                hand.driver.stop(signal.SIGINT)
                windows.append((started, stopped))
            record = listener.record()
        # From each start's first host frame (the process needs a second or two to get there).
        host = record.time_s[record.host]
        windows = [(float(host[np.searchsorted(host, t0)]), t1) for t0, t1 in windows]
        figures = _bus_figures(record, windows, '')
        gaps = [1e3 * host_silence_max_s(record, [w]) for w in windows]
        print(f'   {DRIVER_STARTS} driver starts: host silence max per start '
              f'{", ".join(f"{g:.0f}" for g in gaps)} ms; duty commands per window max '
              f'{figures["duty_cmds_per_window_max"]:.0f} (load {_load()})', flush=True)
        return {f'driver_starts_{k}': v for k, v in figures.items()}
    finally:
        hand.close()


def _heating(hand: SystemHand, since: float) -> bool:
    truths = hand.truths_since(since)
    return bool(truths) and bool(np.count_nonzero(np.asarray(truths[-1].applied_duty)) >= 12)


def watchdog_and_stale() -> dict[str, float]:
    hand = SystemHand(sim={'truth_rate_hz': 200.0})
    try:
        hand.start()
        off_ms = []
        for _ in range(KILLS):
            hand.set_goals(list(range(AXES)), [8] * AXES)
            deadline = time.monotonic() + 30.0
            while not _heating(hand, time.time() - 0.05):
                assert time.monotonic() < deadline, 'no segment heats'
                time.sleep(0.05)
            killed_at = hand.kill(hand.driver)
            time.sleep(0.4)
            off = next((stamp_s(t) for t in hand.truths_since(killed_at - 0.05)
                        if stamp_s(t) >= killed_at and not np.any(np.asarray(t.applied_duty))),
                       None)
            assert off is not None, 'outputs still on 0.4 s after the kill'
            off_ms.append(1e3 * (off - killed_at))
            restarted = time.time()
            hand.start_driver()
            hand.wait_state(lambda s: s.cycle > 25 and all(
                b == ArrayState.BOARD_OK for b in s.board_status), 30.0, 'driver back',
                since=restarted)
        print(f'   watchdog off after SIGKILL: {", ".join(f"{v:.0f}" for v in off_ms)} ms',
              flush=True)
        stale_ms = []
        for k in range(SILENCES):
            axis = (3 * k + 1) % AXES
            hand.wait_state(lambda s: all(b == ArrayState.BOARD_OK for b in s.board_status),
                            10.0, 'every board ok')
            asked = time.time()
            hand.inject(InjectFault.Request.FAULT_SILENT, axis=axis, duration_s=0.6)
            state = hand.wait_state(lambda s, a=axis: s.board_status[a] ==
                                    ArrayState.BOARD_STALE, 5.0, 'stale', since=asked)
            first = next(s for s in hand.states_since(asked)
                         if s.board_status[axis] == ArrayState.BOARD_STALE)
            assert first.cycle <= state.cycle
            stale_ms.append(1e3 * (stamp_s(first) - asked))
            time.sleep(1.0)
        print(f'   stale detected after: {", ".join(f"{v:.0f}" for v in stale_ms)} ms '
              f'(load {_load()})', flush=True)
        return {'watchdog_off_ms_after_driver_kill': statistics.median(off_ms),
                'stale_detect_ms': statistics.median(stale_ms)}
    finally:
        hand.close()


def flood() -> dict[str, float]:
    result = run_flood(FLOOD_HZ, FLOOD_S)
    print(f'   {result.summary()} (load {_load()})', flush=True)
    sent = result.flood['sent']
    c = result.cycles
    return {
        'flood_rate_hz': result.flood['rate_hz'],
        'flood_counted_fraction': result.counted / sent,
        'flood_dropped_fraction': result.dropped / sent,
        'flood_missed_cycles_per_1000': 1e3 * c.missed / c.due,
        'flood_late_cycles_per_1000': 1e3 * result.late_cycles / max(c.run, 1),
        'flood_driver_cpu_pct': result.driver_cpu_pct,
        'flood_sim_cpu_pct': result.sim_cpu_pct,
        'flood_estimate_rms_c': result.rms_c,
    }


def flood_unfiltered() -> dict[str, float]:
    result = run_flood(FLOOD_HZ, FLOOD_S, board_filter=False)
    print(f'   {result.summary()} (load {_load()})', flush=True)
    c = result.cycles
    return {
        'flood_unfiltered_rate_hz': result.flood['rate_hz'],
        'flood_unfiltered_missed_cycles_per_1000': 1e3 * c.missed / c.due,
        'flood_unfiltered_states_not_ok_fraction': result.states_not_ok / max(c.published, 1),
        'flood_unfiltered_sim_cpu_pct': result.sim_cpu_pct,
    }


def run() -> dict[str, float]:
    print(f'   load average before: {_load()}', flush=True)
    figures: dict[str, float] = {}
    figures.update(cpu_and_latency(fd=False))
    figures.update(cpu_and_latency(fd=True))
    figures.update(driver_starts())
    # Over the 60 s runs and the starts together: the acceptance figures.
    for name in ('host_silence_max_ms', 'duty_cmds_per_window_max'):
        figures[name] = max(v for k, v in figures.items() if k.startswith(name)
                            or k.startswith(f'driver_starts_{name}'))
    figures.update(watchdog_and_stale())
    figures.update(flood())
    figures.update(flood_unfiltered())
    return figures
