"""Run every benchmark, print the figures as a table, write bench/results.json.

Each ``bench/bench_*.py`` module has ``run() -> dict[str, float]`` returning named figures
(medians of repeated measurements within one run). A benchmark that raises is reported and
the others still run; no figure ever fails the test suite.
"""

from __future__ import annotations

import argparse
import importlib
import json
import pathlib
import sys
import time
import traceback

HERE = pathlib.Path(__file__).resolve().parent


def main() -> int:
    parser = argparse.ArgumentParser(prog='python -m bench', description=__doc__)
    parser.add_argument('only', nargs='*', help='run only these modules (e.g. bench_codec)')
    parser.add_argument('-o', '--output', default=str(HERE / 'results.json'))
    args = parser.parse_args()
    names = sorted(p.stem for p in HERE.glob('bench_*.py'))
    if args.only:
        names = [n for n in names if n in args.only or n.removeprefix('bench_') in args.only]
    output = pathlib.Path(args.output)
    results: dict[str, float] = {}
    if args.only and output.exists():
        results.update(json.loads(output.read_text()))   # keep the figures not re-measured
    failed = []
    for name in names:
        started = time.monotonic()
        print(f'-- {name}', flush=True)
        try:
            figures = importlib.import_module(f'bench.{name}').run()
        except Exception:  # noqa: BLE001 - report and go on with the other benchmarks
            traceback.print_exc()
            failed.append(name)
            continue
        results.update({k: float(v) for k, v in figures.items()})
        print(f'   {len(figures)} figure(s) in {time.monotonic() - started:.1f} s', flush=True)
    output.write_text(json.dumps(results, indent=2, sort_keys=True) + '\n')
    width = max((len(k) for k in results), default=10)
    print(f'\n{"figure":<{width}}  value')
    for key in sorted(results):
        print(f'{key:<{width}}  {results[key]:.6g}')
    print(f'\nwrote {output}' + (f'; failed: {", ".join(failed)}' if failed else ''))
    return 1 if failed else 0


if __name__ == '__main__':
    sys.exit(main())
