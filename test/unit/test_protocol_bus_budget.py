"""The worst-case bus load of the configurations (core/protocol/bus_budget.py)."""

from __future__ import annotations

import pytest
from numpy.testing import assert_allclose

from ted_array_driver.core.errors import ProtocolError
from ted_array_driver.core.protocol import (
    Profile,
    bus_load,
    classic_frame_bits,
    fd_frame_bits,
)
from ted_array_driver.core.protocol.__main__ import main as protocol_main

# -- bus load ------------------------------------------------------------------------------

def test_worst_case_frame_bits_follow_the_stuffing_formulas() -> None:
    assert [classic_frame_bits(n) for n in (0, 2, 6, 8)] == [55, 75, 115, 135]
    assert fd_frame_bits(12) == (33, 101 + 25 + 4 + 17 + 6 + 1)
    assert fd_frame_bits(48) == (33, 389 + 97 + 4 + 21 + 7 + 1)
    with pytest.raises(ProtocolError):
        fd_frame_bits(9)


def test_the_default_classic_configuration_fits_the_bus_budget() -> None:
    load = bus_load()
    assert load.fraction <= 0.60
    # 12 x 50 Hz x (5 x 135 + 115) + 600 x 135 + 50 x 75 + 12 x 75 bits per second at 1 Mbit/s.
    assert_allclose(load.fraction, (600 * (5 * 135 + 115) + 600 * 135 + 50 * 75 + 12 * 75) / 1e6,
                    rtol=1e-12)
    assert {f.name for f in load.frames} == {
        'HOST_HEARTBEAT', 'BOARD_CONTROL', 'DUTY_CMD', 'STATUS', 'SEEBECK_A', 'SEEBECK_B',
        'DRIVE_A', 'DRIVE_B', 'DRIVE_C'}


def test_the_default_fd_configuration_fits_the_bus_budget() -> None:
    load = bus_load(report_rate_hz=200.0, profile=Profile.FD)
    assert load.fraction <= 0.60
    report_s = 33e-6 + 519 / 5e6
    duty_s = 33e-6 + 154 / 5e6
    assert_allclose(load.fraction, 2400 * (report_s + duty_s) + 62 * 75e-6, rtol=1e-12)


def test_classic_can_at_200_hz_does_not_fit() -> None:
    assert bus_load(report_rate_hz=200.0).fraction > 1.0


def test_the_module_prints_the_bus_load_budget(capsys: pytest.CaptureFixture[str]) -> None:
    assert protocol_main() == 0
    out = capsys.readouterr().out
    assert '56.0 %' in out and '48.6 %' in out


