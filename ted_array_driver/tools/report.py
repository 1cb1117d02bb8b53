"""Tables and figures of a calibration: what ``calibrate`` prints, and writes with ``--report``.

Pure: numpy, and matplotlib for the figures (imported when one is drawn, drawn with the Agg
canvas of a bare :class:`~matplotlib.figure.Figure`: no pyplot, no global backend state);
no ROS, no bags. Per-segment arrays have shape (axes, segments), recordings time first.

The report directory holds:

- ``static_fit.png``: the static model (eq. 5 with the Peltier term) against the measured
  steady-state temperatures of every fitted segment, one point per steady-state window,
  with the 1:1 line and the pooled R^2 (the seed's Fig. 9, for the whole array);
- ``dynamic_validation.png``: for a few segments (the worst, the quartiles, the best by
  open-loop error) the reference against eq. 23 run open-loop over the recording, as the
  driver runs it (:func:`ted_array_driver.core.estimation.simulate`), calibrated and with the
  seed defaults;
- ``parameters.png``: axes x segments heat maps of b_ss, d_ss, e_ss, tau (from a1), alpha,
  the static and dynamic RMS residuals and the static R^2;
- ``summary.txt``: the header lines, the open-loop comparison, the worst segments and the
  table of every segment.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ted_array_driver.core.atomic_write import atomic_write, atomic_write_text
from ted_array_driver.core.calibration_file import Calibration
from ted_array_driver.core.estimation import EstimatorParams, simulate, static_estimate
from ted_array_driver.core.identification import (
    SIMPLIFIED,
    FitMethod,
    IdentificationOptions,
    PeltierTerm,
    Recording,
    detect_steady_state,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]
Segment = tuple[int, int]

STATIC_FIT = 'static_fit.png'
DYNAMIC_VALIDATION = 'dynamic_validation.png'
PARAMETERS = 'parameters.png'
SUMMARY = 'summary.txt'

_TABLE_HEADER = (' axis seg    b_ss    d_ss    e_ss  tau_s  alpha  static_r2  static_rms  '
                 'dynamic_rms  method          peltier_term')


# --- tables ------------------------------------------------------------------------------------


def _number(value: float, fmt: str) -> str:
    return format(value, fmt) if math.isfinite(value) else '-'.rjust(len(format(0.0, fmt)))


def fitted_mask(calibration: Calibration) -> BoolArray:
    """Segments whose parameters were fitted (not the fallback), shape (axes, segments)."""
    quality = calibration.quality
    if quality is None:
        return np.zeros(calibration.shape, dtype=np.bool_)
    return np.asarray(quality.method != FitMethod.FALLBACK, dtype=np.bool_)


def segment_rows(calibration: Calibration, segments: Sequence[Segment]) -> list[str]:
    """Return one table line per segment (see ``_TABLE_HEADER``)."""
    p, q = calibration.params, calibration.quality
    tau, alpha = p.time_constant_s, p.alpha
    lines = []
    for a, s in segments:
        if q is not None:
            r2, srms, drms = (float(q.static_r2[a, s]), float(q.static_rms_c[a, s]),
                              float(q.dynamic_rms_c[a, s]))
            method = FitMethod(int(q.method[a, s])).name.lower()
            term = PeltierTerm(int(q.peltier_term[a, s])).name.lower()
        else:
            r2 = srms = drms = math.nan
            method, term = 'seed', '-'
        lines.append(
            f'{a:5d} {s:3d} {float(p.b_ss_c_per_v[a, s]):7.2f} {float(p.d_ss_c_per_a2[a, s]):7.3f}'
            f' {float(p.e_ss_c_per_w[a, s]):7.3f} {float(tau[a, s]):6.2f} '
            f'{float(alpha[a, s]):6.3f}  {_number(r2, "9.5f")}  {_number(srms, "10.3f")}  '
            f'{_number(drms, "11.3f")}  {method:<15s} {term}')
    return lines


def worst_segments(calibration: Calibration, count: int) -> list[Segment]:
    """Return up to ``count`` fitted segments with the largest open-loop RMS, worst first."""
    q = calibration.quality
    if q is None:
        return []
    rms = np.where(fitted_mask(calibration) & np.isfinite(q.dynamic_rms_c), q.dynamic_rms_c,
                   -np.inf)
    order = np.argsort(-rms, axis=None, kind='stable')[:count]
    return [(int(i) // rms.shape[1], int(i) % rms.shape[1]) for i in order
            if np.isfinite(rms.flat[int(i)])]


def _statistics_lines(calibration: Calibration) -> list[str]:
    q = calibration.quality
    if q is None:
        return []
    fitted = fitted_mask(calibration)
    lines = []
    for name, values, fmt, worst_is_low in (
            ('static R^2 (eq. 5 on the steady states)', q.static_r2, '.5f', True),
            ('static RMS, degC', q.static_rms_c, '.3f', False),
            ('dynamic RMS, degC (eq. 23 open-loop on V_S)', q.dynamic_rms_c, '.3f', False)):
        ok = fitted & np.isfinite(values)
        if not ok.any():
            continue
        data = values[ok]
        index = np.argwhere(ok)[int(np.argmin(data) if worst_is_low else np.argmax(data))]
        worst = float(values[index[0], index[1]])
        lines.append(f'{name}: median {format(float(np.median(data)), fmt)}, worst '
                     f'{format(worst, fmt)} at axis {int(index[0])} segment {int(index[1])}')
    return lines


def simplification_lines(calibration: Calibration, limit: int | None = None) -> list[str]:
    """Return a line per fitted segment whose model the fit simplified, saying why.

    'axis A segment S: <why>' (:data:`~ted_array_driver.core.identification.SIMPLIFIED`),
    under a heading with their count; at most ``limit`` segment lines (None: all).
    """
    q = calibration.quality
    if q is None:
        return []
    simplified = fitted_mask(calibration) & np.isin(q.peltier_term, SIMPLIFIED)
    where = np.argwhere(simplified)
    if not where.size:
        return []
    fitted = int(np.count_nonzero(fitted_mask(calibration)))
    lines = [f'simplified models, {len(where)} of {fitted} fitted segments (the data did not '
             'identify the full eq. 5 there):']
    shown = where if limit is None else where[:limit]
    lines += [f'  axis {int(a)} segment {int(s)}: '
              f'{PeltierTerm(int(q.peltier_term[a, s])).description}' for a, s in shown]
    if len(shown) < len(where):
        lines.append(f'  and {len(where) - len(shown)} more (summary.txt of --report)')
    return lines


def summary_text(calibration: Calibration, header: Sequence[str], full: bool = True,
                 worst: int = 8, extra: Sequence[str] = ()) -> str:
    """Return the summary: header, statistics, simplified models, worst and (full) all rows."""
    lines = [*header, *_statistics_lines(calibration), *extra,
             *simplification_lines(calibration, None if full else 12)]
    rows = worst_segments(calibration, worst)
    if rows:
        lines += ['', f'worst {len(rows)} segments by dynamic RMS:', _TABLE_HEADER,
                  *segment_rows(calibration, rows)]
    if full:
        axes, segments = calibration.shape
        lines += ['', 'every segment (tau from a1, alpha from b0 / b_ss; "-": not fitted):',
                  _TABLE_HEADER,
                  *segment_rows(calibration, [(a, s) for a in range(axes)
                                              for s in range(segments)])]
    return '\n'.join(lines) + '\n'


# --- numbers behind the figures -----------------------------------------------------------------


def open_loop(recording: Recording, params: EstimatorParams) -> FloatArray:
    """Run the driver's eq. 23 estimator over the recording, open-loop (no reference).

    Starts from the static estimate, bridges gaps as the driver does; shape (n, axes,
    segments), NaN where the estimator has no estimate.
    """
    result = simulate(params, recording.heat_exchanger_c, recording.joule_a2,
                      recording.seebeck_v, recording.usable, peltier_w=recording.peltier_w)
    return np.asarray(result.temp_c, dtype=np.float64)


def rms_error(reference_c: FloatArray, estimate_c: FloatArray, usable: BoolArray) -> FloatArray:
    """RMS of estimate - reference per segment over the usable samples, degC."""
    use = usable & np.isfinite(estimate_c) & np.isfinite(reference_c)
    error = np.where(use, estimate_c - reference_c, 0.0)
    count = use.sum(axis=0)
    with np.errstate(invalid='ignore', divide='ignore'):
        return np.asarray(np.where(count > 0, np.sqrt((error * error).sum(axis=0) / count),
                                   np.nan), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class SteadyPoints:
    """Steady-state windows of the fitted segments: one point per window.

    Attributes:
        measured_c: mean reference temperature over the window, degC, shape (k,).
        predicted_c: mean static estimate over the window, degC, shape (k,).
        axis: the window's axis, shape (k,).
        segments: number of segments with at least one window.

    """

    measured_c: FloatArray
    predicted_c: FloatArray
    axis: npt.NDArray[np.int64]
    segments: int

    @property
    def r2(self) -> float:
        """Pooled coefficient of determination of the prediction (1 - SSE / SST)."""
        if self.measured_c.size < 2:
            return math.nan
        sse = float(np.sum((self.predicted_c - self.measured_c) ** 2))
        sst = float(np.sum((self.measured_c - self.measured_c.mean()) ** 2))
        return 1.0 - sse / sst if sst > 0.0 else math.nan

    @property
    def rms_c(self) -> float:
        """RMS of predicted - measured over the windows, degC."""
        if not self.measured_c.size:
            return math.nan
        return float(np.sqrt(np.mean((self.predicted_c - self.measured_c) ** 2)))


def steady_points(recording: Recording, params: EstimatorParams, fitted: BoolArray,
                  options: IdentificationOptions | None = None) -> SteadyPoints:
    """Average reference and static estimate over every steady-state window (vectorised).

    A window is a run of steady samples that the identification's
    :func:`detect_steady_state` marks with ``options.steady``; as the identification counts
    them, a run starts only after a whole window length without steady samples (noise that
    makes the test flicker at the end of a transient does not split a plateau).
    """
    criteria = (options or IdentificationOptions()).steady
    mask = detect_steady_state(recording, criteria).mask & fitted[None]
    n = recording.n_samples
    size = mask.shape[1] * mask.shape[2]
    flat = mask.reshape(n, size)
    w = criteria.window_samples(recording.rate_hz)
    cumulative = np.concatenate([np.zeros((1, size)), np.cumsum(flat, axis=0, dtype=np.float64)])
    before = cumulative[:-1] - cumulative[np.maximum(np.arange(n) - w, 0)]
    starts = flat & (before < 0.5)
    run = np.cumsum(starts, axis=0)   # 1-based window number per segment, where flat
    predicted = static_estimate(recording.heat_exchanger_c[:, None, None], recording.joule_a2,
                                recording.seebeck_v, params, peltier_w=recording.peltier_w)
    t_index, segment = np.nonzero(flat)
    if not t_index.size:
        empty = np.zeros(0)
        return SteadyPoints(empty, empty, np.zeros(0, dtype=np.int64), 0)
    keys = segment.astype(np.int64) * (int(run.max()) + 1) + run[t_index, segment]
    unique, inverse = np.unique(keys, return_inverse=True)
    counts = np.bincount(inverse).astype(np.float64)
    measured = np.bincount(inverse, weights=recording.reference_c.reshape(n, size)[flat]) / counts
    estimate = np.bincount(inverse, weights=predicted.reshape(n, size)[flat]) / counts
    window_segment = unique // (int(run.max()) + 1)
    return SteadyPoints(measured, estimate,
                        (window_segment // recording.shape[1]).astype(np.int64),
                        int(np.unique(window_segment).size))


def validation_segments(rms_c: FloatArray, fitted: BoolArray) -> list[tuple[str, Segment]]:
    """Pick the segments to plot: worst, upper quartile, median, best by ``rms_c``."""
    ok = fitted & np.isfinite(rms_c)
    if not ok.any():
        return []
    index = np.argwhere(ok)
    order = index[np.argsort(-rms_c[ok], kind='stable')]
    picks: list[tuple[str, Segment]] = []
    for label, fraction in (('worst', 0.0), ('upper quartile', 0.25), ('median', 0.5),
                            ('best', 1.0)):
        a, s = order[int(round(fraction * (len(order) - 1)))]
        segment = (int(a), int(s))
        if all(segment != chosen for _, chosen in picks):
            picks.append((label, segment))
    return picks


# --- figures -----------------------------------------------------------------------------------


def _figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=110, layout='constrained')


def _save(figure: Figure, path: Path) -> None:
    atomic_write(path, lambda temporary: figure.savefig(temporary, format='png'))


def plot_static_fit(points: SteadyPoints, path: Path, axes_count: int) -> None:
    """Write the seed's Fig. 9 for the whole array: static estimate vs measured."""
    figure = _figure(6.4, 7.0)
    top, bottom = figure.subplots(2, 1, height_ratios=(3, 1), sharex=True)
    if points.measured_c.size:
        low = float(min(points.measured_c.min(), points.predicted_c.min()))
        high = float(max(points.measured_c.max(), points.predicted_c.max()))
        pad = 0.04 * (high - low) + 0.5
        line = (low - pad, high + pad)
        colours = np.linspace(0.0, 1.0, max(axes_count, 1))
        from matplotlib import colormaps

        cmap = colormaps['turbo']
        top.plot(line, line, color='0.3', lw=1.0, label='1:1')
        for axis in range(axes_count):
            here = points.axis == axis
            if here.any():
                top.scatter(points.measured_c[here], points.predicted_c[here], s=9,
                            color=cmap(colours[axis]), label=f'axis {axis}', alpha=0.85,
                            linewidths=0)
                bottom.scatter(points.measured_c[here],
                               points.predicted_c[here] - points.measured_c[here], s=6,
                               color=cmap(colours[axis]), alpha=0.85, linewidths=0)
        bottom.axhline(0.0, color='0.3', lw=1.0)
        top.set_xlim(*line)
        top.set_ylim(*line)
        top.text(0.03, 0.97,
                 f'R$^2$ = {points.r2:.5f}\nRMS = {points.rms_c:.3f} °C\n'
                 f'{points.measured_c.size} steady-state windows, {points.segments} segments',
                 transform=top.transAxes, va='top', ha='left', fontsize=9,
                 bbox={'boxstyle': 'round', 'facecolor': 'white', 'alpha': 0.85})
        top.legend(fontsize=6.5, ncol=2, loc='lower right', markerscale=1.5)
    else:
        top.text(0.5, 0.5, 'no steady-state windows', transform=top.transAxes, ha='center')
    top.set_title('Static model (eq. 5 with the Peltier term) at the steady states')
    top.set_ylabel('estimate  T$_C$ + d$_{ss}$P + e$_{ss}$Q + b$_{ss}$V$_S$  (°C)')
    top.set_aspect('equal', adjustable='box')
    top.grid(alpha=0.3)
    bottom.set_xlabel('measured steady-state temperature (reference, °C)')
    bottom.set_ylabel('error (°C)')
    bottom.grid(alpha=0.3)
    _save(figure, path)


def plot_dynamic_validation(recording: Recording, calibrated_c: FloatArray, seed_c: FloatArray,
                            picks: Sequence[tuple[str, Segment]], path: Path) -> None:
    """Write reference vs eq. 23 open-loop (calibrated and seed) for the picked segments."""
    rows = max(len(picks), 1)
    figure = _figure(9.0, 2.3 * rows + 0.6)
    panels = figure.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    time_s = recording.time_s
    usable = recording.usable
    for panel, (label, (a, s)) in zip(panels, picks, strict=False):
        reference = np.where(usable[:, a, s], recording.reference_c[:, a, s], np.nan)
        cal, seed = calibrated_c[:, a, s], seed_c[:, a, s]
        cal_rms = float(rms_error(reference[:, None, None], cal[:, None, None],
                                  usable[:, a, s][:, None, None])[0, 0])
        seed_rms = float(rms_error(reference[:, None, None], seed[:, None, None],
                                   usable[:, a, s][:, None, None])[0, 0])
        panel.plot(time_s, reference, color='black', lw=0.9, label='reference (thermocouple)')
        panel.plot(time_s, cal, color='tab:blue', lw=0.8, label='eq. 23, calibrated')
        panel.plot(time_s, seed, color='tab:orange', lw=0.8, ls='--',
                   label='eq. 23, seed defaults')
        panel.set_title(f'axis {a} segment {s} ({label}): open-loop RMS {cal_rms:.2f} °C '
                        f'calibrated, {seed_rms:.2f} °C seed', fontsize=9)
        panel.set_ylabel('T$_{SMA}$ (°C)')
        panel.grid(alpha=0.3)
    if picks:
        panels[0].legend(fontsize=7.5, loc='upper right')
    else:
        panels[0].text(0.5, 0.5, 'no fitted segment', transform=panels[0].transAxes,
                       ha='center')
    panels[-1].set_xlabel('time (s)')
    figure.suptitle('Dynamic estimator run open-loop over the recording (no reference)')
    _save(figure, path)


def _heat_map(figure: Figure, panel: Axes, values: FloatArray, title: str, fmt: str,
              fallback: BoolArray) -> None:
    shown = np.ma.masked_invalid(values)
    image = panel.imshow(shown, cmap='viridis', aspect='auto', interpolation='nearest')
    bar = figure.colorbar(image, ax=panel, shrink=0.85)
    bar.formatter.set_useOffset(False)   # type: ignore[attr-defined]
    bar.update_ticks()
    axes, segments = values.shape
    finite = values[np.isfinite(values)]
    middle = float(np.median(finite)) if finite.size else 0.0
    for a in range(axes):
        for s in range(segments):
            value = float(values[a, s])
            text = 'seed' if fallback[a, s] else (format(value, fmt) if math.isfinite(value)
                                                  else '-')
            colour = 'white' if (math.isfinite(value) and value < middle) else 'black'
            panel.text(s, a, text, ha='center', va='center', fontsize=5.2, color=colour)
    panel.set_title(title, fontsize=9)
    panel.set_xticks(range(segments))
    panel.set_yticks(range(axes))
    panel.set_xlabel('segment', fontsize=8)
    panel.set_ylabel('axis', fontsize=8)
    panel.tick_params(labelsize=6.5)


def plot_parameters(calibration: Calibration, path: Path) -> None:
    """Write axes x segments heat maps of the parameters and the fit residuals."""
    p, q = calibration.params, calibration.quality
    fallback = ~fitted_mask(calibration)
    nan = np.full(calibration.shape, np.nan)
    maps = [
        (p.b_ss_c_per_v, 'b$_{ss}$ (°C/V)', '.1f'),
        (p.d_ss_c_per_a2, 'd$_{ss}$ (°C/A$^2$)', '.2f'),
        (p.e_ss_c_per_w, 'e$_{ss}$ (°C/W)', '.2f'),
        (p.time_constant_s, 'τ from a$_1$ (s)', '.2f'),
        (p.alpha, 'α = 1 - b$_0$/b$_{ss}$', '.2f'),
        (q.static_rms_c if q is not None else nan, 'static RMS residual (°C)', '.3f'),
        (q.dynamic_rms_c if q is not None else nan, 'dynamic RMS, open-loop (°C)', '.3f'),
        (q.static_r2 if q is not None else nan, 'static R$^2$', '.4f'),
    ]
    figure = _figure(15.0, 8.5)
    panels = figure.subplots(2, 4)
    for panel, (values, title, fmt) in zip(panels.flat, maps, strict=True):
        _heat_map(figure, panel, np.asarray(values, dtype=np.float64), title, fmt, fallback)
    figure.suptitle(f'Calibration parameters per segment at {calibration.rate_hz:g} Hz '
                    f'("seed": not fitted, seed values kept)')
    _save(figure, path)


def write_report(directory: Path | str, recording: Recording, calibration: Calibration,
                 seed: EstimatorParams, header: Sequence[str],
                 options: IdentificationOptions | None = None) -> list[Path]:
    """Write the report files into ``directory`` (created); return their paths.

    Each file is written through a temporary file and renamed: none is ever half-written.
    Raises OSError when the directory or a file cannot be written.
    """
    out = Path(directory)
    out.mkdir(parents=True, exist_ok=True)
    fitted = fitted_mask(calibration)
    calibrated_c = open_loop(recording, calibration.params)
    seed_c = open_loop(recording, seed.at_rate(calibration.rate_hz))
    cal_rms = rms_error(recording.reference_c, calibrated_c, recording.usable)
    seed_rms = rms_error(recording.reference_c, seed_c, recording.usable)
    points = steady_points(recording, calibration.params, fitted, options)
    paths = [out / STATIC_FIT, out / DYNAMIC_VALIDATION, out / PARAMETERS, out / SUMMARY]
    plot_static_fit(points, paths[0], recording.shape[0])
    plot_dynamic_validation(recording, calibrated_c, seed_c,
                            validation_segments(cal_rms, fitted), paths[1])
    plot_parameters(calibration, paths[2])

    def median(values: FloatArray) -> str:
        finite = values[fitted & np.isfinite(values)]
        return f'{float(np.median(finite)):.3f}' if finite.size else '-'

    def worst(values: FloatArray) -> str:
        finite = values[fitted & np.isfinite(values)]
        return f'{float(np.max(finite)):.3f}' if finite.size else '-'

    extra = [
        f'static model at the steady states (static_fit.png): pooled R^2 {points.r2:.5f}, '
        f'RMS {points.rms_c:.3f} degC over {points.measured_c.size} windows',
        "open-loop estimator over the whole recording (the driver's eq. 23 from the static "
        'estimate, fitted segments), RMS vs the reference, degC: calibrated median '
        f'{median(cal_rms)} worst {worst(cal_rms)}; seed defaults median {median(seed_rms)} '
        f'worst {worst(seed_rms)}',
    ]
    text = summary_text(calibration, header, full=True, extra=extra)
    atomic_write_text(paths[3], text)
    return paths
