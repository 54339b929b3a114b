#!/usr/bin/env python3
"""Runs benchmark scenes with `usph run --stats` and prints a Markdown table of the medians.

usage: bench.py [--usph build/bin/usph] [--runs 3] [--threads 2] [--end-time 0.05] SCENE...

Each scene runs --runs times (the machine's noise shows as the spread of the run medians); a
run's figures leave out its first step (buffer growth). Needs python3 (standard library)."""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile


def run_once(usph, scene, threads, end_time, work):
    stats = os.path.join(work, 'stats.json')
    command = [usph, 'run', scene, '--threads', str(threads), '--end-time', str(end_time), '-q',
               '--stats', stats, '--out', os.path.join(work, 'frames')]
    result = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if result.returncode != 0:
        sys.exit(f'bench.py: {" ".join(command)} failed:\n{result.stderr}')
    with open(stats) as f:
        return json.load(f)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('scenes', nargs='+')
    parser.add_argument('--usph', default='build/bin/usph')
    parser.add_argument('--runs', type=int, default=3)
    parser.add_argument('--threads', type=int, default=2)
    parser.add_argument('--end-time', type=float, default=0.05)
    args = parser.parse_args()
    print('| scene | particles | ms per step (median; runs' + "'" + ' range) | neighbor search ms | groups ms | '
          'mean neighbors | pairs per second | bytes per particle |')
    print('|---|---|---|---|---|---|---|---|')
    for scene in args.scenes:
        with tempfile.TemporaryDirectory() as work:
            runs = [run_once(args.usph, scene, args.threads, args.end_time, work) for _ in range(args.runs)]
        medians = [r['ms_per_step']['median'] for r in runs]
        middle = sorted(runs, key=lambda r: r['ms_per_step']['median'])[len(runs) // 2]  # the median run
        groups = ', '.join(f'{g["ms_per_step"]:.2f}' for g in middle['groups'])
        print(f'| `{scene}` | {middle["particles"]:,} | {statistics.median(medians):.2f} '
              f'({min(medians):.2f}–{max(medians):.2f}) | {middle["neighbor_search_ms_per_step"]:.2f} | {groups} | '
              f'{middle["mean_neighbors"]:.1f} | {middle["pairs_per_second"]:.3g} | {middle["bytes_per_particle"]:.0f} |')
        sys.stdout.flush()


if __name__ == '__main__':
    main()
