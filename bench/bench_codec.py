"""Codec throughput (the driver's hot path) and the bus-load budget.

Figures (medians of repeated timed batches in one run):
- codec_decode_frames_per_s: Codec.decode on the classic report mix of 12 boards (STATUS,
  SEEBECK_A/B, DRIVE_A/B/C), i.e. what the driver receives at 3,600 frames/s.
- codec_encode_frames_per_s: Codec.encode_report for the same mix (what the sim sends).
- codec_decode_fd_frames_per_s: Codec.decode of REPORT_FD frames (48 bytes + CRC).
- codec_decode_assemble_frames_per_s: decode + ReportAssembler.feed on the classic mix.
- bus_load_classic_50hz_pct, bus_load_fd_200hz_pct: worst-case bus load of the defaults.
"""

from __future__ import annotations

import math
import random
import statistics
import time
from collections.abc import Callable

from can import Message

from ted_array_driver.core.protocol import (
    BoardReport,
    BoardStatus,
    Codec,
    Profile,
    ReportAssembler,
    bus_load,
    summary_flags,
)

BATCHES = 9
REPEATS = 8            # passes over the frame set per timed batch (~0.1 s per batch)


def _reports(count: int, seed: int = 1) -> list[BoardReport]:
    rng = random.Random(seed)
    out = []
    for i in range(count):
        axis, counter = i % 12, (i // 12) % 16
        saturated = 1 << rng.randrange(8) if rng.random() < 0.05 else 0
        status = BoardStatus(axis, counter, summary_flags(0, saturated, 0, 0), saturated, 0, 0,
                             21.5 if axis == 0 else math.nan, 4)
        out.append(BoardReport(
            axis, counter, status, tuple(rng.uniform(-0.5, 0.8) for _ in range(8)),
            tuple(rng.uniform(0.0, 4.0) for _ in range(8)),
            tuple(rng.uniform(-0.9, 0.9) for _ in range(8))))
    return out


def _rate(items: int, work: Callable[[], object]) -> float:
    times = []
    for _ in range(BATCHES):
        started = time.perf_counter()
        work()
        times.append(time.perf_counter() - started)
    return items / statistics.median(times)


def run() -> dict[str, float]:
    classic = Codec(12, Profile.CLASSIC)
    fd = Codec(12, Profile.FD)
    reports = _reports(12 * 16 * 10)          # 1,920 reports = 11,520 classic frames
    frames = [m for r in reports for m in classic.encode_report(r)]
    fd_frames = [m for r in reports for m in fd.encode_report(r)]

    def decoding(codec: Codec, messages: list[Message]) -> Callable[[], None]:
        def decode_all() -> None:
            decode = codec.decode
            for _ in range(REPEATS):
                for msg in messages:
                    decode(msg)
        return decode_all

    def encode_all() -> None:
        encode = classic.encode_report
        for _ in range(REPEATS // 4):
            for report in reports:
                encode(report)

    def decode_assemble() -> None:
        assembler = ReportAssembler(12)
        decode, feed = classic.decode, assembler.feed
        t_s = 0.0
        for _ in range(REPEATS):
            for msg in frames:
                t_s += 2.8e-4
                feed(decode(msg), t_s)   # type: ignore[arg-type]

    n = len(frames)
    return {
        'codec_decode_frames_per_s': _rate(REPEATS * n, decoding(classic, frames)),
        'codec_encode_frames_per_s': _rate(REPEATS // 4 * n, encode_all),
        'codec_decode_fd_frames_per_s': _rate(REPEATS * len(fd_frames),
                                              decoding(fd, fd_frames)),
        'codec_decode_assemble_frames_per_s': _rate(REPEATS * n, decode_assemble),
        'bus_load_classic_50hz_pct': 100.0 * bus_load(12, 50.0, Profile.CLASSIC).fraction,
        'bus_load_fd_200hz_pct': 100.0 * bus_load(12, 200.0, Profile.FD).fraction,
    }
