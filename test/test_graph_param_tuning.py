"""Graph test: per-node parameter tuning as a user does it, with `ros2 param` on a running graph.

sim_base, sim_whiskers and the FSM run as separate processes started with `ros2 run`; the test
changes the FSM's FWD_1 speed with `ros2 param set` (the project's ros2 fallback, a subprocess)
and watches /cmd_vel: the next FWD_1 step drives at the new speed, as the README's parameter
table says ("live, next step"). An out-of-range value is refused with the node's reason and
leaves the speed as it was.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import Twist
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor

DOMAIN_ID = 120
ROOT = Path(__file__).resolve().parent.parent
FALLBACK = ROOT / 'tools' / 'ros2_fallback'


def ros2_env() -> dict[str, str]:
    path = os.pathsep.join([str(FALLBACK), os.environ.get('PYTHONPATH', '')])
    return dict(os.environ, ROS_DOMAIN_ID=str(DOMAIN_ID), PYTHONPATH=path,
                ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', PYTHONUNBUFFERED='1')


def ros2(*args: str, timeout: float = 60.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, '-m', 'ros2_fallback', *args], env=ros2_env(),
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture
def graph(tmp_path: Path):
    nodes = {
        'sim_base': ['create_base', 'sim_base', '--ros-args', '-p', 'real_time_factor:=1.0'],
        'sim_whiskers': ['whisker_driver', 'sim_whiskers', '--ros-args',
                         '-p', 'use_sim_time:=true'],
        'fsm': ['whisker_fsm', 'fsm', '--ros-args', '-p', 'use_sim_time:=true'],
    }
    procs = []
    try:
        for name, args in nodes.items():
            log = open(tmp_path / f'{name}.log', 'w')    # noqa: SIM115 - the process owns it
            procs.append(subprocess.Popen(
                [sys.executable, '-m', 'ros2_fallback', 'run', *args], env=ros2_env(),
                stdout=log, stderr=subprocess.STDOUT, start_new_session=True))
        yield tmp_path
    finally:
        for proc in procs:
            if proc.poll() is None:
                os.killpg(proc.pid, signal.SIGINT)
        for proc in procs:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def test_fsm_speed_set_live_applies_on_the_next_step(graph: Path) -> None:
    ctx = Context()
    rclpy.init(context=ctx, domain_id=DOMAIN_ID)
    node = rclpy.create_node('cmd_vel_probe', context=ctx)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    speeds: list[tuple[float, float]] = []
    node.create_subscription(Twist, '/cmd_vel',
                             lambda m: speeds.append((time.monotonic(), m.linear.x)), 10)

    def spin_until(predicate, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
            if predicate():
                return True
        return False

    def driven_at(speed: float, since: float) -> bool:
        return any(t >= since and abs(v - speed) < 1e-6 for t, v in speeds)

    try:
        # The FSM leaves STOPPED and drives FWD_1 at its default 0.05 m/s.
        assert spin_until(lambda: driven_at(0.05, 0.0), 90.0), (
            f'no FWD_1 at 0.05 m/s on /cmd_vel; saw {sorted({v for _, v in speeds})}; logs in '
            f'{graph}')
        got = ros2('param', 'get', '/fsm', 'fwd1_speed')
        assert got.returncode == 0 and 'Double value is: 0.05' in got.stdout, got

        refused = ros2('param', 'set', '/fsm', 'fwd1_speed', '5.0')
        assert refused.returncode == 1
        assert 'Setting parameter failed' in refused.stdout + refused.stderr

        changed_at = time.monotonic()
        done = ros2('param', 'set', '/fsm', 'fwd1_speed', '0.08')
        assert done.returncode == 0 and 'Set parameter successful' in done.stdout, done
        # The next FWD_1 step (every 0.5 s of driving, after any BACK/TURN) uses 0.08 m/s.
        assert spin_until(lambda: driven_at(0.08, changed_at), 60.0), (
            f'speeds since the change: {sorted({v for t, v in speeds if t >= changed_at})}')
        assert 'Double value is: 0.08' in ros2('param', 'get', '/fsm', 'fwd1_speed').stdout
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=ctx)
