#!/usr/bin/env python3
"""The paper's Table 1 (Gissler et al., "An Architecture for Unified SPH") beside usph's figures.

usage: scenes/paper/table1.py [--usph build/bin/usph] [--steps 20] [--threads N] [--ghz G] [--only NAME]

Runs each of the paper's scenes present in scenes/paper/ (the candle is scenes/candle.json) with
`usph run --stats` for about --steps time steps, like scenes/bench/bench.py: a first run to one
max_step of simulated time measures the adaptive step, then, if that ran fewer steps, a second
run to --steps of those (the steps each run takes are shown),
and prints one Markdown table: particles, seconds per step (usph: the median step), seconds per
frame (usph: seconds per step x the run's steps per frame), cores x GHz, and core-seconds per
particle-step (seconds per step x cores / particles), the figure that compares across machines.
Scenes not written yet are listed with the paper's figures only. Run it on a quiet machine: the
figures are only as good as the machine is idle. Needs python3 (standard library)."""
import argparse
import json
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))

# name, scene file (relative to the repository), and the paper's Table 1 row: particles, seconds
# per step, seconds per frame, cores, GHz.
PAPER = [
    ('Densities', 'scenes/paper/densities_260k.json', 260000, 0.70, 240, 4, '2.66'),
    ('Ducky', 'scenes/paper/ducky_230k.json', 230000, 0.60, 40, 8, '3.0'),
    ('Horse', 'scenes/paper/horse_170k.json', 170000, 1.50, 70, 8, '3.0'),
    ('Candle', 'scenes/candle.json', 20000, 0.15, 27, 4, '2.66'),
    ('Dress', 'scenes/paper/dress_136k.json', 136000, 0.49, 35, 4, '2.66'),
]


def machine_ghz():
    """The highest clock /proc/cpuinfo reports, GHz (None when it says nothing)."""
    try:
        with open('/proc/cpuinfo') as f:
            mhz = [float(line.split(':')[1]) for line in f if line.startswith('cpu MHz')]
        return max(mhz) / 1000 if mhz else None
    except OSError:
        return None


def max_step(scene_file):
    with open(scene_file) as f:
        time = json.load(f).get('time', {})
    return time.get('fixed_step') or time.get('max_step', 1e-3)


def run_to(usph, scene_file, end_time, threads):
    with tempfile.TemporaryDirectory() as work:
        stats = os.path.join(work, 'stats.json')
        command = [usph, 'run', scene_file, '--threads', str(threads), '--end-time', f'{end_time:.9g}', '-q',
                   '--stats', stats, '--out', os.path.join(work, 'frames')]
        result = subprocess.run(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
        if result.returncode != 0:
            sys.exit(f'table1.py: {" ".join(command)} failed:\n{result.stderr}')
        with open(stats) as f:
            return json.load(f)


def run(usph, scene_file, steps, threads):
    """The statistics of a run of about `steps` steps."""
    probe = run_to(usph, scene_file, max_step(scene_file), threads)
    if probe['steps'] >= steps: return probe
    step = probe['simulated_time_s'] / max(probe['steps'], 1)
    return run_to(usph, scene_file, steps * step, threads)


def frame_rate(scene_file):
    with open(scene_file) as f:
        return json.load(f).get('output', {}).get('frame_rate', 30)


def cell(value, form):
    return '–' if value is None else format(value, form)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--usph', default=os.path.join(ROOT, 'build/bin/usph'))
    parser.add_argument('--steps', type=int, default=20, help='time steps per scene, about (default 20)')
    parser.add_argument('--threads', type=int, default=os.cpu_count())
    parser.add_argument('--ghz', type=float, default=None, help='this machine\'s clock (default: from /proc/cpuinfo)')
    parser.add_argument('--only', action='append', help='run only this scene (Densities, Ducky, ...; repeatable)')
    args = parser.parse_args()
    ghz = args.ghz or machine_ghz()
    print(f'usph: {args.threads} threads at {cell(ghz, ".2f")} GHz, about {args.steps} steps per scene\n')
    print('| scene | particles (paper / usph) | s per step (paper / usph) | s per frame (paper / usph) | '
          'cores × GHz (paper / usph) | core-s per particle-step (paper / usph) | usph steps run |')
    print('|---|---|---|---|---|---|---|')
    for name, scene, particles, step, frame, cores, paper_ghz in PAPER:
        paper_cost = step * cores / particles
        paper = (f'{particles:,}', f'{step:.2f}', f'{frame:g}', f'{cores}×{paper_ghz}', f'{paper_cost:.2e}')
        scene_file = os.path.join(ROOT, scene)
        if (args.only and name not in args.only) or not os.path.exists(scene_file):
            why = 'not run' if os.path.exists(scene_file) else f'`{scene}` not written yet'
            print(f'| {name} | {paper[0]} / – | {paper[1]} / – | {paper[2]} / – | {paper[3]} / – | {paper[4]} / – | {why} |')
            continue
        stats = run(args.usph, scene_file, args.steps, args.threads)
        seconds = stats['ms_per_step']['median'] / 1e3
        steps_per_frame = stats['steps'] / max(stats['simulated_time_s'] * frame_rate(scene_file), 1e-12)
        usph_cost = seconds * args.threads / stats['particles']
        print(f'| {name} | {paper[0]} / {stats["particles"]:,} | {paper[1]} / {seconds:.3g} | {paper[2]} / '
              f'{seconds * steps_per_frame:.3g} | {paper[3]} / {args.threads}×{cell(ghz, ".2f")} | {paper[4]} / '
              f'{usph_cost:.2e} | {stats["steps"]} |')
        sys.stdout.flush()


if __name__ == '__main__':
    main()
