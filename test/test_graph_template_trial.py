"""Graph test: a short live trial with the template method (II-G), every node its own process.

The mapper loads the shipped template set, classifies the strain windows the FSM sends at the
end of each HIT_1 pair, and fuses eq. 4 edges; a late subscriber still gets /map.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
import re
import subprocess
import time

from ament_index_python.packages import get_package_prefix

from test_graph_trial import late_explored_map

DOMAIN_ID = 79
SIM_SECONDS = 90.0


def mapper_log_tail(run_dir: Path) -> str:
    """The end of the mapper's log, so a failure shows what the mapper was doing."""
    log = run_dir / 'logs' / 'mapper.log'
    return log.read_text()[-1500:] if log.is_file() else f'(no {log})'


def test_template_trial_maps_with_template_edges(tmp_path: Path) -> None:
    run_dir = tmp_path / 'run'
    exe = Path(get_package_prefix('whisker_slam')) / 'lib' / 'whisker_slam' / 'trial'
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    proc = subprocess.Popen(
        [str(exe), '--method', 'template', '--duration', str(SIM_SECONDS),
         '--real-time-factor', '2', '--seed', '4', '--out', str(run_dir),
         '--domain-id', str(DOMAIN_ID), '-p', 'mapper.log_every_n=1'],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, env=env, text=True)
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None and \
                not (run_dir / 'bag').exists():
            time.sleep(0.5)
        grid = late_explored_map(DOMAIN_ID, proc, timeout_s=40.0)
        assert grid is not None, 'a late subscriber did not get /map\n' + mapper_log_tail(run_dir)
        assert any(v >= 0 for v in grid.data), \
            'the latched map has no explored cell\n' + mapper_log_tail(run_dir)
        output, _ = proc.communicate(timeout=240.0)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, output
    summary = json.loads((run_dir / 'summary.json').read_text())
    assert summary['method'] == 'template'
    assert summary['sim_duration_s'] >= SIM_SECONDS
    assert all(code == 0 for code in summary['exit_codes'].values()), summary['exit_codes']
    assert summary['map_error'] < summary['random_map_error'], summary
    log = (run_dir / 'logs' / 'mapper.log').read_text()
    assert 'template mapping' in log and 'fallback' not in log.lower(), log[-2000:]
    counts = re.findall(r'(\d+) geometric \+ (\d+) template edges', log)
    assert counts, log[-2000:]
    assert int(counts[-1][1]) >= 1, f'no template edge in the trial: {counts[-1]}'
