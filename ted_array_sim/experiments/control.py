"""The control experiments' figures and command line: flip times and the seed's Fig. 10.

The experiments are :mod:`ted_array_sim.experiments.flips` and
:mod:`ted_array_sim.experiments.square_wave` (their docstrings define the figures).

CLI: ``python -m ted_array_sim.experiments.control flips -o DIR`` and
``python -m ted_array_sim.experiments.control fig10 -o DIR`` print the tables and write
DIR/flips.png and DIR/fig10.png (and the tables as .txt beside them).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ted_array_driver.core.atomic_write import atomic_write, atomic_write_text
from ted_array_sim.experiments.flips import (
    FlipComparison,
    compare_strategies,
    flip_table,
)
from ted_array_sim.experiments.hand import COLD_FRACTION, HOT_FRACTION
from ted_array_sim.experiments.square_wave import (
    DEFAULT_KI_PER_C_S,
    Fig10Result,
    fig10,
    fig10_table,
)

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure


def _figure(width_in: float, height_in: float) -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(width_in, height_in), dpi=110, layout='constrained')


def _save(figure: Figure, path: Path) -> None:
    atomic_write(path, lambda temporary: figure.savefig(temporary, format='png'))


def plot_fig10(result: Fig10Result, path: Path) -> None:
    """Write the seed's Fig. 10: the setpoint and the true temperature of every row."""
    p_rows = [r for r in result.runs.values() if r.ki_per_c_s == 0.0]
    pi_rows = [r for r in result.runs.values() if r.ki_per_c_s > 0.0]
    panels = 2 if pi_rows else 1
    figure = _figure(12.0, 3.6 * panels)
    axes: list[Axes] = list(np.atleast_1d(figure.subplots(panels, 1, sharex=True)))
    colours = {'reference': 'tab:green', 'dynamic': 'tab:blue', 'static': 'tab:red'}
    for ax, rows, title in ((axes[0], p_rows, 'proportional law (the seed), kp = '),
                            (axes[-1], pi_rows, 'with integral action, kp = ')):
        if not rows:
            continue
        first = rows[0]
        ax.step(first.trace.time_s, first.trace.setpoint_c, where='post', color='0.2',
                lw=1.2, ls='--', label='setpoint')
        for run in rows:
            m = run.metrics
            ax.plot(run.trace.time_s, run.trace.truth_c,
                    lw=0.8 if run.feedback == 'static' else 1.2,
                    zorder=1 if run.feedback == 'static' else 2,
                    color=colours.get(run.feedback, None),
                    label=f'{run.label} feedback:\nmean error {m.mean_error_c:+.2f} °C, '
                          f'settling {m.median_settling_s:.2f} s')
        gains = f'{first.kp_per_c:g}/°C' + (
            f', ki = {first.ki_per_c_s:g}/(°C s)' if first.ki_per_c_s > 0.0 else '')
        ax.set_title(title + gains, fontsize=10)
        ax.set_ylabel('true SMA temperature (°C)')
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc='upper left', bbox_to_anchor=(1.01, 1.0))
    axes[-1].set_xlabel('time (s)')
    figure.suptitle("Square-wave tracking of one segment, judged on the simulator's truth "
                    '(seed Fig. 10)', fontsize=11)
    _save(figure, path)


def plot_flips(result: FlipComparison, path: Path) -> None:
    """Write the first stepped tendon's true temperatures and austenite fractions."""
    figure = _figure(11.0, 6.0)
    grid = figure.subplots(2, 2, sharex='col', sharey='row')
    for col, run in enumerate((result.standby, result.naive)):
        trace = run.trace
        top, bottom = grid[0][col], grid[1][col]
        top.plot(trace.time_s, trace.truth_c, lw=0.9)
        top.plot(trace.time_s, trace.setpoint_c[:, 0], color='0.2', lw=1.0, ls='--',
                 label='setpoint of segment 0')
        bottom.plot(trace.time_s, trace.austenite, lw=0.9)
        for ax in (top, bottom):
            for t in trace.goal_times_s:
                ax.axvline(t, color='0.4', lw=0.8, ls=':')
            ax.grid(alpha=0.3)
        bottom.axhline(HOT_FRACTION, color='tab:red', lw=0.8, ls='--')
        bottom.axhline(COLD_FRACTION, color='tab:blue', lw=0.8, ls='--')
        top.set_title(f'{run.strategy}: median flip {run.median_s:.2f} s (truth), '
                      f'{run.median_reported_s:.2f} s (reported)', fontsize=10)
        top.legend(fontsize=7.5, loc='upper right')
        bottom.set_xlabel('time (s)')
    grid[0][0].set_ylabel(f'tendon {result.standby.axes[0]}: true wire temp (°C)')
    grid[1][0].set_ylabel('austenite fraction (truth)')
    figure.suptitle(f'Tendon stepped 0 -> 8 -> 0 hot segments; standby / naive median flip '
                    f'time = {result.ratio:.2f}', fontsize=11)
    _save(figure, path)


# --- CLI ---------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    """``python -m ted_array_sim.experiments.control {flips,fig10} -o DIR``.

    ``flips`` steps tendons 0 -> 8 -> 0 hot segments with both strategies and prints the
    flip times (``--axes``: which tendons, one after another; default 0); ``fig10`` runs the
    seed's square-wave experiment with the three feedbacks and the PI rows. Both write the
    table and a figure into DIR. The simulated hand with seed 1 and its shipped calibration.
    """
    import argparse

    parser = argparse.ArgumentParser(prog='python -m ted_array_sim.experiments.control',
                                     description=main.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest='command', required=True)
    flips = sub.add_parser('flips', help='flip times, standby vs naive')
    flips.add_argument('-o', '--output', required=True, help='directory for the results')
    flips.add_argument('--axes', type=int, nargs='+', default=[0])
    flips.add_argument('--settle-s', type=float, default=10.0)
    flips.add_argument('--step-s', type=float, default=8.0)
    fig = sub.add_parser('fig10', help="the seed's Fig. 10 square-wave tracking")
    fig.add_argument('-o', '--output', required=True, help='directory for the results')
    fig.add_argument('--duration-s', type=float, default=60.0)
    fig.add_argument('--ki', type=float, default=DEFAULT_KI_PER_C_S,
                     help='integral gain of the PI rows, duty per degC s')
    fig.add_argument('--segment', type=int, nargs=2, default=[0, 3], metavar=('AXIS', 'SEG'))
    args = parser.parse_args(argv)
    out = Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    if args.command == 'flips':
        comparison = compare_strategies(args.axes, settle_s=args.settle_s, step_s=args.step_s)
        text = flip_table(comparison)
        plot_flips(comparison, out / 'flips.png')
    else:
        result = fig10(ki_per_c_s=args.ki, pi_rows=('reference', 'dynamic'),
                       segment=(args.segment[0], args.segment[1]), duration_s=args.duration_s)
        text = fig10_table(result)
        plot_fig10(result, out / 'fig10.png')
    table = out / f'{args.command}.txt'
    atomic_write_text(table, text + '\n')
    print(text)
    print(f'wrote {table}, {out / args.command}.png')
    return 0

if __name__ == '__main__':
    import sys

    sys.exit(main())
