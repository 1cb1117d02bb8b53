"""The flood run shared by test_flood.py and bench/bench_system.py.

The sim and the driver as processes, the hand controller cycling all 12 tendons' goals,
and a third process (helpers/can_flood.py) sending frames the protocol rejects at a paced
rate. Measured over the flood: what the flood achieved, what the driver counted, what the
kernel dropped for the driver's socket, the driver's CPU, the cycles, the faults seen and
the estimates' error against the sim's truth.

The boards' acceptance filters: on a real bus, a board's CAN controller drops in hardware
every frame whose id is not one of its host frames, so a babbling node costs the boards
nothing; the sim's python-can has no such filter and would pay ~15 us per flood frame, as
much as the driver, which on 2 cores starves the boards' emulation rather than testing the
driver. With ``board_filter`` (the default), the frames no board would accept are sent
from their own source address, which the sim's socket is told to drop
(measure.block_multicast_source); the frames in the boards' ids (14% of the flood) still
reach the emulated firmware, which rejects them. The driver receives the whole flood.

With ``priority``, the sim and the driver run at nice -5: what the test checks is how the
driver handles the flood, not how the machine's scheduler shares 2 cores with whatever
else runs (the sim stands for boards with processors of their own, and a hardware driver
is deployed with a raised priority). Without it (the benchmark), they compete with
everything else like any process.
"""

from __future__ import annotations

import json
import signal
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from hand import SystemHand, estimate_error_c
from helpers.can_flood import FILTERED_SOURCE
from measure import (
    CHANNEL_FAULTS,
    CpuMeter,
    Cycles,
    GoalCycler,
    block_multicast_source,
    cpu_seconds,
    cycles,
    raise_priority,
    stamp_s,
    udp_drops,
)
from support import REPO, Proc, wait_for
from ted_array_msgs.msg import ArrayState

HELPER = REPO / 'test' / 'system' / 'helpers' / 'can_flood.py'
#: The flood starts this long before the window, so that the window is all flood.
SETTLE_S = 1.0
#: After the flood: the driver has this long to recover, then the recovery window, s.
RECOVERY_S = 2.0
RECOVERED_WINDOW_S = 3.0
#: Segment faults only a board's own report can raise: set by a flood frame, had one been
#: taken for a report.
REPORTED_FAULTS = (ArrayState.SEGMENT_FAULT_SATURATED | ArrayState.SEGMENT_FAULT_OPEN
                   | ArrayState.SEGMENT_FAULT_OVER_CURRENT)


def unsafe(state: ArrayState) -> bool:
    """Whether ``state`` commands a TED of a board that is not ok (stale, faulted, off)."""
    duty = np.asarray(state.duty).reshape(state.axes, state.segments_per_axis)
    not_ok = np.asarray(state.board_status) != ArrayState.BOARD_OK
    return bool(np.any(duty[not_ok] != 0.0))


@dataclass(frozen=True)
class FloodResult:
    flood: dict[str, Any]          # the helper's report: sent, rate_hz, by_kind, ...
    counted: int                   # decode_errors the driver added
    dropped: int                   # datagrams the kernel dropped for the driver's socket
    driver_cpu_pct: float
    sim_cpu_pct: float
    flood_cpu_pct: float
    cycles: Cycles
    late_cycles: int
    states_not_ok: int
    states_faulted: int            # states with a CHANNEL_FAULTS bit set
    states_reported_faults: int    # states with a REPORTED_FAULTS bit set
    states_unsafe: int             # states driving a TED of a board not ok (see unsafe)
    recovered: Cycles              # the states of the recovery window after the flood
    recovered_not_ok: int          # ... with a board not ok or a channel fault
    rms_c: float
    worst_c: float
    before: dict[str, str]
    after: dict[str, str]
    alive: bool
    board_filter: bool
    prioritised: bool

    def summary(self) -> str:
        f, c = self.flood, self.cycles
        return (f'flood: {f["rate_hz"]:.0f} frames/s of {f["target_hz"]:.0f} for '
                f'{f["elapsed_s"]:.1f} s ({f["sent"]} frames, {f["to_boards"]} in the boards\' '
                f'ids{"" if self.board_filter else ", the sim unfiltered"}'
                f'{", sim and driver at nice -5" if self.prioritised else ""}); the driver '
                f'counted {self.counted}, the kernel dropped {self.dropped} for it; CPU driver '
                f'{self.driver_cpu_pct:.0f}%, sim {self.sim_cpu_pct:.0f}%, flood '
                f'{self.flood_cpu_pct:.0f}%; cycles {c.run} of {c.due:.0f} due '
                f'({c.missed:+.0f} missed), {self.late_cycles} late; states with a board '
                f'not ok {self.states_not_ok}, with a channel fault {self.states_faulted} '
                f'({self.states_reported_faults} reported by a board), driving a board not ok '
                f'{self.states_unsafe}; estimate RMS {self.rms_c:.2f} degC (max '
                f'{self.worst_c:.2f}); {RECOVERY_S:g} s after it: {self.recovered.run} cycles of '
                f'{self.recovered.due:.0f} due in {RECOVERED_WINDOW_S:g} s, states not ok '
                f'{self.recovered_not_ok}')


def run_flood(rate_hz: float, duration_s: float, seed: int = 0,
              board_filter: bool = True, priority: bool = False) -> FloodResult:
    """Flood a running system at ``rate_hz`` for ``duration_s``; measure (see module)."""
    hand = SystemHand(sim={'truth_rate_hz': 50.0})
    flood: Proc | None = None
    try:
        hand.start()
        prioritised = priority and all(
            raise_priority(p.popen.pid) for p in (hand.sim, hand.driver))
        if board_filter:
            assert block_multicast_source(hand.sim.popen.pid, hand.channel,
                                          FILTERED_SOURCE) == 1, 'no sim socket to filter'
        goals = GoalCycler(hand).start()
        time.sleep(2.0)
        before = hand.diagnostic_values('CAN bus')
        driver_pid, sim_pid = hand.driver.popen.pid, hand.sim.popen.pid
        flood = Proc.python(str(HELPER), hand.channel, str(rate_hz), str(duration_s),
                            '--seed', str(seed))
        assert wait_for(lambda: 'flooding' in flood.output()[1], 30.0), flood.output()
        started = time.time()
        drops0 = udp_drops(driver_pid)
        time.sleep(SETTLE_S)
        cpus = [CpuMeter(pid).start() for pid in (driver_pid, sim_pid)]
        flood_cpu0 = cpu_seconds(flood.popen.pid)
        window_start = time.time()
        # The flood's own end: its CPU is read just before it exits.
        while time.time() < started + duration_s - 0.3:
            time.sleep(0.1)
        driver_cpu, sim_cpu = cpus[0].stop(), cpus[1].stop()
        flood_cpu = 100.0 * (cpu_seconds(flood.popen.pid) - flood_cpu0) / (
            time.time() - window_start)
        window_end = time.time()
        report = json.loads(flood.wait(60.0).stdout)
        recovery_start = time.time() + RECOVERY_S       # from the flood's exit
        dropped = udp_drops(driver_pid) - drops0
        time.sleep(2.2)                      # two /diagnostics periods after the flood
        after = hand.diagnostic_values('CAN bus')
        time.sleep(max(0.0, recovery_start + RECOVERED_WINDOW_S + 0.5 - time.time()))
        goals.stop()
        flooded = [s for s in hand.states_since(window_start)
                   if stamp_s(s) <= window_end]
        recovered = [s for s in hand.states_since(recovery_start)
                     if recovery_start <= stamp_s(s) <= recovery_start + RECOVERED_WINDOW_S]
        rms, worst = estimate_error_c(hand, window_start)
        return FloodResult(
            flood=report, counted=int(after['decode_errors']) - int(before['decode_errors']),
            dropped=dropped, driver_cpu_pct=driver_cpu, sim_cpu_pct=sim_cpu,
            flood_cpu_pct=flood_cpu,
            cycles=cycles([(s.cycle, stamp_s(s)) for s in flooded]),
            late_cycles=late_between(hand, window_start, window_end),
            states_not_ok=sum(any(b != ArrayState.BOARD_OK for b in s.board_status)
                              for s in flooded),
            states_faulted=sum(bool(np.any(np.asarray(s.segment_fault) & CHANNEL_FAULTS))
                               for s in flooded),
            states_reported_faults=sum(
                bool(np.any(np.asarray(s.segment_fault) & REPORTED_FAULTS)) for s in flooded),
            states_unsafe=sum(unsafe(s) for s in flooded),
            recovered=cycles([(s.cycle, stamp_s(s)) for s in recovered]),
            recovered_not_ok=sum(
                any(b != ArrayState.BOARD_OK for b in s.board_status)
                or bool(np.any(np.asarray(s.segment_fault) & CHANNEL_FAULTS))
                for s in recovered),
            rms_c=rms, worst_c=worst, before=before, after=after,
            alive=hand.driver.alive() and hand.sim.alive(), board_filter=board_filter,
            prioritised=prioritised)
    finally:
        if flood is not None and flood.alive():          # interrupted: stop it now
            flood.stop(signal.SIGINT)
        hand.close()


def late_between(hand: SystemHand, t0: float, t1: float) -> int:
    """late_cycles the driver added between the /diagnostics nearest to t0 and to t1."""
    values = []
    for array in hand.seen.diagnostics:
        t = array.header.stamp.sec + 1e-9 * array.header.stamp.nanosec
        for status in array.status:
            if status.name.endswith('CAN bus'):
                late = {kv.key: kv.value for kv in status.values}['late_cycles']
                values.append((t, int(late)))
    inside = [late for t, late in values if t0 <= t <= t1 + 1.0]
    before = [late for t, late in values if t < t0]
    if not inside:
        return 0
    return inside[-1] - (before[-1] if before else inside[0])
