"""A babbling node on the bus: a flood of malformed and foreign frames at 10x the bus rate.

A separate process (test/system/helpers/can_flood.py) sends, at 36,000 frames/s (ten times
the boards' ~3,650), frames the protocol rejects: unknown and extended ids, our ids with a
wrong length or invalid content, CAN FD, remote and error frames, while the hand
controller keeps changing all 12 tendons' goals. The driver must count every one it
receives as a decode error, let none of them touch a reading or a board, and keep its
control cycles on time. The boards' hardware acceptance filters are emulated on the sim's
socket (see test/system/flood.py): the driver gets the whole flood, the emulated firmware
the 14% of it in the boards' ids. The sim and the driver run at nice -5 (see flood.py): the
test is about the driver and the flood, not about sharing 2 cores with other work.

Budgets, loose (a 2-core machine shared by the sim, the flood, the probe and whatever else
runs; bench_system's flood_* figures are the measurement), over the flood's window:

- missed cycles (elapsed x 50 Hz from the states' stamps, minus the cycle counter's
  advance) at most MISSED_BUDGET of those due; late cycles (closed at the deadline with a
  board's report missing) at most LATE_BUDGET of those run;
- states with a board not ok, or with a channel fault, at most NOT_OK_BUDGET of them (a
  board goes stale when >100 ms of its reports are lost);
- estimate RMS error against the sim's truth at most RMS_BOUND_C.

Why budgets of 5-10%: python-can's udp_multicast costs ~16 us a frame (select, recvmsg,
unpack), so 40,000 frames/s take 60-65% of a core before the driver does anything, and the
same run measures 70-89% of a core for the driver from one run to the next on this 2-core
machine. When it gets less than that, the kernel drops frames for its socket (0-10% of them
in the runs measured): cycles then close with reports missing, and a few are lost. The
receive buffer is kept small (ted_array_driver/io/can_link.py) so that what the driver does read
is fresh: with 8 MB of buffer the same overload showed as 200 ms of backlog and an estimate
error of 5-8 degC RMS against the truth instead of frames lost. Where the kernel dropped
nothing, no cycle was missed or late (bench_system's flood_* figures).

TED_FLOOD_HZ overrides the rate.
"""

from __future__ import annotations

import os

import pytest
from flood import run_flood

pytestmark = pytest.mark.system

#: Ten times the boards' own ~3,650 frames/s.
FLOOD_HZ = float(os.environ.get('TED_FLOOD_HZ', '36000'))
FLOOD_S = 15.0
MISSED_BUDGET = 0.10
LATE_BUDGET = 0.10
NOT_OK_BUDGET = 0.05
#: degC RMS: the bound for a link that loses 10% of the frames (test_faults.py).
RMS_BOUND_C = 2.0
#: The flood must reach this share of its rate, or the test would not be testing a flood.
RATE_FLOOR = 0.5


def test_a_flood_of_malformed_and_foreign_frames_is_counted_and_ignored() -> None:
    result = run_flood(FLOOD_HZ, FLOOD_S, priority=True)
    print('\n' + result.summary())
    flood, after, c = result.flood, result.after, result.cycles
    assert result.alive
    assert flood['rate_hz'] >= RATE_FLOOR * FLOOD_HZ, flood
    # Every flood frame that reached the driver was counted, and only those: none of them
    # decodes, so none can have been taken for a report or a command.
    assert flood['sent'] - result.dropped <= result.counted <= flood['sent'], (flood, after)
    assert result.before['decode_errors'] == '0', result.before
    assert after['receive_errors'] == '0' and after['bus_reopens'] == '0', after
    # Ignored: the boards ok, no channel fault, estimates as good as on a lossy link.
    assert result.states_not_ok <= NOT_OK_BUDGET * c.published, result.states_not_ok
    assert result.states_faulted <= NOT_OK_BUDGET * c.published, result.states_faulted
    assert result.rms_c <= RMS_BOUND_C
    # On time, and every cycle published.
    assert c.missed <= MISSED_BUDGET * c.due, c
    assert result.late_cycles <= LATE_BUDGET * c.run, result.late_cycles
    assert c.gaps == 0, c
