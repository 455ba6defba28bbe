"""Running `ros2` (python -m ros2_fallback) and project nodes as separate processes, the way a
user does, for the ros2_fallback tests. Every process started here is stopped by `stop`."""

from __future__ import annotations

from collections.abc import Callable
import os
from pathlib import Path
import signal
import subprocess
import sys
import tempfile
import time

import pytest

FALLBACK_DIR = Path(__file__).resolve().parents[1]
ROOT = FALLBACK_DIR.parents[1]
# The tests import ros2_fallback too, also when PYTHONPATH lacks tools/ros2_fallback.
if str(FALLBACK_DIR) not in sys.path:
    sys.path.insert(0, str(FALLBACK_DIR))

# A tiny publisher of std_msgs/String 'hello N' on /chatter at 20 Hz (reliable, volatile).
TALKER = """
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String
node = None
try:
    rclpy.init()
    node = rclpy.create_node('talker')
    pub = node.create_publisher(String, '/chatter', 10)
    count = [0]
    def tick():
        count[0] += 1
        pub.publish(String(data=f'hello {count[0]}'))
    node.create_timer(0.05, tick)
    rclpy.spin(node)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    if node is not None:
        node.destroy_node()
    rclpy.try_shutdown()
"""


def cli_env(domain_id: int) -> dict[str, str]:
    """This environment (that of `source tools/env.sh`) on `domain_id`, with ros2_fallback
    importable."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain_id), ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST',
               PYTHONUNBUFFERED='1')
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(FALLBACK_DIR), env.get('PYTHONPATH', '')) if p)
    return env


def ros2(*args: str, domain_id: int, timeout: float = 60.0) -> subprocess.CompletedProcess:
    """`ros2 ARGS...` to completion (stdout, stderr as text)."""
    return subprocess.run([sys.executable, '-m', 'ros2_fallback', *args], env=cli_env(domain_id),
                          capture_output=True, text=True, timeout=timeout, check=False)


def require_installed(package: str, executable: str) -> None:
    """Skip unless the workspace's `package` with `executable` is built and on the ament path
    (tests run after `source tools/env.sh`)."""
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    if not any((Path(p) / 'lib' / package / executable).is_file() for p in prefixes if p):
        pytest.skip(f'{package} {executable} is not installed: tools/setup.sh {package}, then '
                    'source tools/env.sh')


class Background:
    """A process started with its output in a temporary file (no pipe to fill up)."""

    def __init__(self, argv: list[str], env: dict[str, str]) -> None:
        self.log = tempfile.TemporaryFile(mode='w+')
        self.process = subprocess.Popen(argv, env=env, stdout=self.log,
                                        stderr=subprocess.STDOUT, text=True)

    @property
    def pid(self) -> int:
        return self.process.pid

    def output(self) -> str:
        self.log.flush()
        self.log.seek(0)
        return self.log.read()

    def interrupt(self, timeout: float = 10.0) -> int:
        """Ctrl-C, then the exit code (SIGKILL if it does not stop within `timeout`)."""
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGINT)
            try:
                self.process.wait(timeout)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait(5.0)
        return self.process.returncode

    def stop(self) -> None:
        self.interrupt()
        self.log.close()


def start_ros2(*args: str, domain_id: int) -> Background:
    return Background([sys.executable, '-m', 'ros2_fallback', *args], cli_env(domain_id))


def start_talker(domain_id: int) -> Background:
    return Background([sys.executable, '-c', TALKER], cli_env(domain_id))


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll `condition` (each call may take seconds: it runs `ros2`) until true; fail after
    `timeout` seconds naming `what`."""
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            pytest.fail(f'timed out after {timeout} s waiting for {what}')
        time.sleep(0.2)


def lines(text: str) -> list[str]:
    return text.splitlines()
