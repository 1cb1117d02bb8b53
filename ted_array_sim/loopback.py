"""The driver core and the simulated hand in one loop, without ROS or a bus.

Frames pass between :class:`ArrayDriver` and :class:`Simulation` as ``can.Message`` objects,
exactly as they would over python-can, and the driver's clock is the simulated time: runs
are deterministic and as fast as the machine allows. For experiments, benchmarks and tests
of the control behaviour; the ROS nodes run the same two objects against a real bus.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from ted_array_driver.core.calibration_file import WireCalibration
from ted_array_driver.core.config import DriverConfig, load_parameter_file
from ted_array_driver.core.cycle import HEARTBEAT_INTERVAL_S, ArrayDriver
from ted_array_driver.core.cycle_state import CycleState
from ted_array_driver.core.estimation import EstimatorParams, seed_params
from ted_array_driver.core.geometry import SEGMENTS_PER_AXIS, ArrayShape
from ted_array_driver.core.protocol import Profile
from ted_array_sim.simulation import Simulation


def default_driver_config(path: str | None = None, **changes: Any) -> DriverConfig:
    """Return the driver configuration of config/driver.yaml (or ``path``), with changes."""
    import pathlib

    file = pathlib.Path(path) if path else (
        pathlib.Path(__file__).resolve().parents[1] / 'config' / 'driver.yaml')
    values = load_parameter_file(file, 'ted_array_driver')
    values.update(changes)
    return DriverConfig.from_parameters(values)


class Loopback:
    """One :class:`Simulation` and one :class:`ArrayDriver` wired frame for frame."""

    def __init__(self, config: DriverConfig | None = None,
                 params: EstimatorParams | None = None,
                 wire: WireCalibration | None = None, **sim_kwargs: Any) -> None:
        self.config = config or default_driver_config()
        shape = ArrayShape(self.config.axes, SEGMENTS_PER_AXIS)
        profile = Profile.FD if self.config.can.fd else Profile.CLASSIC
        sim_kwargs.setdefault('axes', self.config.axes)
        self.sim = Simulation(profile=profile, **sim_kwargs)
        self.driver = ArrayDriver(
            self.config, params or seed_params(shape, self.config.estimation_rate_hz),
            self.sim.time_s, wire)
        self.states: list[CycleState] = []
        self.keep_states = True
        self._next_heartbeat_s = 0.0
        self._deliver(self.driver.set_enabled(self.config.start_enabled))

    def _deliver(self, frames: list[Any]) -> None:
        for msg in frames:
            self.sim.deliver(msg)

    def step(self) -> list[CycleState]:
        """Advance one PWM period; return the driver cycles completed in it."""
        sim, driver = self.sim, self.driver
        now = sim.time_s
        if now >= self._next_heartbeat_s:
            self._next_heartbeat_s = now + HEARTBEAT_INTERVAL_S
            self._deliver([driver.heartbeat()])
        self._deliver(driver.housekeeping(now))
        for msg in sim.step():
            driver.receive(msg, sim.time_s)
        done = []
        for result in driver.poll(sim.time_s):
            self._deliver(result.commands)
            done.append(result.state)
        if self.keep_states:
            self.states.extend(done)
        return done

    def run(self, seconds: float,
            on_cycle: Callable[[Loopback, CycleState], None] | None = None) -> None:
        """Advance ``seconds`` of simulated time, calling ``on_cycle`` after every cycle."""
        end = self.sim.time_s + seconds - 1e-9
        while self.sim.time_s < end:
            for state in self.step():
                if on_cycle is not None:
                    on_cycle(self, state)

    def reconfigure(self, **changes: Any) -> None:
        """Apply run-time parameter changes (as the node's parameter callback does)."""
        self.driver.set_config(self.config.with_changes(**changes))
        self.config = self.driver.config

