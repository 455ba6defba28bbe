"""How the filter holds up over long runs (a script): offline trials of the live mapper's
defaults (`improved_100`) and a few changes, at several durations, in the paper's arena.

The same offline cores as `ros2 run whisker_slam evaluate` (whisker_slam.offline); for each
setting, seed and duration it prints the eq. 6 map error (blank map 0.260), the pose RMSE over
the run and the final position error, and two more scores of the map (see `map_scores`): against
the unsmoothed ground truth, and the eq. 6 score of a perfect map of the same explored cells.
A one-hour trial takes about 100 s of wall time per core. The setting `true_poses` maps at the
robot's true poses instead of the filter's: the bound that better localisation alone could reach.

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
    'gain_2': ({'likelihood_gain': 2.0}, 100),
    'gain_3': ({'likelihood_gain': 3.0}, 100),
    'gain_5': ({'likelihood_gain': 5.0}, 100),
    'gain_3_noise_2pc': ({'likelihood_gain': 3.0, **MATCHED_NOISE}, 100),
}


#: Not a filter setting: the live defaults' mapping method fused at the robot's true poses, the
#: map error localisation cannot beat (pose errors are 0 by construction).
TRUE_POSES = 'true_poses'


def map_scores(prob, explored, cfg) -> tuple[float, float, float]:
    """Three scores of one final map (unexplored cells at 0.3 in each):

    - eq. 6: against the paper's smoothed ground truth;
    - against the unsmoothed (0/1) ground truth;
    - eq. 6 of the perfect map of the same explored cells (the 0/1 truth there): what a map
      that is certain and right would score, since eq. 6 charges certainty near walls.
    """
    import numpy as np

    from create_base.arena import ground_truth_grid, load_arena
    from whisker_slam import offline
    from whisker_slam.evaluation import map_error

    arena = load_arena(cfg.arena)
    grid = offline.grid_spec_from(offline.mapper_values(cfg, list(arena.start_pose)))
    smooth = ground_truth_grid(arena, grid)
    binary = ground_truth_grid(arena, grid, smoothed=False)
    return (map_error(prob, smooth, explored), map_error(prob, binary, explored),
            map_error(np.where(explored, binary, 0.3), smooth))


def true_pose_map(cfg):
    """(probabilities, explored) of the map `cfg`'s method makes from the true path."""
    import numpy as np

    from create_base.arena import load_arena
    from whisker_slam import offline
    from whisker_slam.evaluation import EXPLORED_EPS

    arena = load_arena(cfg.arena)
    robot = offline.RobotSim(arena, odom_trans_noise=cfg.odom_noise,
                             odom_rot_noise=cfg.odom_noise, seed=cfg.seed)
    g = robot.geometry
    geometry = offline.WhiskerGeometry(g.base_x, g.base_y, g.yaw, g.length)
    fsm = offline.ExplorationFsm(offline.FsmParams(**cfg.fsm), geometry,
                                 np.random.default_rng(cfg.seed + 2))
    values = offline.mapper_values(cfg, [float(v) for v in arena.start_pose])
    grid = offline.grid_spec_from(values)
    templates = (offline.load_template_file(values['template_file'])
                 if cfg.method == 'template' else None)
    method = offline.make_mapping_method(values, templates, robot.sample_rate_hz)
    log_odds = np.zeros((1, grid.height, grid.width), dtype=np.float32)
    for tick, events in offline.drive(robot, fsm, cfg.duration_s):
        for event in events:
            if isinstance(event, offline.FsmObservation):
                method.fuse(log_odds, np.asarray(tick.pose, dtype=float)[np.newaxis],
                            offline.observation_from_fsm(event, geometry), grid)
    lo = log_odds[0].astype(float)
    return 1.0 / (1.0 + np.exp(-lo)), np.abs(lo) > EXPLORED_EPS


def run_one(job: tuple[str, str, int, float]) -> tuple:
    """(setting, method, seed, duration, the three map_scores, pose RMSE, final position
    error, wall s) of one trial."""
    import time

    setting, method, seed, duration = job
    started = time.monotonic()
    if setting == TRUE_POSES:
        cfg = variant_config('improved_100', method=method, seed=seed, duration_s=duration)
        prob, explored = true_pose_map(cfg)
        rmse = final = 0.0
    else:
        overrides, particles = SETTINGS[setting]
        cfg = variant_config('improved_100', method=method, seed=seed, duration_s=duration,
                             num_particles=particles)
        cfg.mapper.update(overrides)
        r = run_offline_trial(cfg)
        prob, explored, rmse, final = (r.probabilities, r.explored, r.pose_rmse_m,
                                       r.final_pose_error_m)
    return (setting, method, seed, duration, *map_scores(prob, explored, cfg), rmse, final,
            time.monotonic() - started)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--durations', type=float, nargs='+', default=[360.0, 3600.0])
    parser.add_argument('--seeds', type=int, nargs='+', default=[1, 2, 3])
    parser.add_argument('--settings', nargs='+', choices=sorted([*SETTINGS, TRUE_POSES]),
                        default=['defaults', 'noise_2pc', 'particles_300',
                                 'noise_2pc_particles_300'])
    parser.add_argument('--method', default='blob', choices=['blob', 'geometric', 'template'])
    parser.add_argument('--workers', type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    jobs = [(s, args.method, seed, d) for s in args.settings for d in args.durations
            for seed in args.seeds]
    print('| setting | method | seed | sim s | map error | vs unsmoothed | perfect map '
          '| pose RMSE m | final error m | wall s |')
    print('|---|---|---|---|---|---|---|---|---|---|')
    with ProcessPoolExecutor(args.workers) as pool:
        for s, method, seed, d, err, binary, perfect, rmse, final, wall in pool.map(run_one,
                                                                                   jobs):
            print(f'| {s} | {method} | {seed} | {d:.0f} | {err:.4f} | {binary:.4f} '
                  f'| {perfect:.4f} | {rmse:.3f} | {final:.3f} | {wall:.0f} |', flush=True)


if __name__ == '__main__':
    main()
