"""`ros2 topic list | info | echo | hz` as a user runs them, against a talker and the mapper in
other processes (ROS domain 101)."""

from __future__ import annotations

import re

import pytest
from ros2_cli_helpers import (
    lines,
    require_installed,
    ros2,
    start_ros2,
    start_talker,
    wait_until,
)
import yaml

DOMAIN = 101
LIST_SPIN = ('--spin-time', '3.5')
HZ_REPORT = re.compile(r'average rate: (\d+\.\d{3})\n\tmin: (\d+\.\d{3})s max: (\d+\.\d{3})s '
                       r'std dev: (\d+\.\d{5})s window: (\d+)')
TALKER_HZ = 20.0


@pytest.fixture(scope='module')
def graph():
    """The mapper (started with `ros2 run`) and a 20 Hz talker on /chatter."""
    require_installed('whisker_slam', 'mapper')
    mapper = start_ros2('run', 'whisker_slam', 'mapper', domain_id=DOMAIN)
    talker = start_talker(DOMAIN)
    try:
        def both_listed() -> bool:
            topics = lines(ros2('topic', 'list', domain_id=DOMAIN).stdout)
            return '/map' in topics and '/chatter' in topics

        wait_until(both_listed, 60.0, '/map and /chatter in `ros2 topic list`')
        yield mapper, talker
    finally:
        talker.stop()
        mapper.stop()


def _blocks(text: str) -> list[dict]:
    """The YAML documents of an echo output (blocks ended by '---')."""
    assert text.endswith('---\n'), text[-200:]
    return [yaml.safe_load(block) for block in text.split('---\n')[:-1]]


def test_list_shows_names_and_types(graph) -> None:
    plain = lines(ros2('topic', 'list', *LIST_SPIN, domain_id=DOMAIN).stdout)
    assert {'/map', '/chatter', '/particles', '/fsm/observation'} <= set(plain)
    assert plain == sorted(plain)
    typed = lines(ros2('topic', 'list', '-t', *LIST_SPIN, domain_id=DOMAIN).stdout)
    assert '/map [nav_msgs/msg/OccupancyGrid]' in typed
    assert '/chatter [std_msgs/msg/String]' in typed
    assert [line.split(' [')[0] for line in typed] == plain


def test_info_counts_endpoints(graph) -> None:
    result = ros2('topic', 'info', '/map', domain_id=DOMAIN)
    assert result.returncode == 0, result.stderr
    assert lines(result.stdout) == ['Type: nav_msgs/msg/OccupancyGrid', 'Publisher count: 1',
                                    'Subscription count: 0']
    # the mapper subscribes /fsm/observation and nobody publishes it
    out = lines(ros2('topic', 'info', '/fsm/observation', domain_id=DOMAIN).stdout)
    assert out[1:] == ['Publisher count: 0', 'Subscription count: 1']


def test_info_verbose_lists_each_endpoint_with_its_qos(graph) -> None:
    out = ros2('topic', 'info', '-v', '/map', domain_id=DOMAIN).stdout
    assert out.startswith('Type: nav_msgs/msg/OccupancyGrid\n\nPublisher count: 1\n\n')
    publisher = out.split('Publisher count: 1\n\n')[1].split('Subscription count:')[0]
    assert 'Node name: mapper\n' in publisher
    assert 'Node namespace: /\n' in publisher
    assert 'Endpoint type: PUBLISHER\n' in publisher
    assert re.search(r'GID: ([0-9a-f]{2}\.){15}[0-9a-f]{2}\n', publisher)
    assert '  Reliability: RELIABLE\n' in publisher
    assert '  Durability: TRANSIENT_LOCAL\n' in publisher


def test_info_of_an_unknown_topic_fails(graph) -> None:
    result = ros2('topic', 'info', '/no_such_topic', '--timeout', '0.5', domain_id=DOMAIN)
    assert result.returncode == 1
    assert "Unknown topic '/no_such_topic'" in result.stderr


def test_late_echo_once_gets_the_latched_map(graph) -> None:
    # The mapper published its map once, at start-up, long before this subscriber existed.
    result = ros2('topic', 'echo', '--once', '/map', domain_id=DOMAIN)
    assert result.returncode == 0, result.stderr
    assert '\ninfo:\n' in result.stdout
    assert '  resolution: 0.05' in result.stdout
    [grid] = _blocks(result.stdout)
    assert grid['header']['frame_id'] == 'map'
    assert (grid['info']['width'], grid['info']['height']) == (50, 50)
    assert grid['info']['resolution'] == pytest.approx(0.05)
    # 2500 cells, shown truncated after the default 128 as ros2cli does
    assert len(grid['data']) == 129 and grid['data'][-1] == '...'
    assert all(isinstance(v, int) and -1 <= v <= 100 for v in grid['data'][:-1])


def test_echo_with_volatile_durability_does_not_get_the_latched_map(graph) -> None:
    result = ros2('topic', 'echo', '--once', '/map', '--qos-durability', 'volatile',
                  '--timeout', '3', domain_id=DOMAIN)
    assert result.returncode == 0, result.stderr
    assert result.stdout == ''


def test_echo_no_arr_full_length_and_field(graph) -> None:
    out = ros2('topic', 'echo', '--once', '--no-arr', '/map', domain_id=DOMAIN).stdout
    assert "data: '<sequence type: int8, length: 2500>'" in lines(out)
    [grid] = _blocks(ros2('topic', 'echo', '--once', '--full-length', '/map',
                          domain_id=DOMAIN).stdout)
    assert len(grid['data']) == 2500
    out = ros2('topic', 'echo', '--once', '/map', '--field', 'info.origin.position',
               domain_id=DOMAIN).stdout
    assert _blocks(out) == [{'x': -1.25, 'y': -1.25, 'z': 0.0}]
    result = ros2('topic', 'echo', '--once', '/map', '--field', 'info.nope', domain_id=DOMAIN)
    assert result.returncode == 1 and "Invalid field 'info.nope'" in result.stderr


def test_echo_prints_each_message_as_a_yaml_block(graph) -> None:
    result = ros2('topic', 'echo', '/chatter', 'std_msgs/msg/String', '--timeout', '2.5',
                  domain_id=DOMAIN)
    assert result.returncode == 0, result.stderr
    numbers = [int(block['data'].split()[1]) for block in _blocks(result.stdout)]
    assert len(numbers) >= 5
    assert numbers == list(range(numbers[0], numbers[0] + len(numbers)))     # none lost


def test_echo_of_an_unknown_topic_or_type_fails(graph) -> None:
    result = ros2('topic', 'echo', '/no_such_topic', '--spin-time', '0.3', domain_id=DOMAIN)
    assert result.returncode == 1
    assert 'WARNING: topic [/no_such_topic] does not appear to be published yet' in result.stdout
    assert 'Could not determine the type for the passed topic' in result.stderr
    result = ros2('topic', 'echo', '/chatter', 'std_msgs/msg/NoSuchType', domain_id=DOMAIN)
    assert result.returncode == 1 and 'The passed message type is invalid' in result.stderr


def test_hz_reports_the_talker_rate(graph) -> None:
    result = ros2('topic', 'hz', '/chatter', '--max-reports', '2', domain_id=DOMAIN)
    assert result.returncode == 0, result.stderr
    reports = HZ_REPORT.findall(result.stdout)
    assert len(reports) == 2, result.stdout
    for rate, low, high, std_dev, _window in reports:
        # (a loaded machine delays messages, never adds any)
        assert 0.5 * TALKER_HZ < float(rate) < 1.5 * TALKER_HZ
        # the mean interval lies between min and max (printed to 1 ms)
        assert float(low) - 0.0005 <= 1.0 / float(rate) <= float(high) + 0.0005
        assert float(std_dev) >= 0.0
    assert int(reports[1][4]) > int(reports[0][4])      # the window fills up


def test_hz_window_and_duration(graph) -> None:
    # Three reports end it; the duration only bounds a loaded machine's start-up and discovery.
    result = ros2('topic', 'hz', '/chatter', '--window', '5', '--max-reports', '3',
                  '--duration', '30', domain_id=DOMAIN)
    reports = HZ_REPORT.findall(result.stdout)
    assert reports, result.stdout
    assert len(reports) == 3, result.stdout
    assert all(int(window) <= 5 for *_, window in reports)
    assert int(reports[-1][4]) == 5
    result = ros2('topic', 'hz', '/no_such_topic', '--duration', '2', '--spin-time', '0.3',
                  domain_id=DOMAIN)
    assert result.returncode == 0
    assert 'WARNING: topic [/no_such_topic] does not appear to be published yet' in result.stdout
    assert 'average rate' not in result.stdout
