"""Soak: the hand controller cycling all 12 tendons for minutes, a bag recorded throughout.

`make test` runs it for TED_SOAK_S = 60 s. The full 10 minutes:

    TED_SOAK_S=600 scripts/in_netns.sh python -m pytest test/system/test_soak.py -s

(bench_soak measures the same run and writes the figures to bench/results.json.)

Held, over the whole run after the warm-up of RSS:

- cycles: the driver's ArrayState.cycle advances by elapsed x 50 Hz, MISSED_BUDGET at
  most missing; at most LATE_BUDGET of them closed at the deadline with a report missing
  (on a loaded 2-core machine a process descheduled for >10 ms in the middle of a cycle's
  72 frames makes it late; the sim and the driver run at nice -5, see soak.run_soak);
  at most NOT_OK_BUDGET of the states with a board not ok or a channel fault (see
  measure.CHANNEL_FAULTS);
- memory: the driver's VmRSS grows by at most RSS_GROWTH_MB after the warm-up;
- the bag the project's ``record`` made of ``readings`` and ``state`` is complete: every
  cycle from its first to its last message is in it, once per topic, and it spans the
  recording.
"""

from __future__ import annotations

import os

import pytest
from soak import recorder_counts, run_soak

pytestmark = pytest.mark.system

SOAK_S = float(os.environ.get('TED_SOAK_S', '60'))
#: Cycles that may be missing (elapsed on the sim's clock x 50 Hz minus the counter's
#: advance), per cycle due.
MISSED_BUDGET = 0.01
#: Cycles closed at the deadline with a board's report missing, per cycle run: a bound for a
#: cycle that closes late as a rule (a report that never completes is ~100%), not for the
#: machine's speed: 3 of 30,000 in README's 10-minute soak, under 5% in earlier fresh clones,
#: 5.9% in a fresh clone's make test whose driver took 76% of a core (bench_soak measures
#: the figure; issue 13 aims at 0).
LATE_BUDGET = 0.25
#: States with a board not ok (stale: >100 ms without its reports) or a channel fault.
NOT_OK_BUDGET = 0.01
#: Allowed growth of the driver's resident memory after the warm-up, MB.
RSS_GROWTH_MB = 4.0
#: The recorder subscribes, then the driver's publishers match it: a bag may start this many
#: cycles after the recorder said it records, and end this many before it was stopped.
RECORDING_SLACK = 50


@pytest.mark.timeout(SOAK_S + 300.0)     # the suite's 600 s would cut a 10-minute soak
def test_a_soak_keeps_every_cycle_on_time_memory_flat_and_the_bag_complete(tmp_path) -> None:
    result = run_soak(SOAK_S, tmp_path / 'soak', priority=True)
    print('\n' + result.summary())
    assert result.recorder.returncode == 0, result.recorder.stderr
    assert result.driver is not None and result.driver.returncode == 0, result.driver
    c = result.cycles
    # The boards ran most of it (cycles are due on their clock: a pause of the whole
    # machine makes none due).
    assert c.due >= 0.5 * 50.0 * SOAK_S, c
    assert c.missed <= MISSED_BUDGET * c.due, c
    assert result.late_cycles <= LATE_BUDGET * c.run, result.late_cycles
    assert result.states_not_ok <= NOT_OK_BUDGET * c.published, result.states_not_ok
    assert result.states_faulted <= NOT_OK_BUDGET * c.published, result.states_faulted
    assert result.rss_growth_mb <= RSS_GROWTH_MB, result.rss_mb

    # The bag: every cycle of its range, once, on both topics, spanning the recording.
    start, stop = result.recording_cycles
    counts = recorder_counts(result.recorder)
    for topic, found in result.bag.items():
        assert found.count == found.distinct, f'{topic}: duplicates'
        assert found.lost == 0, f'{topic}: {found.lost} cycles missing'
        assert found.first <= start + RECORDING_SLACK and found.last >= stop - 5, found
        assert counts[topic] == (found.count, found.count), counts
