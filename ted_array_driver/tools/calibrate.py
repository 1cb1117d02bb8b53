"""``calibrate``: turn a calibration bag into the per-segment calibration file the driver loads.

    calibrate BAG -o CALIBRATION.yaml [--report DIR] [--allow-partial]
              [--readings-topic T] [--reference-topic T] [--namespace NS]
              [--tolerance-ms MS] [--progress | --no-progress]

BAG is a rosbag2 bag (mcap or sqlite3): its directory, or a bare ``.mcap`` / ``.db3`` file.
It must hold the driver's ``readings`` (ted_array_msgs/msg/BoardReadings, one per estimation
cycle) and ``reference_temperature`` (ted_array_msgs/msg/SegmentTemperatures: a thermocouple
on every SMA segment), recorded while the driver played the calibration excitation.

What it does:

1. Reads both topics (:func:`ted_array_driver.io.calibration_bag.read_bag`). A bag whose
   recording was cut off (SIGKILL, crash: no metadata.yaml, an mcap file without its
   footer) is salvaged: mcap through the mcap library's non-seeking reader up to the
   truncation, sqlite3 through sqlite3 itself. A note on stderr says what was recovered.
2. Aligns every reading with the reference by header stamp
   (:func:`ted_array_driver.core.alignment.align`): the reference
   is interpolated linearly between the two neighbours of the reading's stamp; a reading
   whose nearest reference is further than the tolerance (15 ms), and which does not lie
   between two references at most three tolerances apart, is dropped, and counted.
   The samples are put on the driver's cycle grid (``cycle`` / ``rate_hz``), so that a
   missing message is a gap (invalid samples), not a shifted time axis.
3. Builds the :class:`~ted_array_driver.core.identification.Recording`, with the Peltier work
   ``Q = current_a * duty * seebeck_v`` per sample, and runs the identification (eq. 5 with
   the Peltier term, eq. 23, then the thermal estimator's wire: contact time and branch
   shifts, the share of the Peltier work its face gets at once, and the estimate's
   uncertainty:
   :func:`ted_array_driver.core.calibration_fit.calibrate_recording`).
4. Writes the calibration YAML atomically (:meth:`Calibration.save`) and, with ``--report``,
   the figures and ``summary.txt`` (:mod:`ted_array_driver.tools.report`).

Segments that cannot be fitted fail the whole calibration, naming them; ``--allow-partial``
keeps the seed values for them instead (method ``fallback`` in the file's quality record).

Exit codes: 0 written; 1 the output could not be written, or an unexpected error; 2 bad
input (missing path, not a bag, corrupt, a topic missing, no overlap in time, too little
excitation, ...), with a one-line message on stderr and no output file; 130 interrupted.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import traceback
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from ted_array_driver.core.alignment import DEFAULT_TOLERANCE_MS, AlignmentStats, align
from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.calibration_fit import calibrate_recording, listed
from ted_array_driver.core.errors import CalibrationError, TedArrayError, UsageError
from ted_array_driver.core.estimation import seed_params
from ted_array_driver.core.estimation.thermal import FAST_PELTIER_SHARE
from ted_array_driver.core.geometry import ArrayShape
from ted_array_driver.core.identification import (
    FitMethod,
    IdentificationOptions,
    PeltierTerm,
    Recording,
)
from ted_array_driver.core.identification.wire_fit import WireFitMethod
from ted_array_driver.io.calibration_bag import BagData, read_bag
from ted_array_driver.tools.cli import (
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_USAGE,
    Parser,
    one_line,
)

PROG = 'calibrate'
DEFAULT_READINGS_TOPIC = 'readings'
DEFAULT_REFERENCE_TOPIC = 'reference_temperature'
#: Readings stamped this much off their nominal period (cycle / rate_hz) draw a warning.
RATE_WARNING_FRACTION = 0.1
#: Above this fraction of cycles without a usable reading, warn: a steady-state window of
#: the identification needs every sample of its 2 s, so scattered losses cost windows
#: (at 3 % lost at random most of them are gone).
GAP_WARNING_FRACTION = 0.01



class OutputError(TedArrayError):
    """The calibration was computed but a file could not be written (exit code 1)."""


# --- progress ----------------------------------------------------------------------------------


class Progress:
    """A one-line progress bar on a text stream, redrawn at most every ``interval_s``.

    Disabled (every method a no-op) when ``stream`` is None. ``total`` None draws a counter
    without a bar (a salvaged bag of unknown length).
    """

    def __init__(self, stream: TextIO | None, interval_s: float = 0.1, width: int = 28) -> None:
        self._stream = stream
        self._interval_s = interval_s
        self._width = width
        self._label = ''
        self._unit = ''
        self._total: float | None = None
        self._started = 0.0
        self._drawn = -math.inf
        self._active = False

    @property
    def enabled(self) -> bool:
        return self._stream is not None

    def start(self, label: str, total: float | None, unit: str) -> None:
        self._label, self._total, self._unit = label, total, unit
        self._started = time.monotonic()
        self._drawn = -math.inf
        self._active = self._stream is not None

    def update(self, done: float) -> None:
        if not self._active:
            return
        now = time.monotonic()
        if now - self._drawn >= self._interval_s:
            self._drawn = now
            self._draw(done, now)

    def finish(self, done: float) -> None:
        if self._active and self._stream is not None:
            self._draw(done, time.monotonic())
            self._stream.write('\n')
            self._stream.flush()
        self._active = False

    def note(self, text: str) -> None:
        """Write one line (a stage of the work) when enabled."""
        if self._stream is not None:
            self._stream.write(f'{PROG}: {text}\n')
            self._stream.flush()

    def _draw(self, done: float, now: float) -> None:
        assert self._stream is not None
        elapsed = max(now - self._started, 1e-9)
        if self._unit == 'bytes':
            count = f'{done / 1e6:.1f}' + (f'/{self._total / 1e6:.1f}' if self._total else '')
            count += ' MB'
        else:
            count = f'{int(done)}' + (f'/{int(self._total)}' if self._total else '')
            count += f' {self._unit}'
        if self._total:
            fraction = min(max(done / self._total, 0.0), 1.0)
            filled = int(round(fraction * self._width))
            bar = f' {fraction:6.1%} |{"#" * filled}{"." * (self._width - filled)}|'
        else:
            bar = ''
        self._stream.write(f'\r{self._label}{bar} {count} {elapsed:.1f} s')
        self._stream.flush()


def _absolute(topic: str, namespace: str = '') -> str:
    if topic.startswith('/'):
        return topic
    prefix = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{prefix}/{topic}'


# --- the command line --------------------------------------------------------------------------


@dataclass(frozen=True)
class Options:
    """The validated command line."""

    bag: Path
    output: Path
    report: Path | None
    readings_topic: str
    reference_topic: str
    tolerance_s: float
    allow_partial: bool
    progress: bool | None   # None: when stderr is a terminal
    debug: bool


def build_parser() -> argparse.ArgumentParser:
    """Return the command-line parser."""
    parser = Parser(
        prog=PROG,
        description='Fit the sensorless temperature estimator (seed eq. 5 with the Peltier '
                    "term, eq. 23) of every segment to a calibration bag: the driver's "
                    'readings and the reference thermocouples, recorded during the '
                    'calibration excitation. Writes the calibration file the driver loads.',
        epilog='Exit codes: 0 written, 1 the output could not be written, 2 bad input '
               '(nothing written), 130 interrupted. Example: calibrate calib_run -o '
               'config/calibration/hand.yaml --report calib_report')
    parser.add_argument('bag', metavar='BAG',
                        help='rosbag2 bag directory (mcap or sqlite3), or a .mcap/.db3 file')
    parser.add_argument('-o', '--output', required=True, metavar='CALIBRATION.yaml',
                        help='calibration file to write (atomically; replaced if it exists)')
    parser.add_argument('--report', metavar='DIR',
                        help='also write static_fit.png, dynamic_validation.png, '
                             'parameters.png and summary.txt into DIR (created if needed)')
    parser.add_argument('--allow-partial', action='store_true',
                        help='keep the seed values for segments that cannot be fitted '
                             '(method "fallback" in the file) instead of failing')
    parser.add_argument('--readings-topic', default=DEFAULT_READINGS_TOPIC, metavar='TOPIC',
                        help=f'BoardReadings topic (default: {DEFAULT_READINGS_TOPIC})')
    parser.add_argument('--reference-topic', default=DEFAULT_REFERENCE_TOPIC, metavar='TOPIC',
                        help='SegmentTemperatures topic of the reference thermocouples '
                             f'(default: {DEFAULT_REFERENCE_TOPIC})')
    parser.add_argument('--namespace', default='', metavar='NS',
                        help='namespace of relative topic names (e.g. /hand: /hand/readings)')
    parser.add_argument('--tolerance-ms', type=float, default=DEFAULT_TOLERANCE_MS,
                        metavar='MS',
                        help='drop readings whose nearest reference is further away than this '
                             f'(default: {DEFAULT_TOLERANCE_MS:g} ms)')
    parser.add_argument('--progress', action=argparse.BooleanOptionalAction, default=None,
                        help='progress bar on stderr (default: when stderr is a terminal)')
    parser.add_argument('--debug', action='store_true',
                        help='show the traceback of an unexpected error')
    return parser


def parse_options(argv: Sequence[str] | None) -> Options:
    """Parse and validate the command line (argparse exits 2 on malformed arguments)."""
    args = build_parser().parse_args(argv)
    tolerance_ms = float(args.tolerance_ms)
    if not (math.isfinite(tolerance_ms) and tolerance_ms > 0.0):
        raise UsageError(f'--tolerance-ms must be > 0, got {args.tolerance_ms}')
    for name in ('readings_topic', 'reference_topic'):
        if not getattr(args, name).strip('/'):
            raise UsageError(f'--{name.replace("_", "-")} must not be empty')
    return Options(
        bag=Path(args.bag), output=Path(args.output),
        report=Path(args.report) if args.report else None,
        readings_topic=_absolute(args.readings_topic, args.namespace),
        reference_topic=_absolute(args.reference_topic, args.namespace),
        tolerance_s=tolerance_ms * 1e-3, allow_partial=bool(args.allow_partial),
        progress=args.progress, debug=bool(args.debug))


def _check_outputs(options: Options) -> None:
    """Refuse output paths that cannot work before the bag is read (nothing is created)."""
    output = options.output
    if output.is_dir():
        raise UsageError(f'output {output} is a directory; give the calibration file name')
    parent = output.parent if str(output.parent) else Path('.')
    if not parent.is_dir():
        raise UsageError(f'output directory {parent} does not exist')
    if options.report is not None and options.report.exists() and not options.report.is_dir():
        raise UsageError(f'report {options.report} exists and is not a directory')
    if options.report is not None and options.report.resolve() == output.resolve():
        raise UsageError('the report directory and the output file are the same path')


def _header_lines(options: Options, bag: BagData, stats: AlignmentStats,
                  recording: Recording) -> list[str]:
    r = bag.readings
    lines = [
        f'bag: {options.bag} ({bag.storage}{", salvaged" if bag.salvaged else ""})',
        f'topics: {options.readings_topic} ({r.count} readings), {options.reference_topic} '
        f'({bag.reference.count} references)',
        f'array: {r.shape.axes} x {r.shape.segments_per_axis} segments at '
        f'{recording.rate_hz:g} Hz; {stats.duration_s:.1f} s recorded '
        f'({recording.n_samples} cycles)',
        f'aligned: {stats.aligned} readings with a reference within {stats.tolerance_s * 1e3:g}'
        f' ms (median {stats.median_offset_s * 1e3:.1f} ms); dropped {stats.no_reference} '
        f'without one; {stats.missing_cycles} cycles missing; {stats.duplicates} duplicates',
    ]
    if bag.salvaged:
        lines.append(f'salvaged: {bag.salvaged}')
    return lines


def _fit_lines(calibration: Calibration, fallback: Sequence[str]) -> list[str]:
    quality = calibration.quality
    assert quality is not None
    total = quality.method.size
    methods = {m: int(np.count_nonzero(quality.method == m)) for m in FitMethod}
    fitted = total - methods[FitMethod.FALLBACK]
    lines = [f'fitted: {fitted} of {total} segments (output_error '
             f'{methods[FitMethod.OUTPUT_ERROR]}, equation_error '
             f'{methods[FitMethod.EQUATION_ERROR]}, fallback {methods[FitMethod.FALLBACK]})']
    terms = {t: int(np.count_nonzero(quality.peltier_term[quality.method != FitMethod.FALLBACK]
                                     == t)) for t in PeltierTerm}
    lines.append('peltier term: ' + ', '.join(f'{t.name.lower()} {c}' for t, c in terms.items()
                                              if c))
    if fallback:
        lines.append(f'seed values kept (--allow-partial) for {len(fallback)} segments: '
                     f'{listed(fallback, 96)}')
    wire = calibration.wire
    if wire is not None:
        counts = {m: int(np.count_nonzero(wire.method == m)) for m in WireFitMethod}
        tau_ms = 1e3 * wire.contact_time_s
        share = wire.fast_peltier_share
        how = ('its upper bound, light junction faces, or the prior if the recording cannot '
               'tell' if share == FAST_PELTIER_SHARE else 'its lower bound' if share == 0.0
               else 'fitted')
        lines.append(f'wire contact time (estimator thermal; {share:.3g} of the Peltier work at '
                     f'once, {how}, and {wire.fast_gradient_share:.3g} of the gradient): '
                     f'{tau_ms.min():.1f}..{tau_ms.max():.1f} ms, ' + ', '.join(
                         f'{m.name.lower()} {c}' for m, c in counts.items() if c)
                     + f'; As, Af shifted {wire.heating_shift_c.min():+.1f}..'
                     f'{wire.heating_shift_c.max():+.1f}, Mf, Ms '
                     f'{wire.cooling_shift_c.min():+.1f}..{wire.cooling_shift_c.max():+.1f} degC')
        simplified = [f'axis {a} segment {s}: {WireFitMethod(int(wire.method[a, s])).description}'
                      for a, s in np.argwhere(wire.method != WireFitMethod.FITTED)]
        if simplified:
            lines.append(f'wire not fitted for {len(simplified)} segments: '
                         f'{listed(simplified, 24)}')
        if wire.sigma is not None:
            floor, gain = wire.sigma.floor_c, wire.sigma.rate_gain_s
            lines.append(f'uncertainty (1 sigma): {floor.min():.2f}..{floor.max():.2f} degC at '
                         f'rest, plus {gain.min():.3f}..{gain.max():.3f} degC per K/s of the '
                         "face's recent motion")
    return lines


def run(options: Options, stdout: TextIO, stderr: TextIO) -> int:
    """Do the whole job; raise TedArrayError subclasses for the user's errors."""
    from ted_array_driver.tools import report

    _check_outputs(options)
    show = options.progress if options.progress is not None else stderr.isatty()
    progress = Progress(stderr if show else None)
    started = time.monotonic()
    bag = read_bag(options.bag, options.readings_topic, options.reference_topic, progress)
    if bag.salvaged:
        stderr.write(f'{PROG}: warning: bag {"truncated" if bag.truncated else "incomplete"}: '
                     f'{bag.salvaged}\n')
    try:
        recording, stats = align(bag.readings, bag.reference, options.tolerance_s)
    except CalibrationError as err:
        if bag.salvaged:
            raise CalibrationError(f'{err} (the bag was salvaged: {bag.salvaged})') from err
        raise
    nominal_s = 1.0 / bag.readings.rate_hz
    if abs(stats.stamp_period_s - nominal_s) > RATE_WARNING_FRACTION * nominal_s:
        stderr.write(f'{PROG}: warning: the readings are stamped every '
                     f'{stats.stamp_period_s * 1e3:.2f} ms per cycle, but their rate_hz '
                     f'{bag.readings.rate_hz:g} means {nominal_s * 1e3:.2f} ms\n')
    lost = stats.missing_cycles + stats.no_reference
    if lost > GAP_WARNING_FRACTION * recording.n_samples:
        stderr.write(f'{PROG}: warning: {lost} of {recording.n_samples} cycles '
                     f'({lost / recording.n_samples:.1%}) have no reading or no reference: '
                     'a steady-state window needs every sample of its '
                     f'{IdentificationOptions().steady.min_duration_s:g} s, so scattered '
                     'losses cost windows\n')
    if stats.no_reference:
        stderr.write(f'{PROG}: note: dropped {stats.no_reference} of {stats.readings} readings '
                     f'without a reference within {options.tolerance_s * 1e3:g} ms\n')
    progress.note(f'identifying {recording.shape[0] * recording.shape[1]} segments over '
                  f'{recording.n_samples} samples')
    source = str(options.bag.resolve())
    try:
        calibration, _, fallback = calibrate_recording(
            recording, source, options.allow_partial)
    except CalibrationError as err:
        if bag.salvaged:
            raise CalibrationError(
                f'{err} (the bag was cut off: only {stats.duration_s:.1f} s recovered)') from err
        raise
    header = _header_lines(options, bag, stats, recording) + _fit_lines(calibration, fallback)
    try:
        calibration.save(options.output)
    except CalibrationError as err:
        raise OutputError(str(err)) from err
    elapsed_s = time.monotonic() - started
    stdout.write(report.summary_text(calibration, header, full=False))
    stdout.write(f'wrote {options.output} in {elapsed_s:.1f} s\n')
    if fallback:
        stdout.write(f'note: {len(fallback)} segments kept the seed values (method fallback '
                     'in the file)\n')
    stdout.flush()
    if options.report is not None:
        progress.note(f'writing the report to {options.report}')
        try:
            written = report.write_report(options.report, recording, calibration,
                                          seed_params(ArrayShape(*recording.shape),
                                                      recording.rate_hz), header)
        except OSError as err:
            raise OutputError(f'calibration written to {options.output}, but the report in '
                              f'{options.report} failed: {err}') from err
        stdout.write(f'wrote {options.report}: {", ".join(p.name for p in written)}\n')
    return EXIT_OK


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``calibrate`` console script; return the exit code."""
    stderr = sys.stderr
    debug = '--debug' in (sys.argv[1:] if argv is None else argv)
    try:
        try:
            options = parse_options(argv)
        except SystemExit as done:   # argparse: --help (0) or its one-line error (2)
            return done.code if isinstance(done.code, int) else EXIT_USAGE
        return run(options, sys.stdout, stderr)
    except OutputError as err:
        stderr.write(f'{PROG}: error: {one_line(str(err))}\n')
        return EXIT_FAILED
    except TedArrayError as err:
        stderr.write(f'{PROG}: error: {one_line(str(err))}\n')
        return EXIT_USAGE
    except KeyboardInterrupt:
        stderr.write(f'\n{PROG}: interrupted; nothing written\n')
        return EXIT_INTERRUPTED
    except Exception as err:  # noqa: BLE001 - a bug: one line, the traceback with --debug
        if debug:
            traceback.print_exc()
        stderr.write(f'{PROG}: internal error: {type(err).__name__}: {one_line(str(err))} '
                     '(please report it; --debug shows the traceback)\n')
        return EXIT_FAILED


if __name__ == '__main__':
    sys.exit(main())
