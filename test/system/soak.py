"""The soak run shared by test_soak.py and bench/bench_soak.py.

The sim and the driver as processes, the hand controller cycling all 12 tendons' goals,
the project's ``record`` executable recording ``readings`` and ``state`` for the whole run;
the driver's RSS sampled every few seconds. The probe keeps a compact record of every
state (cycle number, stamp, boards ok, any fault) and only the last few whole messages, so
that a 10-minute run does not fill the test process with 30,000 ArrayStates.
"""

from __future__ import annotations

import re
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from hand import SystemHand
from measure import (
    CHANNEL_FAULTS,
    CpuMeter,
    Cycles,
    GoalCycler,
    cycles,
    raise_priority,
    rss_mb,
    stamp_s,
)
from support import Finished, Proc, wait_for
from ted_array_msgs.msg import ArrayState, SimTruth

from ted_array_driver.io.bags import read_messages

#: RSS is compared with its value at the end of the warm-up, s.
WARMUP_S = 15.0
RSS_PERIOD_S = 5.0
#: Whole messages the probe keeps (for wait_state and the last state).
KEEP = 200


class Seen(NamedTuple):
    cycle: int
    stamp_s: float
    boards_ok: bool
    faulted: bool


class LightHand(SystemHand):
    """A SystemHand whose probe keeps every state's summary and only the last messages."""

    def __init__(self, **kwargs: Any) -> None:
        self.summaries: list[Seen] = []
        self.sim_times: list[tuple[float, float]] = []    # every truth's (stamp, sim time)
        super().__init__(**kwargs)

    def _on_state(self, msg: ArrayState) -> None:
        summary = Seen(msg.cycle, stamp_s(msg),
                       all(b == ArrayState.BOARD_OK for b in msg.board_status),
                       bool(np.any(np.asarray(msg.segment_fault) & CHANNEL_FAULTS)))
        with self._lock:
            self.summaries.append(summary)
            states = self.seen.states
            states.append((time.time(), msg))
            if len(states) > 5 * KEEP:
                del states[:-KEEP]

    def _on_truth(self, msg: SimTruth) -> None:
        with self._lock:
            self.sim_times.append((stamp_s(msg), msg.sim_time_s))
            truths = self.seen.truths
            truths.append((time.time(), msg))
            if len(truths) > 5 * KEEP:
                del truths[:-KEEP]

    def summaries_between(self, t0: float, t1: float) -> list[Seen]:
        with self._lock:
            return [s for s in self.summaries if t0 <= s.stamp_s <= t1]

    def sim_elapsed_s(self, summaries: list[Seen]) -> float | None:
        """Simulated time between the first and the last of ``summaries`` (their stamps
        mapped through the truths' wall stamps and sim times), None without two truths."""
        with self._lock:
            anchors = np.array(self.sim_times)
        if len(anchors) < 2 or len(summaries) < 2:
            return None
        t0, t1 = np.interp([summaries[0].stamp_s, summaries[-1].stamp_s],
                           anchors[:, 0], anchors[:, 1])
        return float(t1 - t0)


@dataclass(frozen=True)
class BagTopic:
    """One topic of the bag: messages, distinct cycles, their range."""

    count: int
    distinct: int
    first: int
    last: int

    @property
    def lost(self) -> int:
        """Cycles within the bag's range that are not in it."""
        return self.last - self.first + 1 - self.distinct if self.count else 0


@dataclass
class SoakResult:
    duration_s: float
    cycles: Cycles
    late_cycles: int
    states_not_ok: int
    states_faulted: int
    rss_mb: list[tuple[float, float]]
    driver_cpu_pct: float
    bag: dict[str, BagTopic]
    recording_cycles: tuple[int, int]     # the probe's newest cycle at record start / stop
    recorder: Finished
    driver: Finished | None = None
    goals_published: int = 0
    notes: list[str] = field(default_factory=list)

    @property
    def rss_growth_mb(self) -> float:
        """Largest RSS after the warm-up minus the RSS at its end, MB."""
        values = [mb for _, mb in self.rss_mb]
        return max(values) - values[0] if values else float('nan')

    @property
    def bag_lost(self) -> int:
        return sum(t.lost for t in self.bag.values())

    def summary(self) -> str:
        c = self.cycles
        rss = ', '.join(f'{mb:.1f}' for _, mb in self.rss_mb[::max(1, len(self.rss_mb) // 8)])
        bag = '; '.join(f'{k}: {t.count} msgs, cycles {t.first}..{t.last}, {t.lost} lost'
                        for k, t in self.bag.items())
        return (f'soak {self.duration_s:.0f} s: cycles {c.run} of {c.due:.0f} due '
                f'({c.missed:+.0f} missed, {c.gaps} not received by the probe), '
                f'{self.late_cycles} late; states with a board not ok {self.states_not_ok}, '
                f'with a channel fault {self.states_faulted}; driver RSS after warm-up '
                f'[{rss}] MB, growth {self.rss_growth_mb:.2f} MB; driver CPU '
                f'{self.driver_cpu_pct:.0f}%; bag: {bag} (recording from cycle '
                f'{self.recording_cycles[0]} to {self.recording_cycles[1]})'
                + ''.join(f'; {note}' for note in self.notes))


def read_bag(path: Path) -> dict[str, BagTopic]:
    found: dict[str, list[int]] = {'/readings': [], '/state': []}
    for message in read_messages(path, list(found)):
        found[message.topic].append(int(message.message.cycle))
    return {topic: BagTopic(len(c), len(set(c)), min(c, default=0), max(c, default=-1))
            for topic, c in found.items()}


def run_soak(duration_s: float, bag: Path, warmup_s: float = WARMUP_S,
             priority: bool = False) -> SoakResult:
    """Run the soak for ``duration_s`` (warm-up included); the bag goes to ``bag``.

    With ``priority``, the sim and the driver run at nice -5, as in the flood test (see
    flood.py): the soak holds the driver's cycles, memory and bag, not how the scheduler
    shares 2 cores between them, the recorder and the probe.
    """
    hand = LightHand(sim={'truth_rate_hz': 10.0})
    driver_finished = None
    recorder: Proc | None = None
    notes: list[str] = []
    try:
        hand.start()
        if priority and not all(raise_priority(p.popen.pid) for p in (hand.sim, hand.driver)):
            notes.append('the sim and the driver at normal priority (nice -5 not permitted)')
        recorder = Proc.python('-m', 'ted_array_driver.tools.record', '-o', str(bag),
                               'readings', 'state')
        assert wait_for(lambda: 'recording' in recorder.output()[1], 30.0), recorder.output()
        started = time.time()
        first_recorded = hand.last_state().cycle
        goals = GoalCycler(hand).start()
        # /diagnostics comes once a second: the first may not be in yet.
        assert wait_for(lambda: 'late_cycles' in hand.diagnostic_values('CAN bus'), 10.0)
        diag0 = hand.diagnostic_values('CAN bus')
        pid = hand.driver.popen.pid
        time.sleep(warmup_s)
        cpu = CpuMeter(pid).start()
        samples = [(time.time() - started, rss_mb(pid))]
        end = started + duration_s
        while time.time() < end:
            time.sleep(min(RSS_PERIOD_S, max(0.0, end - time.time())))
            samples.append((time.time() - started, rss_mb(pid)))
        driver_cpu = cpu.stop()
        ended = time.time()
        goals.stop()
        last_recorded = hand.last_state().cycle
        recorder_finished = recorder.stop(signal.SIGINT, timeout_s=60.0)
        time.sleep(1.2)
        diag1 = hand.diagnostic_values('CAN bus')
        summaries = hand.summaries_between(started, ended)
        if hand.driver is not None and hand.driver.alive():
            driver_finished = hand.driver.stop(signal.SIGINT)
        # Cycles are due at the boards' pace: the sim's, which stands for them. A pause of
        # the whole machine (fresh29: the VM stopped 6.6 s for a snapshot, the kernel's
        # "crng reseeded due to virtual machine fork" at that second) made none due, nor
        # does a sim descheduled and letting the time go (pacing.py); the driver stalled
        # while the sim runs still misses them, and its boards go stale.
        sim_s = hand.sim_elapsed_s(summaries)
        cycle_account = cycles([(s.cycle, s.stamp_s) for s in summaries], sim_s)
        if sim_s is not None and cycle_account.elapsed_s < 0.98 * (
                summaries[-1].stamp_s - summaries[0].stamp_s):
            notes.append(f'the sim ran {sim_s:.1f} s of the '
                         f'{summaries[-1].stamp_s - summaries[0].stamp_s:.1f} s: cycles '
                         f'due counted on its clock')
        return SoakResult(
            duration_s=ended - started, cycles=cycle_account,
            late_cycles=int(diag1['late_cycles']) - int(diag0['late_cycles']),
            states_not_ok=sum(not s.boards_ok for s in summaries),
            states_faulted=sum(s.faulted for s in summaries),
            rss_mb=samples, driver_cpu_pct=driver_cpu,
            bag=read_bag(bag) if recorder_finished.returncode == 0 else {},
            recording_cycles=(first_recorded, last_recorded),
            recorder=recorder_finished, driver=driver_finished,
            goals_published=goals.published, notes=notes)
    finally:
        if recorder is not None and recorder.alive():   # interrupted (e.g. a timeout)
            recorder.stop(signal.SIGINT, timeout_s=30.0)
        hand.close()


def recorder_counts(finished: Finished) -> dict[str, tuple[int, int]]:
    """Received and written counts per topic from the recorder's summary."""
    return {m[1]: (int(m[2]), int(m[3])) for m in re.finditer(
        r'^\s+(/\S+)\s+(\d+)\s+(\d+)\s', finished.stdout, re.MULTILINE)}
