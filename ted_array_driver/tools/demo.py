"""`make demo`: the sim and the driver as `ros2 run` starts them, and a hand controller.

Starts ``sim`` and ``driver`` as separate processes talking CAN over udp_multicast (inside
the private network namespace `make demo` provides) and DDS on localhost, then plays a
scripted goal sequence over all 12 tendons through the ``set_tendons`` action while a live
terminal view shows every segment's estimated temperature and phase. At the end it prints
a summary (flip times, estimate error against the sim's truth, tracking error) and writes
``demo_output/demo.png`` and ``demo_output/summary.txt``.

``--sim-time`` runs the sim and the driver on the sim's clock (``use_sim_time``, the sim
publishing /clock, as ``launch/sim.launch.py`` does) and ``--rate-factor`` sets the sim's
pace: every stamp is then simulated time, the script starts at 15 s of it and a step
every 4 s, so runs at different rates compare segment for segment.
"""

from __future__ import annotations

import argparse
import math
import os
import pathlib
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
import rclpy
from ament_index_python.packages import get_package_prefix, get_package_share_directory
from rclpy.action import ActionClient
from rclpy.node import Node
from ted_array_msgs.action import SetTendons
from ted_array_msgs.msg import ArrayState, SimTruth

AXES, SEGMENTS = 12, 8
PHASE_GLYPH = {0: ('C', '\033[34m'), 1: ('h', '\033[33m'), 2: ('H', '\033[31m'),
               3: ('c', '\033[36m'), 4: ('F', '\033[35m')}
RESET = '\033[0m'
#: Under --sim-time the script starts at this simulated time, s, and its steps every
#: STEP_SLOT_S (the slowest flip takes ~1.3 s).
SIM_START_S = 15.0
STEP_SLOT_S = 4.0

#: The scripted sequence: (what it shows, goal per tendon).
SCRIPT: list[tuple[str, list[int]]] = [
    ('all tendons relaxed', [0] * AXES),
    ('one tendon after the other to 8 hot segments', [8] * 6 + [0] * 6),
    ('the other half too', [8] * AXES),
    ('a hand pose: every tendon somewhere else', [3, 5, 1, 7, 2, 8, 0, 6, 4, 2, 5, 7]),
    ('small steps: one segment more on every tendon', [4, 6, 2, 8, 3, 8, 1, 7, 5, 3, 6, 8]),
    ('back to relaxed', [0] * AXES),
]


def executable(name: str) -> str:
    """Return the path `ros2 run ted_array_driver <name>` executes."""
    return str(pathlib.Path(get_package_prefix('ted_array_driver')) / 'lib' /
               'ted_array_driver' / name)


@dataclass
class DemoLog:
    """What the demo saw: states and truths with their receive times."""

    state_t: list[float] = field(default_factory=list)
    temperature: list[npt.NDArray[np.float32]] = field(default_factory=list)
    setpoint: list[npt.NDArray[np.float32]] = field(default_factory=list)
    phase: list[npt.NDArray[np.uint8]] = field(default_factory=list)
    hot: list[npt.NDArray[np.uint8]] = field(default_factory=list)
    goal: list[npt.NDArray[np.uint8]] = field(default_factory=list)
    truth_t: list[float] = field(default_factory=list)
    truth: list[npt.NDArray[np.float32]] = field(default_factory=list)
    austenite: list[npt.NDArray[np.float32]] = field(default_factory=list)


class HandController(Node):
    """A hand controller: sends tendon goals, watches the array."""

    def __init__(self, sim_time: bool = False) -> None:
        super().__init__('demo_hand_controller')    # reads stamps, never its own clock
        self.rec = DemoLog()
        # The figures cover the states stamped from .._start_s to .._end_s.
        self.script_start_s, self.script_end_s = -math.inf, math.inf
        self.latest: ArrayState | None = None
        self.t0 = time.monotonic()
        # The stamps' zero: sim time starts at 0 s, the wall clock now.
        self.stamp0 = 0.0 if sim_time else time.time()
        self.create_subscription(ArrayState, 'state', self._on_state, 50)
        self.create_subscription(SimTruth, 'truth', self._on_truth, 50)
        self.action = ActionClient(self, SetTendons, 'set_tendons')

    def _stamp(self, msg: ArrayState | SimTruth) -> float:
        # Header stamps: a state's is when its readings were in, the truth's when the sim
        # published it; both on one clock (the wall's or the sim's), so they line up.
        return msg.header.stamp.sec + 1e-9 * msg.header.stamp.nanosec - self.stamp0

    def _on_state(self, msg: ArrayState) -> None:
        r = self.rec
        r.state_t.append(self._stamp(msg))
        r.temperature.append(np.asarray(msg.temperature_c, np.float32).reshape(AXES, SEGMENTS))
        r.setpoint.append(np.asarray(msg.setpoint_c, np.float32).reshape(AXES, SEGMENTS))
        r.phase.append(np.frombuffer(bytes(msg.phase), np.uint8).reshape(AXES, SEGMENTS))
        r.hot.append(np.frombuffer(bytes(msg.hot_segments), np.uint8).copy())
        r.goal.append(np.frombuffer(bytes(msg.goal_hot_segments), np.uint8).copy())
        self.latest = msg

    def _on_truth(self, msg: SimTruth) -> None:
        r = self.rec
        r.truth_t.append(self._stamp(msg))
        r.truth.append(np.asarray(msg.sma_temperature_c, np.float32).reshape(AXES, SEGMENTS))
        r.austenite.append(
            np.asarray(msg.austenite_fraction, np.float32).reshape(AXES, SEGMENTS))


class LiveView:
    """The 12 x 8 array in the terminal: temperature and phase of every segment."""

    def __init__(self, stream: object = sys.stdout) -> None:
        self.tty = hasattr(stream, 'isatty') and stream.isatty()  # type: ignore[attr-defined]
        self._drawn = 0
        self._last_plain = 0.0

    def draw(self, msg: ArrayState | None, caption: str) -> None:
        if msg is None:
            return
        temps = np.asarray(msg.temperature_c).reshape(AXES, SEGMENTS)
        phases = np.frombuffer(bytes(msg.phase), np.uint8).reshape(AXES, SEGMENTS)
        hot = list(msg.hot_segments)
        goal = list(msg.goal_hot_segments)
        if not self.tty:
            now = time.monotonic()
            if now - self._last_plain >= 2.0:
                self._last_plain = now
                print(f'  {caption}: hot/goal ' + ' '.join(
                    f'{h}/{g}' for h, g in zip(hot, goal, strict=True)), flush=True)
            return
        lines = [f'\033[1m{caption}\033[0m   (C cold, h heating, H hot, c cooling, F fault; '
                 f'T_C {msg.heat_exchanger_c:.1f} degC)']
        for a in range(AXES):
            cells = []
            for s in range(SEGMENTS):
                glyph, color = PHASE_GLYPH.get(int(phases[a, s]), ('?', ''))
                t = temps[a, s]
                cells.append(f'{color}{t:5.1f}{glyph}{RESET}' if math.isfinite(t)
                             else f'{color}  ---{glyph}{RESET}')
            lines.append(f'  tendon {a:2d}  ' + ' '.join(cells) + f'   {hot[a]}/{goal[a]}')
        if self._drawn:
            sys.stdout.write(f'\033[{self._drawn}F')
        sys.stdout.write('\n'.join(line + '\033[K' for line in lines) + '\n')
        sys.stdout.flush()
        self._drawn = len(lines)


def wait_until_stamp(node: HandController, stamp_s: float, wall_limit_s: float) -> None:
    """Spin until the newest state is stamped at ``stamp_s`` or later (or the wall limit)."""
    limit = time.monotonic() + wall_limit_s
    while ((not node.rec.state_t or node.rec.state_t[-1] < stamp_s)
           and time.monotonic() < limit):
        rclpy.spin_once(node, timeout_sec=0.02)


def stop_code(proc: subprocess.Popen[bytes], timeout_s: float = 15.0) -> int | str:
    """Wait for a process sent SIGINT; kill it if it does not end in ``timeout_s``."""
    try:
        return proc.wait(timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()
        return f'killed after {timeout_s:g} s'


def run_script(node: HandController, view: LiveView, step_timeout_s: float,
               script: list[tuple[str, list[int]]], slot_s: float | None = None
               ) -> list[tuple[str, float, float, bool]]:
    """Play the goal sequence; return (caption, start, elapsed, success) per step.

    slot_s: step k starts at ``node.script_start_s + k slot_s`` of the states' clock (sim
    time under --sim-time: every run's goals at the same simulated times); without it, a
    step starts 1 s of that clock after the last one ended.
    """
    results = []
    for k, (caption, goal) in enumerate(script):
        if slot_s is not None:
            wait_until_stamp(node, node.script_start_s + k * slot_s, 60.0)
        request = SetTendons.Goal(axis=list(range(AXES)), hot_segments=goal,
                                  timeout_s=step_timeout_s)
        started = time.monotonic() - node.t0
        future = node.action.send_goal_async(request)
        while not future.done():
            rclpy.spin_once(node, timeout_sec=0.05)
        handle = future.result()
        if handle is None or not handle.accepted:
            results.append((caption, started, 0.0, False))
            continue
        result_future = handle.get_result_async()
        last_draw = 0.0
        while not result_future.done():
            rclpy.spin_once(node, timeout_sec=0.02)
            if time.monotonic() - last_draw > 0.2:
                view.draw(node.latest, caption)
                last_draw = time.monotonic()
        result = result_future.result().result
        results.append((caption, started, time.monotonic() - node.t0 - started,
                        bool(result.success)))
        view.draw(node.latest, f'{caption}: {result.message}')
        if slot_s is None:                       # a breath between steps
            wait_until_stamp(node, node.rec.state_t[-1] + 1.0 if node.rec.state_t
                             else -math.inf, 10.0)
    return results


def flip_times(rec: DemoLog) -> list[float]:
    """Seconds from a segment's goal change until its phase (estimated) reached it.

    A segment wanted hot is HEATING or HOT, wanted cold COOLING or COLD; a FAULT sample
    (phase unknown) carries the previous one forward.
    """
    phase = np.stack(rec.phase).astype(np.int64)
    t = np.asarray(rec.state_t)
    for k in range(1, phase.shape[0]):
        phase[k] = np.where(phase[k] == 4, phase[k - 1], phase[k])
    target_hot = np.isin(phase, (1, 2))
    out = []
    for a in range(AXES):
        for s in range(SEGMENTS):
            want = target_hot[:, a, s]
            changes = np.flatnonzero(np.diff(want.astype(np.int8))) + 1
            for k in changes:
                goal_phase = 2 if want[k] else 0
                reached = np.flatnonzero(phase[k:, a, s] == goal_phase)
                if reached.size:
                    out.append(float(t[k + reached[0]] - t[k]))
    return out


def truth_at(rec: DemoLog, times: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Return the sim's truth interpolated at ``times`` (s since the demo started)."""
    tt = np.asarray(rec.truth_t)
    truth = np.stack(rec.truth).astype(np.float64)
    t = np.clip(np.asarray(times, dtype=np.float64), tt[0], tt[-1])
    k = np.clip(np.searchsorted(tt, t), 1, len(tt) - 1)
    w = ((t - tt[k - 1]) / np.maximum(tt[k] - tt[k - 1], 1e-9))[:, None, None]
    return np.asarray((1.0 - w) * truth[k - 1] + w * truth[k], dtype=np.float64)


def errors(rec: DemoLog, since_s: float = -math.inf, until_s: float = math.inf
           ) -> tuple[float, float, float]:
    """Estimate RMS and max error against the truth, and the mean tracking error, degC.

    Over the states stamped from ``since_s`` to ``until_s``.
    """
    state_t = np.asarray(rec.state_t)
    keep = (state_t >= since_s) & (state_t <= until_s)
    if len(rec.truth_t) < 2 or not keep.any():
        return math.nan, math.nan, math.nan
    est = np.stack(rec.temperature).astype(np.float64)[keep]
    ref = truth_at(rec, state_t[keep])
    err = est - ref
    ok = np.isfinite(err)
    phase = np.stack(rec.phase)[keep]
    setpoint = np.stack(rec.setpoint)[keep]
    idle = ok & np.isin(phase, (0, 2)) & np.isfinite(setpoint)
    track = np.abs(setpoint - ref)[idle]
    return (float(np.sqrt(np.mean(err[ok] ** 2))), float(np.max(np.abs(err[ok]))),
            float(np.mean(track)) if track.size else math.nan)


def plot(rec: DemoLog, path: pathlib.Path) -> None:
    """Write the demo's figure: a tendon's segments, every tendon's count, the errors."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    t = np.asarray(rec.state_t)
    est = np.stack(rec.temperature)
    tt = np.asarray(rec.truth_t)
    truth = np.stack(rec.truth)
    fig, axes = plt.subplots(3, 1, figsize=(11, 11), constrained_layout=True)
    ax = axes[0]
    for s in range(SEGMENTS):
        line, = ax.plot(t, est[:, 5, s], lw=1.2, label=f'segment {s}' if s < 8 else None)
        ax.plot(tt, truth[:, 5, s], '--', lw=0.8, color=line.get_color())
    ax.set(title='tendon 5: estimated (solid) and true (dashed) SMA temperature',
           xlabel='time, s', ylabel='degC')
    ax.legend(ncol=4, fontsize=8)
    ax = axes[1]
    hot = np.stack(rec.hot)
    goal = np.stack(rec.goal)
    for a in range(AXES):
        ax.step(t, hot[:, a] + 0.04 * a, where='post', lw=1.0)
    ax.step(t, goal.mean(axis=1), where='post', color='k', lw=1.5, label='mean goal')
    ax.set(title='hot segments per tendon (offset for legibility) and the mean goal',
           xlabel='time, s', ylabel='segments')
    ax.legend()
    ax = axes[2]
    err = (est - truth_at(rec, t)).ravel()
    err = err[np.isfinite(err)]
    ax.hist(err, bins=120, range=(-6, 6), color='tab:gray')
    rms = np.sqrt(np.mean(err ** 2))
    ax.set(title=f"estimate error against the sim's truth (RMS {rms:.2f} degC)",
           xlabel='estimate - truth, degC', ylabel='samples')
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog='demo', description=__doc__.splitlines()[0])
    parser.add_argument('-o', '--output', default='demo_output', help='output directory')
    parser.add_argument('--channel', default='239.74.163.7', help='udp_multicast group')
    parser.add_argument('--step-timeout', type=float, default=40.0)
    parser.add_argument('--steps', type=int, default=len(SCRIPT),
                        help='play only the first STEPS steps of the script')
    parser.add_argument('--calibration', default=None,
                        help='calibration YAML for the driver (default: the sim seed 1 one)')
    parser.add_argument('--sim-time', action='store_true',
                        help="everyone on the sim's /clock (use_sim_time)")
    parser.add_argument('--rate-factor', type=float, default=1.0,
                        help='simulated seconds per wall-clock second')
    args = parser.parse_args(argv)
    if not 0.0 < args.rate_factor <= 10.0:
        parser.error(f'--rate-factor {args.rate_factor}: not in (0, 10]')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    out = pathlib.Path(args.output)
    out.mkdir(parents=True, exist_ok=True)
    calibration = args.calibration or str(
        pathlib.Path(get_package_share_directory('ted_array_driver')) / 'config' /
        'calibration' / 'sim_seed1.yaml')
    shared = ['-p', 'can_interface:=udp_multicast', '-p', f'can_channel:={args.channel}']
    if args.sim_time:
        shared += ['-p', 'use_sim_time:=true']
    driver_args = shared + (['-p', f'calibration_file:={calibration}']
                         if pathlib.Path(calibration).exists() else [])
    logs = {name: open(out / f'{name}.log', 'w') for name in ('sim', 'driver')}  # noqa: SIM115
    procs = {
        'sim': subprocess.Popen([executable('sim'), '--ros-args', *shared, '-p', 'seed:=1',
                                 '-p', f'rate_factor:={args.rate_factor}'],
                                stdout=logs['sim'], stderr=subprocess.STDOUT),
        'driver': subprocess.Popen([executable('driver'), '--ros-args', *driver_args],
                                   stdout=logs['driver'], stderr=subprocess.STDOUT),
    }
    print(f'demo: sim (pid {procs["sim"].pid}) and driver (pid {procs["driver"].pid}) '
          f'started; logs in {out}/', flush=True)
    rclpy.init()
    node = HandController(sim_time=args.sim_time)
    view = LiveView()
    code = 1
    try:
        deadline = time.monotonic() + 30.0
        while node.latest is None or not node.action.server_is_ready():
            rclpy.spin_once(node, timeout_sec=0.1)
            dead = [n for n, p in procs.items() if p.poll() is not None]
            if dead or time.monotonic() > deadline:
                print(f'demo: {dead or "driver"} did not come up; see {out}/*.log')
                return 1
        if args.sim_time:
            # Every run from the same array: the script starts at SIM_START_S of the sim's
            # time, not when this process found the others (3x as much sim time at 3x).
            wait_until_stamp(node, SIM_START_S, 60.0)
            node.script_start_s = SIM_START_S
        steps = run_script(node, view, args.step_timeout, SCRIPT[:args.steps],
                           STEP_SLOT_S if args.sim_time else None)
        if args.sim_time:                     # the last step's slot too
            node.script_end_s = SIM_START_S + len(steps) * STEP_SLOT_S
            wait_until_stamp(node, node.script_end_s, 60.0)
        code = 0 if all(ok for *_, ok in steps) else 1
    except KeyboardInterrupt:
        steps = []
    finally:
        for p in procs.values():
            p.send_signal(signal.SIGINT)
        exit_codes = {n: stop_code(p) for n, p in procs.items()}
        node.destroy_node()
        rclpy.try_shutdown()
    flips = flip_times(node.rec)
    rms, worst, track = errors(node.rec, node.script_start_s, node.script_end_s)
    lines = ['', 'demo summary', '============']
    for caption, _start, elapsed, ok in steps:
        lines.append(f'  {"ok  " if ok else "FAIL"} {elapsed:6.2f} s  {caption}')
    if flips:
        f = np.asarray(flips)
        lines.append(f'  segment flips: {f.size}, median {np.median(f):.2f} s, 90% within '
                     f'{np.percentile(f, 90):.2f} s, slowest {f.max():.2f} s')
    if args.sim_time:
        lines.append(f"  on the sim's clock at {args.rate_factor:g}x real time; the figures "
                     f"below from {node.script_start_s:g} to {node.script_end_s:g} s of it")
    lines.append(f'  estimate against truth: RMS {rms:.2f} degC, max {worst:.2f} degC')
    lines.append(f'  tracking (idle segments, setpoint - truth): mean {track:.2f} degC')
    lines.append(f'  exit codes after SIGINT: {exit_codes}')
    if node.rec.state_t and node.rec.truth_t:
        plot(node.rec, out / 'demo.png')
        lines.append(f'  figure: {out / "demo.png"}')
    text = '\n'.join(lines)
    print(text)
    (out / 'summary.txt').write_text(text + '\n')
    return code if not any(exit_codes.values()) else 1


if __name__ == '__main__':
    sys.exit(main())
