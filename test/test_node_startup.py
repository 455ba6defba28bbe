"""Every node, started as `ros2 run` would start it, refuses a wrongly typed parameter override
with one clear FATAL line and exit code 1, never a traceback; a bad arena file is not fatal."""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from ament_index_python.packages import get_package_prefix
import pytest

DOMAIN_ID = 78
WRONG_OVERRIDES = [
    ('create_base', 'sim_base', 'real_time_factor:=2'),          # int for a double
    ('create_base', 'base', 'model:=create3'),                   # not a Create model
    ('whisker_driver', 'sim_whiskers', 'noise_std:=loud'),       # string for a double
    ('whisker_driver', 'driver', 'baud:=fast'),                  # string for an int
    ('whisker_templates', 'collect', 'record_s:=2'),             # int for a double
    ('whisker_templates', 'classifier', 'min_samples:=few'),     # string for an int
    ('whisker_fsm', 'fsm', 'safety_threshold:=2000'),             # int for a double
    ('whisker_slam', 'mapper', 'num_particles:=many'),            # string for an int
    ('whisker_slam', 'recorder', 'discovery_period_s:=1'),        # int for a double
    ('whisker_slam', 'viz', 'strain_log_rate_hz:=fast'),          # string for a double
]


@pytest.mark.parametrize(('package', 'executable', 'override'), WRONG_OVERRIDES)
def test_wrong_parameter_type_is_refused_cleanly(package: str, executable: str,
                                                 override: str, tmp_path: Path) -> None:
    exe = Path(get_package_prefix(package)) / 'lib' / package / executable
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    result = subprocess.run([str(exe), '--ros-args', '-p', override], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=60)
    output = result.stdout + result.stderr
    assert result.returncode == 1, output
    assert 'FATAL' in output and override.split(':=')[0] in output, output
    assert 'Traceback' not in output, output


def test_sim_base_with_a_bad_arena_file_stays_up_idle_and_starts_when_one_is_set(
        tmp_path: Path) -> None:
    """A broken arena file is reported, not fatal: the process stays up, and `ros2 param set`
    of a valid arena starts the simulation (ros2 here is tools/ros2_fallback, or ros2cli)."""
    broken = tmp_path / 'broken_arena.yaml'
    broken.write_text('name: broken\nwalls: [[0, 0], [1\n')
    exe = Path(get_package_prefix('create_base')) / 'lib' / 'create_base' / 'sim_base'
    env = dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')
    fallback = Path(__file__).resolve().parents[1] / 'tools' / 'ros2_fallback'
    env['PYTHONPATH'] = os.pathsep.join(p for p in (str(fallback), env.get('PYTHONPATH')) if p)
    log_path = tmp_path / 'sim_base.log'
    with log_path.open('w') as log:
        proc = subprocess.Popen([str(exe), '--ros-args', '-p', f'arena:={broken}'], cwd=tmp_path,
                                env=env, stdout=log, stderr=subprocess.STDOUT)

    def param_set(value: str) -> str:
        result = subprocess.run([sys.executable, '-m', 'ros2_fallback', 'param', 'set',
                                 '/sim_base', 'arena', value], env=env, capture_output=True,
                                text=True, timeout=60)
        return result.stdout + result.stderr

    def wait_for_log(text: str, timeout_s: float) -> str:
        deadline = time.monotonic() + timeout_s
        while text not in log_path.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, log_path.read_text()
            time.sleep(0.2)
        return log_path.read_text()

    try:
        wait_for_log('no simulation', 30.0)
        time.sleep(1.0)
        assert proc.poll() is None, log_path.read_text()
        first = log_path.read_text()
        assert f'{broken}: not valid YAML' in first and 'line' in first, first
        assert 'Traceback' not in first, first
        refused = param_set('nowhere')
        assert 'Setting parameter failed' in refused and 'no packaged arena' in refused, refused
        accepted = param_set('open_2m5')
        assert 'Set parameter successful' in accepted, accepted
        started = wait_for_log("arena 'open_2m5'", 10.0)
        assert "arena 'open_2m5'" in started, started
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=15)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, log_path.read_text()
