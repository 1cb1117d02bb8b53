"""Calibration bags for the ``calibrate`` tests: known parameters, real rosbag2 files.

:func:`synthesise` plays an excitation like the driver's (plateaus at heating, cooling and
rest duties, then random steps) through a known extended eq. 23 model, written here from the
seed's equation independently of the code under test; :func:`write_bag` writes the driver's
``readings`` and the thermocouples' ``reference_temperature`` into a bag with rosbags' Writer.
Run as a script it writes a bag through :class:`ted_array_driver.io.bags.BagWriterThread`, says
so, and waits to be killed (the SIGKILL tests).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore

READINGS = 'ted_array_msgs/msg/BoardReadings'
TEMPERATURES = 'ted_array_msgs/msg/SegmentTemperatures'
RATE_HZ = 50.0
#: Header stamp of cycle 0, ns (2026-12-14T10:00:00Z).
START_NS = 1_797_242_400 * 1_000_000_000


@dataclass(frozen=True, eq=False)
class Synthetic:
    """Per-cycle data (n,) or (n, axes, segments) and the true parameters (axes, segments)."""

    time_s: np.ndarray
    heat_exchanger_c: np.ndarray
    seebeck_v: np.ndarray
    current_a: np.ndarray
    duty: np.ndarray
    joule_a2: np.ndarray
    peltier_w: np.ndarray
    valid: np.ndarray
    reference_c: np.ndarray
    b_ss: np.ndarray
    d_ss: np.ndarray
    e_ss: np.ndarray
    tau_s: np.ndarray
    alpha: np.ndarray
    b0: np.ndarray = field(repr=False)
    b1: np.ndarray = field(repr=False)

    @property
    def shape(self) -> tuple[int, int]:
        return self.b_ss.shape


def _steps(rng: np.random.Generator, steps: int, hold: tuple[int, int],
           duty: tuple[float, float]) -> np.ndarray:
    out = np.empty(steps)
    t = 0
    while t < steps:
        n = int(rng.integers(hold[0], hold[1] + 1))
        out[t:t + n] = rng.uniform(*duty)
        t += n
    return out


def synthesise(shape: tuple[int, int] = (12, 8), seed: int = 0, plateau_s: float = 15.0,
               transient_s: float = 24.0, rest_s: float = 2.0, noise_c: float = 0.03,
               restless: tuple[tuple[int, int], ...] = ()) -> Synthetic:
    """Return an excitation through the extended eq. 23 with per-segment parameters.

    Every segment visits 7 plateau duties (4 heating, 2 cooling, rest) in its own order at
    its own current (1.2-2.5 A), then random steps. V_S follows the drive with a 0.6 s lag;
    Q = i duty V_S, P = i^2 |duty|; the reference is eq. 23 with u = T_C + d_ss P + e_ss Q
    plus ``noise_c`` rms. ``restless`` segments get random steps of at most 1.2 s the whole
    time instead: they never reach a steady state.
    """
    rng = np.random.default_rng(seed)
    dt = 1.0 / RATE_HZ
    axes, segments = shape
    size = axes * segments
    levels = np.array([0.15, 0.3, 0.45, 0.6, -0.2, -0.4, 0.0])
    per = int(round(plateau_s * RATE_HZ))
    rest = int(round(rest_s * RATE_HZ))
    transient = int(round(transient_s * RATE_HZ))
    n = 2 * rest + levels.size * per + transient
    duty = np.zeros((n, size))
    current = np.zeros((n, size))
    restless_flat = {a * segments + s for a, s in restless}
    for k in range(size):
        if k in restless_flat:
            duty[:, k] = _steps(rng, n, (10, 60), (-0.45, 0.6))
            current[:, k] = rng.uniform(1.2, 2.5)
            continue
        t = rest
        for level in levels[rng.permutation(levels.size)]:
            duty[t:t + per, k] = level
            current[t:t + per, k] = rng.uniform(1.2, 2.5)
            t += per
        duty[t:t + transient, k] = _steps(rng, transient, (10, 100), (-0.45, 0.6))
        current[t:t + transient, k] = rng.uniform(1.2, 2.5)
    current[:rest] = current[rest]
    current[n - rest:] = current[n - rest - 1]
    current = np.where(duty != 0.0, current, 0.0)
    target = 0.35 * current * duty + 0.03 * current ** 2 * np.abs(duty)
    lag = 1.0 - np.exp(-dt / 0.6)
    seebeck = np.empty((n, size))
    v = np.zeros(size)
    for t in range(n):
        v = v + lag * (target[t] - v)
        seebeck[t] = v
    seebeck += 1e-4 * rng.standard_normal(seebeck.shape)
    time_s = np.arange(n) * dt
    hx = 22.0 + 0.3 * np.sin(2 * np.pi * time_s / 200.0)
    # What the bag will hold (float32), and Q from it exactly as the driver computes it.
    f32 = np.float32
    seebeck, current, duty = (seebeck.astype(f32), current.astype(f32), duty.astype(f32))
    joule = (current.astype(np.float64) ** 2 * np.abs(duty.astype(np.float64))).astype(f32)
    hx = hx.astype(f32)
    peltier = current.astype(np.float64) * duty.astype(np.float64) * seebeck.astype(np.float64)

    b_ss = rng.uniform(92.0, 106.0, size)
    d_ss = rng.uniform(6.0, 8.5, size)
    e_ss = rng.uniform(4.0, 9.0, size)
    tau = rng.uniform(1.0, 1.6, size)
    alpha = rng.uniform(0.35, 0.65, size)
    a1 = np.exp(-dt / tau)
    b0, b1 = b_ss * (1.0 - alpha), b_ss * (alpha - a1)
    # Eq. 23 as printed in the seed, with u = T_C + d_ss P + e_ss Q.
    hx64, joule64, v64 = hx.astype(np.float64), joule.astype(np.float64), seebeck.astype(
        np.float64)
    temp = np.empty((n, size))
    temp[0] = hx64[0] + d_ss * joule64[0] + e_ss * peltier[0] + b_ss * v64[0]
    for t in range(1, n):
        e = (hx64[t] + d_ss * joule64[t] + e_ss * peltier[t] - temp[t - 1]) / b_ss
        temp[t] = temp[t - 1] + b0 * (e + v64[t]) + b1 * (e + v64[t - 1])
    reference = temp + noise_c * rng.standard_normal(temp.shape)

    def grid(x: np.ndarray) -> np.ndarray:
        return x.reshape(x.shape[0], axes, segments) if x.ndim == 2 else x.reshape(shape)

    return Synthetic(
        time_s=time_s, heat_exchanger_c=hx, seebeck_v=grid(seebeck), current_a=grid(current),
        duty=grid(duty), joule_a2=grid(joule), peltier_w=grid(peltier),
        valid=np.ones((n, axes, segments), dtype=bool), reference_c=grid(reference),
        b_ss=grid(b_ss), d_ss=grid(d_ss), e_ss=grid(e_ss), tau_s=grid(tau),
        alpha=grid(alpha), b0=grid(b0), b1=grid(b1))


def _header(store: Typestore, stamp_ns: int) -> object:
    time_cls = store.types['builtin_interfaces/msg/Time']
    return store.types['std_msgs/msg/Header'](
        stamp=time_cls(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id='ted_array')


def readings_message(store: Typestore, data: Synthetic, t: int, cycle: int, stamp_ns: int,
                     shape: tuple[int, int] | None = None, rate_hz: float = RATE_HZ) -> object:
    """The BoardReadings of cycle ``t`` (every field the installed type has)."""
    axes, segments = shape or data.shape
    fields = dict(
        header=_header(store, stamp_ns), axes=axes, segments_per_axis=segments,
        rate_hz=rate_hz, cycle=cycle, heat_exchanger_c=float(data.heat_exchanger_c[t]),
        seebeck_v=data.seebeck_v[t].ravel().astype(np.float32),
        current_a=data.current_a[t].ravel().astype(np.float32),
        duty=data.duty[t].ravel().astype(np.float32),
        joule_a2=data.joule_a2[t].ravel().astype(np.float32),
        peltier_w=data.peltier_w[t].ravel().astype(np.float32),
        valid=data.valid[t].ravel().astype(np.uint8))
    names = [name for name, _ in store.fielddefs[READINGS][1]]
    return store.types[READINGS](**{k: v for k, v in fields.items() if k in names})


def reference_message(store: Typestore, data: Synthetic, t: int, stamp_ns: int) -> object:
    axes, segments = data.shape
    return store.types[TEMPERATURES](
        header=_header(store, stamp_ns), axes=axes, segments_per_axis=segments,
        temperature_c=data.reference_c[t].ravel().astype(np.float32))


def messages(store: Typestore, data: Synthetic, *, reference_offset_ns: int = 0,
             drop_readings: np.ndarray | None = None,
             drop_reference: np.ndarray | None = None,
             readings_topic: str = '/readings',
             reference_topic: str = '/reference_temperature',
             first_cycle: int = 1000,
             reading_changes: Callable[[int], dict[str, Any]] | None = None,
             ) -> list[tuple[str, str, int, bytes]]:
    """(topic, msgtype, log time ns, CDR) in log-time order.

    Readings are stamped ``START_NS + t / 50 Hz``, the reference at the same instants plus
    ``reference_offset_ns`` (the thermocouples' clock or latency). The log time is the stamp
    plus 1 ms. ``drop_*``: boolean (n,) masks of the cycles whose message is left out.
    ``reading_changes(t)``: keyword arguments for :func:`readings_message` (shape, rate_hz).
    """
    n = data.time_s.shape[0]
    period_ns = int(round(1e9 / RATE_HZ))
    out = []
    for t in range(n):
        stamp = START_NS + t * period_ns
        if drop_readings is None or not drop_readings[t]:
            changes = reading_changes(t) if reading_changes else {}
            msg = readings_message(store, data, t, first_cycle + t, stamp, **changes)
            out.append((readings_topic, READINGS, stamp + 1_000_000,
                        bytes(store.serialize_cdr(msg, READINGS))))
        if drop_reference is None or not drop_reference[t]:
            msg = reference_message(store, data, t, stamp + reference_offset_ns)
            out.append((reference_topic, TEMPERATURES, stamp + reference_offset_ns + 1_000_000,
                        bytes(store.serialize_cdr(msg, TEMPERATURES))))
    out.sort(key=lambda m: m[2])
    return out


def write_bag(path: Path, storage: str, store: Typestore,
              items: list[tuple[str, str, int, bytes]]) -> Path:
    """Write ``items`` (from :func:`messages`) into a new bag directory with rosbags."""
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as writer:
        connections = {}
        for topic, msgtype, stamp, data in items:
            if topic not in connections:
                connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(connections[topic], stamp, data)
    return path


def storage_file(bag: Path) -> Path:
    files = [p for p in bag.iterdir() if p.suffix in ('.mcap', '.db3')]
    assert len(files) == 1, files
    return files[0]


def _write_and_wait(path: str, storage: str, shape: str, seed: str) -> None:
    """Write a synthetic bag through BagWriterThread, flush it, then wait to be killed."""
    from ted_array_driver.io.bags import BagWriterThread, TopicSpec
    from ted_array_driver.io.typestore import make_typestore

    store = make_typestore()
    axes, segments = (int(x) for x in shape.split('x'))
    data = synthesise((axes, segments), seed=int(seed))
    items = messages(store, data)
    specs = [TopicSpec('/readings', READINGS), TopicSpec('/reference_temperature', TEMPERATURES)]
    index = {spec.name: i for i, spec in enumerate(specs)}
    sink = BagWriterThread(Path(path), storage, specs, store, flush_period_s=0.2)  # type: ignore[arg-type]
    sink.start()
    for topic, _, stamp, payload in items:
        while not sink.put(index[topic], stamp, payload):
            time.sleep(0.01)
    assert sink.sync(timeout_s=60.0)
    print(f'written {len(items)}', flush=True)
    time.sleep(600.0)


if __name__ == '__main__':
    _write_and_wait(*sys.argv[1:5])
