"""A babbling node on the bus: a flood of malformed and foreign frames at 10x the bus rate.

A separate process (test/system/helpers/can_flood.py) sends, at 36,000 frames/s (ten times
the boards' ~3,650), frames the protocol rejects: unknown and extended ids, our ids with a
wrong length or invalid content, CAN FD, remote and error frames, while the hand
controller keeps changing all 12 tendons' goals. The boards' hardware acceptance filters
are emulated on the sim's socket (see test/system/flood.py): the driver gets the whole
flood, the emulated firmware the 14% of it in the boards' ids. The sim and the driver run
at nice -5 (see flood.py).

What the test holds is what must be true at any flood, whether or not the host can read
all of it:

- the driver lives, and counts every flood frame that reached it as a decode error: none
  of them is taken for a report or a command (no board-reported channel fault appears, no
  receive error, no reopen);
- it fails safe: no state drives a TED of a board it does not report ok (frames it could
  not read leave that board stale, and its outputs off);
- it recovers: RECOVERY_S after the flood, the boards are ok (at most RECOVERED_NOT_OK of
  the states with a board not ok or a channel fault, as in the soak) and the cycles run on
  time, every one published.

Whether the cycles also stay on time during the flood depends on the machine, not on the
driver's logic: python-can's udp_multicast costs 16 us a frame on the machine the budgets
were first set on and 55-60 us on the 2-core machines CI runs on today (a pure-Python loop
there runs 4-5x slower), where 40,000 frames/s would take two cores before the driver does
anything. Then the kernel drops frames for the driver's socket, boards go stale, and cycles
are lost; the receive buffer is kept small (ted_array_driver/io/can_link.py) so that what
the driver does read is fresh. bench_system's flood_* figures measure that part: frames
dropped, cycles missed and late, the estimate error.

TED_FLOOD_HZ overrides the rate.
"""

from __future__ import annotations

import os

import pytest
from flood import RECOVERED_WINDOW_S, run_flood

pytestmark = pytest.mark.system

#: Ten times the boards' own ~3,650 frames/s.
FLOOD_HZ = float(os.environ.get('TED_FLOOD_HZ', '36000'))
FLOOD_S = 15.0
#: After the flood, cycles that may be missing, per cycle due.
MISSED_BUDGET = 0.10
#: After the flood, states with a board not ok or a channel fault, per state.
RECOVERED_NOT_OK = 0.02
#: The flood must reach this share of its rate, or the test would not be testing a flood.
RATE_FLOOR = 0.5


def test_a_flood_of_malformed_and_foreign_frames_is_counted_and_ignored() -> None:
    result = run_flood(FLOOD_HZ, FLOOD_S, priority=True)
    print('\n' + result.summary())
    flood, after = result.flood, result.after
    assert result.alive
    assert flood['rate_hz'] >= RATE_FLOOR * FLOOD_HZ, flood
    # Every flood frame that reached the driver was counted, and only those: none of them
    # decodes, so none can have been taken for a report or a command.
    assert flood['sent'] - result.dropped <= result.counted <= flood['sent'], (flood, after)
    assert result.before['decode_errors'] == '0', result.before
    assert after['receive_errors'] == '0' and after['bus_reopens'] == '0', after
    assert result.states_reported_faults == 0, result.summary()
    # Safe while flooded, whatever it could read.
    assert result.cycles.published > 0, result.cycles
    assert result.states_unsafe == 0, result.summary()
    # Back to normal once the flood is over.
    r = result.recovered
    assert r.due >= 0.9 * 50.0 * RECOVERED_WINDOW_S, r
    assert result.recovered_not_ok <= RECOVERED_NOT_OK * r.published, result.summary()
    assert r.missed <= MISSED_BUDGET * r.due and r.gaps == 0, r
