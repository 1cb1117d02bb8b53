"""The ted_array_msgs interfaces: every type builds, and ArrayState crosses processes intact."""

from __future__ import annotations

import time
import uuid

import numpy as np
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from support import REPO, Proc
from ted_array_msgs.action import RunExcitation, SetTendons
from ted_array_msgs.msg import (
    ArrayState,
    BoardReadings,
    SegmentTemperatures,
    SimTruth,
    TendonGoals,
)
from ted_array_msgs.srv import InjectFault

HELPERS = REPO / 'test' / 'system' / 'helpers'


@pytest.mark.parametrize('kind', [
    ArrayState, BoardReadings, SegmentTemperatures, SimTruth, TendonGoals,
    InjectFault.Request, InjectFault.Response,
    SetTendons.Goal, SetTendons.Result, SetTendons.Feedback,
    RunExcitation.Goal, RunExcitation.Result, RunExcitation.Feedback,
])
def test_every_interface_type_builds_and_keeps_its_fields(kind: type) -> None:
    msg = kind()
    fields = msg.get_fields_and_field_types()
    assert fields, f'{kind.__name__} has no fields'
    for name, type_name in fields.items():
        if type_name.startswith('sequence<uint8'):
            setattr(msg, name, [1, 2, 3])
            assert list(getattr(msg, name)) == [1, 2, 3]
        elif type_name.startswith('sequence<float'):
            setattr(msg, name, [1.5, -2.5])
            assert list(getattr(msg, name)) == [1.5, -2.5]
        elif type_name in ('float', 'double'):
            setattr(msg, name, 3.25)
            assert getattr(msg, name) == 3.25
        elif type_name == 'string':
            setattr(msg, name, 'x')
            assert getattr(msg, name) == 'x'


def test_array_state_names_its_phase_and_board_constants() -> None:
    assert (ArrayState.PHASE_COLD, ArrayState.PHASE_HEATING, ArrayState.PHASE_HOT,
            ArrayState.PHASE_COOLING, ArrayState.PHASE_FAULT) == (0, 1, 2, 3, 4)
    assert (ArrayState.BOARD_OK, ArrayState.BOARD_STALE, ArrayState.BOARD_FAULT,
            ArrayState.BOARD_DISABLED) == (0, 1, 2, 3)


@pytest.mark.system
def test_array_state_from_another_process_arrives_intact_on_a_default_qos_subscriber(
        context) -> None:
    import sys
    sys.path.insert(0, str(HELPERS))
    from array_state_sample import sample_array_state

    topic = f'state_{uuid.uuid4().hex[:8]}'
    received: list[ArrayState] = []
    node = Node('echo', context=context)
    node.create_subscription(ArrayState, topic, received.append, 10)  # what topic echo uses
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    with Proc.python(str(HELPERS / 'publish_array_state.py'), topic) as publisher:
        deadline = time.monotonic() + 30.0
        while len(received) < 3 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        finished = publisher.stop()
    node.destroy_node()
    assert len(received) >= 3, f'no ArrayState received; publisher stderr:\n{finished.stderr}'
    for msg in received:
        expected = sample_array_state(msg.cycle)
        for name in expected.get_fields_and_field_types():
            got, want = getattr(msg, name), getattr(expected, name)
            if name == 'header':
                assert (got.stamp.sec, got.frame_id) == (want.stamp.sec, want.frame_id)
            elif isinstance(want, (str, bool, int)):
                assert got == want, name
            else:
                np.testing.assert_allclose(np.asarray(got, dtype=float),
                                           np.asarray(want, dtype=float), rtol=1e-6, err_msg=name)
