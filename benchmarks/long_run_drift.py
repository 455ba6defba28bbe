"""How the filter holds up over long runs (a script): offline trials of the live mapper's
defaults (`improved_100`) and a few changes, at several durations, in the paper's arena.

The same offline cores as `ros2 run whisker_slam evaluate` (whisker_slam.offline); for each
setting, seed and duration it prints the eq. 6 map error (blank map 0.260), the pose RMSE over
the run and the final position error. A one-hour trial takes about 100 s of wall time per core.

    source tools/env.sh
    PYTHONPATH=create_base:whisker_driver:whisker_fsm:whisker_slam:whisker_templates:$PYTHONPATH \\
        python benchmarks/long_run_drift.py [--durations 360 3600] [--seeds 1 2 3] \\
        [--settings defaults noise_2pc particles_300 noise_2pc_particles_300] [--workers 2]
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import os
from pathlib import Path
import sys

_ROOT = Path(__file__).resolve().parents[1]
for _pkg in ('create_base', 'whisker_driver', 'whisker_fsm', 'whisker_slam', 'whisker_templates'):
    if str(_ROOT / _pkg) not in sys.path:
        sys.path.insert(0, str(_ROOT / _pkg))

from whisker_slam.evaluate_cli import variant_config  # noqa: E402
from whisker_slam.offline import run_offline_trial  # noqa: E402

#: name -> (mapper parameter overrides, particle count) on top of the live defaults.
MATCHED_NOISE = {'trans_noise': 0.02, 'rot_noise': 0.02}     # the simulated odometry's 2 %
SETTINGS: dict[str, tuple[dict, int]] = {
    'defaults': ({}, 100),
    'noise_2pc': (MATCHED_NOISE, 100),
    'particles_300': ({}, 300),
    'noise_2pc_particles_300': (MATCHED_NOISE, 300),
    'log_odds_limit_3': ({'blob_log_odds_limit': 3.0}, 100),
}


def run_one(job: tuple[str, str, int, float]) -> tuple[str, str, int, float, float, float,
                                                        float, float]:
    setting, method, seed, duration = job
    overrides, particles = SETTINGS[setting]
    cfg = variant_config('improved_100', method=method, seed=seed, duration_s=duration,
                         num_particles=particles)
    cfg.mapper.update(overrides)
    r = run_offline_trial(cfg)
    return (setting, method, seed, duration, r.map_error, r.pose_rmse_m, r.final_pose_error_m,
            r.wall_s)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--durations', type=float, nargs='+', default=[360.0, 3600.0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3])
    parser.add_argument('--settings', nargs='+', choices=sorted(SETTINGS),
                        default=['defaults', 'noise_2pc', 'particles_300',
                                 'noise_2pc_particles_300'])
    parser.add_argument('--method', default='blob', choices=['blob', 'geometric', 'template'])
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    jobs = [(s, args.method, seed, d) for s in args.settings for d in args.durations
            for seed in args.seeds]
    print('| setting | method | seed | sim s | map error | pose RMSE m | final error m | wall s |')
    print('|---|---|---|---|---|---|---|---|')
    with ProcessPoolExecutor(args.workers) as pool:
        for s, method, seed, d, err, rmse, final, wall in pool.map(run_one, jobs):
            print(f'| {s} | {method} | {seed} | {d:.0f} | {err:.4f} | {rmse:.3f} | {final:.3f} '
                  f'| {wall:.0f} |', flush=True)


if __name__ == '__main__':
    main()
