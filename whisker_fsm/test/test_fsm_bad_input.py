"""The fsm node refuses bad input over DDS (domains 122-123): NaN/inf strain, wrong-size,
duplicate and out-of-order blocks, odometry jumps and NaN odometry are counted on /diagnostics,
never crash the node, and NaN/inf samples give no contact."""

from __future__ import annotations

import math

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from rclpy.parameter import Parameter
from test_fsm_node import BLOCK, Graph, W
from whisker_msgs.msg import FsmTransition


class Diagnostics:
    """Collects the fsm node's /diagnostics statuses."""

    def __init__(self, graph: Graph) -> None:
        self.statuses: list[DiagnosticStatus] = []
        graph.driver.create_subscription(DiagnosticArray, '/diagnostics', self._on_array, 10)

    def _on_array(self, msg: DiagnosticArray) -> None:
        self.statuses.extend(s for s in msg.status if s.name == 'fsm')

    def latest(self) -> dict[str, str]:
        return {kv.key: kv.value for kv in self.statuses[-1].values} if self.statuses else {}

    def count(self, key: str) -> int:
        return int(self.latest().get(key, 0))


def publish_odom(graph: Graph, x: float) -> None:
    odom = Odometry()
    odom.header.stamp = graph.driver.get_clock().now().to_msg()
    odom.header.frame_id = 'odom'
    odom.pose.pose.position.x = x
    odom.pose.pose.orientation.w = 1.0
    graph.driver.odom_pub.publish(odom)


def test_bad_strain_and_odometry_are_counted_and_harmless():
    graph = Graph(122)
    try:
        d, node = graph.driver, graph.node
        diagnostics = Diagnostics(graph)
        d.publish_info()
        graph.spin(1.5, until=lambda: any(t.state_name == 'FWD_1' for t in d.transitions)
                   and diagnostics.statuses)
        assert any(t.state_name == 'FWD_1' for t in d.transitions)
        assert diagnostics.latest()['state'] == 'FWD_1'
        assert diagnostics.count('rejected_total') == 0

        # Strain that would be a contact (and past the safety threshold) if read as a value:
        # +inf and -inf on whisker 1, NaN on whisker 2, for ten blocks (50 ms), in sequence.
        rng = np.random.default_rng(7)
        for k in range(10):
            h = rng.normal(0.0, 3.0, (BLOCK, W))
            h[:, 1] = math.inf if k % 2 else -math.inf
            h[::3, 2] = math.nan
            d.strain_pub.publish(d.strain_message(h))
        # The step that held them says whisker 1 did not sense (neither contact nor no
        # contact) while whisker 0 did, and reports no contact.
        n_obs = len(d.observations)
        graph.spin(1.2, until=lambda: len(d.observations) > n_obs)
        assert len(d.observations) > n_obs
        obs = d.observations[n_obs]
        assert not obs.sensing[1] and obs.sensing[0] and obs.sensing[3]
        assert not any(obs.contact)
        # A block of the wrong size, one sent twice, and one that arrives after its successor.
        bad = d.strain_message()
        bad.horizontal = bad.horizontal[:-W]
        d.strain_pub.publish(bad)
        twice = d.strain_message()
        d.strain_pub.publish(twice)
        d.strain_pub.publish(twice)
        older, newer = d.strain_message(), d.strain_message()
        d.strain_pub.publish(newer)
        d.strain_pub.publish(older)
        # Odometry: a 3 m spike and a NaN pose, with the 50 Hz stream paused so that nothing
        # but the gate could hide them; the FSM keeps its last good pose.
        d.publish_odom = lambda dt: None
        good = node._fsm._odom.copy()
        publish_odom(graph, d.x + 3.0)
        publish_odom(graph, math.nan)
        graph.spin(1.0, until=lambda: node.rejection_counts['odom_non_finite'] > 0)
        assert node.rejection_counts['odom_jump'] == 1
        np.testing.assert_allclose(node._fsm._odom, good)
        del d.publish_odom

        keys = ('rejected_strain_non_finite', 'rejected_strain_shape',
                'rejected_strain_duplicate', 'rejected_strain_out_of_order',
                'rejected_odom_jump', 'rejected_odom_non_finite')
        graph.spin(4.0, until=lambda: all(diagnostics.count(k) > 0 for k in keys))
        latest = diagnostics.latest()
        assert all(diagnostics.count(k) > 0 for k in keys), latest
        # NaN/inf counted in samples: all ten blocks' samples had a non-finite whisker 1.
        assert diagnostics.count('rejected_strain_non_finite') == 10 * BLOCK
        assert diagnostics.count('rejected_strain_shape') == 1
        assert diagnostics.count('rejected_strain_duplicate') == 1
        assert diagnostics.count('rejected_strain_out_of_order') == 1
        assert any(s.level == DiagnosticStatus.WARN and 'rejected' in s.message
                   for s in diagnostics.statuses)
        for key in ('strain_blocks', 'strain_gaps', 'missing_samples', 'watchdog_stops',
                    'last_strain_age_s', 'state'):
            assert key in latest
        # The wrong-size block's samples are a gap (the refused block was never used).
        assert diagnostics.count('strain_gaps') >= 1
        assert diagnostics.count('missing_samples') >= BLOCK

        # The node lives on: strain keeps being used, steps keep coming.
        blocks = node.strain_blocks
        steps = len(d.observations)
        graph.spin(1.2, until=lambda: len(d.observations) > steps + 1)
        assert node.strain_blocks > blocks + 50
        assert len(d.observations) > steps
        # No contact ever came from the NaN/inf samples (the noise elsewhere is far below the
        # threshold): no HIT_1 or ABORT, no contact flag, no infinite magnitude.
        assert not any(t.state in (FsmTransition.HIT_1, FsmTransition.ABORT)
                       for t in d.transitions)
        assert not any(any(o.contact) for o in d.observations)
        assert not any(np.isinf(t.strain_magnitude).any() for t in d.transitions)
        # The odometry spike never reached the FSM: every reported pose is near the truth.
        assert all(abs(o.odom_pose.position.x - d.x) < 0.5 for o in d.observations)
        assert all(abs(o.delta_trans) < 0.1 for o in d.observations)
    finally:
        graph.close()


def test_missing_strain_is_an_error_and_the_jump_limit_is_validated():
    graph = Graph(123)
    try:
        d, node = graph.driver, graph.node
        diagnostics = Diagnostics(graph)
        graph.spin(1.3, until=lambda: diagnostics.statuses)
        assert diagnostics.statuses[-1].level == DiagnosticStatus.WARN   # no geometry yet
        assert diagnostics.latest()['last_strain_age_s'] == 'never'

        for bad in (Parameter('max_odom_jump_m', value=math.nan),
                    Parameter('max_odom_jump_m', value=1),
                    Parameter('max_odom_jump_m', value=-0.1)):
            assert not node.set_parameters([bad])[0].successful, bad.value
        assert node.set_parameters([Parameter('max_odom_jump_m', value=0.05)])[0].successful

        d.publish_info()
        graph.spin(1.0, until=lambda: any(t.state_name == 'FWD_1' for t in d.transitions))
        # A 0.2 m jump is now refused.
        publish_odom(graph, d.x + 0.2)
        graph.spin(1.5, until=lambda: diagnostics.count('rejected_odom_jump') > 0)
        assert diagnostics.count('rejected_odom_jump') >= 1
        assert diagnostics.latest()['max_odom_jump_m'] == '0.05'

        d.streaming = False
        graph.spin(3.0, until=lambda: diagnostics.statuses
                   and diagnostics.statuses[-1].level == DiagnosticStatus.ERROR)
        status = diagnostics.statuses[-1]
        assert status.level == DiagnosticStatus.ERROR, status.message
        assert diagnostics.latest()['state'] == 'STOPPED'
        assert diagnostics.count('watchdog_stops') == 1
        assert float(diagnostics.latest()['last_strain_age_s']) > 0.2

        # Strain back: moving again, no longer an error.
        d.resume_stream()
        n = len(diagnostics.statuses)
        graph.spin(5.0, until=lambda: len(diagnostics.statuses) > n
                   and diagnostics.statuses[-1].level != DiagnosticStatus.ERROR)
        assert diagnostics.statuses[-1].level != DiagnosticStatus.ERROR
        assert diagnostics.latest()['state'] != 'STOPPED'
    finally:
        graph.close()


if __name__ == '__main__':
    pytest.main([__file__, '-q'])
