"""A cycle's stamp is when the kernel took its newest report's frame, however late the
driver handled it."""

from __future__ import annotations

import time
import uuid
from dataclasses import replace

import can

from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.io.can_link import open_bus
from ted_array_driver.ros.stamps import ClockHistory, CycleStamps
from ted_array_sim.loopback import Loopback, default_driver_config


def _cycle(time_s: float) -> CycleState:
    loop = Loopback(default_driver_config(), seed=1)
    loop.run(0.1)
    return replace(loop.states[-1], time_s=time_s)


def test_a_cycle_handled_late_is_stamped_when_its_frame_came_in() -> None:
    channel = f'stamps_{uuid.uuid4().hex[:8]}'
    reader, sender = open_bus('virtual', channel), open_bus('virtual', channel)
    stamps = CycleStamps()
    try:
        sender.send(can.Message(arbitration_id=0x200, data=b'\x01', is_extended_id=False))
        time.sleep(0.2)                  # the driver descheduled while the frame waits
        msg = reader.recv(1.0)
        assert msg is not None
        handled = stamps.took(msg)
    finally:
        reader.shutdown()
        sender.shutdown()
    assert stamps.took(None) >= handled                   # no frame: nothing kept
    offset_ns = time.time_ns() - time.monotonic_ns()     # the node's clock: the wall clock
    stamp = stamps.stamp_ns(_cycle(handled), offset_ns) * 1e-9
    assert abs(stamp - msg.timestamp) < 1e-3            # when it came in (clocks read apart)
    assert stamp <= time.time() - 0.2
    # Under sim time: the simulated time of the newest /clock sent before the frame came
    # in, however long it waited; with none that old, when the cycle closed.
    sent_ns = int(msg.timestamp * 1e9)
    history = ClockHistory()
    for ahead_us, sim_ns in ((-5500, 1_000_000_000), (-500, 1_005_000_000),
                             (4500, 1_010_000_000)):
        history.add(sent_ns + 1000 * ahead_us, sim_ns)
    assert stamps.stamp_ns(_cycle(handled), offset_ns, history.at) == 1_005_000_000
    late = ClockHistory()
    late.add(sent_ns + 10_000_000, 2_000_000_000)
    assert stamps.stamp_ns(_cycle(handled), offset_ns, late.at) == (
        int(handled * 1e9) + offset_ns)
    # A cycle closed when no frame was taken (a silent bus): when it closed.
    closed = time.monotonic()
    assert stamps.stamp_ns(_cycle(closed), offset_ns) == int(closed * 1e9) + offset_ns


def test_a_frame_without_a_usable_receive_time_is_stamped_when_handled() -> None:
    channel = f'stamps_{uuid.uuid4().hex[:8]}'
    reader = open_bus('virtual', channel)
    # A sender whose timestamps the virtual bus keeps: 0 (an interface that does not
    # timestamp) and one in the future (a clock step).
    sender = can.Bus(interface='virtual', channel=channel, preserve_timestamps=True)
    stamps = CycleStamps()
    try:
        for sent in (0.0, time.time() + 60.0):
            sender.send(can.Message(timestamp=sent, arbitration_id=0x200, data=b'\x01',
                                    is_extended_id=False))
            msg = reader.recv(1.0)
            assert msg is not None and msg.timestamp == sent
            handled = stamps.took(msg)
            assert stamps.stamp_ns(_cycle(handled), 7) == int(handled * 1e9) + 7
    finally:
        reader.shutdown()
        sender.shutdown()


def test_the_clock_history_gives_the_time_of_the_newest_clock_sent_by_then() -> None:
    history = ClockHistory(kept=3)
    assert history.at(10) is None                       # nothing kept
    for sent_ns, sim_ns in ((100, 0), (200, 5), (300, 10), (250, 99), (400, 15)):
        history.add(sent_ns, sim_ns)                    # (250, 99) out of order: skipped
    assert history.at(399) == 10 and history.at(400) == 15 and history.at(10**12) == 15
    assert history.at(250) == 5
    assert history.at(150) is None                      # (100, 0) no longer kept
