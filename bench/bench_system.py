"""The driver as a process against the sim process: CPU, latency, watchdog, stale, flood.

The installed ``sim`` and ``driver`` executables on udp_multicast (the system-test harness,
test/system/hand.py), the hand controller cycling all 12 tendons' goals every 2 s.

Figures:

- driver_cpu_pct_50hz: the driver process's CPU (all threads), % of one core, over
  CPU_WINDOW_S with 12 boards at 50 Hz, after WARMUP_S;
- driver_cpu_pct_50hz_transport: a bare python-can udp_multicast process in the driver's
  place (test/system/helpers/bare_transport.py) receiving the same traffic (the boards'
  3,600 frames/s and the echo of its own) and sending as many frames as the driver: the
  transport's share; the driver's own is the difference;
- driver_latency_p50_ms / driver_latency_p99_ms: the driver's own measure (/diagnostics,
  its last 2000 cycles, all inside the CPU window): last report frame of a cycle received
  -> the cycle's duty commands sent;
- driver_frames_received_per_s: what the driver's bus delivered (reports and its echo);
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
import time
from pathlib import Path

TEST = Path(__file__).resolve().parents[1] / 'test'
for _path in (TEST, TEST / 'system'):
    if str(_path) not in sys.path:
        sys.path.insert(0, str(_path))

import numpy as np  # noqa: E402
from flood import run_flood  # noqa: E402
from hand import AXES, SystemHand  # noqa: E402
from measure import CpuMeter, GoalCycler, stamp_s  # noqa: E402
from support import REPO, Proc  # noqa: E402
from ted_array_msgs.msg import ArrayState  # noqa: E402
from ted_array_msgs.srv import InjectFault  # noqa: E402

WARMUP_S = 10.0
CPU_WINDOW_S = 40.0          # >= the 2000 latencies the driver keeps (40 s at 50 Hz)
TRANSPORT_WINDOW_S = 20.0
KILLS = 5
SILENCES = 7
FLOOD_HZ = 36000.0
FLOOD_S = 20.0
BARE_TRANSPORT = REPO / 'test' / 'system' / 'helpers' / 'bare_transport.py'


def _load() -> str:
    return ' '.join(f'{v:.1f}' for v in os.getloadavg())


def cpu_and_latency() -> dict[str, float]:
    hand = SystemHand(sim={'truth_rate_hz': 10.0})
    try:
        hand.start()
        goals = GoalCycler(hand).start()
        time.sleep(WARMUP_S)
        pid = hand.driver.popen.pid
        diag0 = hand.diagnostic_values('CAN bus')
        cpu = CpuMeter(pid).start()
        time.sleep(CPU_WINDOW_S)
        driver_cpu = cpu.stop()
        time.sleep(1.1)
        diag = hand.diagnostic_values('CAN bus')
        goals.stop()
        frames_per_s = (int(diag['frames_received']) - int(diag0['frames_received'])) / (
            CPU_WINDOW_S + 1.1)
        print(f'   driver: CPU {driver_cpu:.1f}%, latency p50 {diag["latency_p50_ms"]} ms, '
              f'p99 {diag["latency_p99_ms"]} ms, {frames_per_s:.0f} frames/s received, '
              f'late cycles {int(diag["late_cycles"]) - int(diag0["late_cycles"])} '
              f'(load {_load()})', flush=True)
        # The transport alone, in the driver's place; the boards keep reporting (disabled).
        hand.driver.stop(signal.SIGINT)
        with Proc.python(str(BARE_TRANSPORT), hand.channel, str(TRANSPORT_WINDOW_S),
                         str(AXES)) as bare:
            finished = bare.wait(TRANSPORT_WINDOW_S + 30.0)
        bare_report = json.loads(finished.stdout)
        transport_cpu = 100.0 * bare_report['cpu_s'] / bare_report['elapsed_s']
        print(f'   bare transport: CPU {transport_cpu:.1f}%, '
              f'{bare_report["received"] / bare_report["elapsed_s"]:.0f} frames/s received, '
              f'{bare_report["sent"] / bare_report["elapsed_s"]:.0f} sent (load {_load()})',
              flush=True)
        return {
            'driver_cpu_pct_50hz': driver_cpu,
            'driver_cpu_pct_50hz_transport': transport_cpu,
            'driver_latency_p50_ms': float(diag['latency_p50_ms']),
            'driver_latency_p99_ms': float(diag['latency_p99_ms']),
            'driver_frames_received_per_s': frames_per_s,
        }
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
    figures.update(cpu_and_latency())
    figures.update(watchdog_and_stale())
    figures.update(flood())
    figures.update(flood_unfiltered())
    return figures
