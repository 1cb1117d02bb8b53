"""Fixtures shared by the test suite."""

from __future__ import annotations

import gc
from collections.abc import Iterator

import pytest
import rclpy
from rclpy.context import Context


@pytest.fixture
def context() -> Iterator[Context]:
    """A private rclpy Context for one test, shut down afterwards.

    What the test left to the garbage collector (nodes, action clients) is collected here,
    so that its DDS participant goes while it is the process's only one, not during a later
    test (support.destroy_node says why that matters).
    """
    ctx = Context()
    rclpy.init(context=ctx)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()
        gc.unfreeze()           # what a node test's Hand exempted (test/node/conftest.py)
        gc.collect()
