"""The parts of ros2_fallback that need no DDS: message YAML, the hz statistics, echo's QoS
matching, parameter value conversion and files, and the argument parsing."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

from geometry_msgs.msg import Point, PoseArray
from nav_msgs.msg import OccupancyGrid
import pytest
from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
import ros2_cli_helpers  # noqa: F401 (puts ros2_fallback on sys.path)
from ros2_fallback.cli import build_parser
from ros2_fallback.direct import VerbError
import yaml

from ros2_fallback import messages, param, topic


def _grid(cells: int) -> OccupancyGrid:
    grid = OccupancyGrid()
    grid.header.frame_id = 'map'
    grid.info.width, grid.info.height, grid.info.resolution = cells, 1, 0.05
    grid.data = [i % 101 for i in range(cells)]
    return grid


def test_message_yaml_keeps_field_order_and_truncates_sequences() -> None:
    text = messages.message_to_yaml(_grid(200), truncate_length=128)
    assert list(yaml.safe_load(text)) == ['header', 'info', 'data']
    assert text.index('  frame_id: map\n') < text.index('info:\n') < text.index('data:\n')
    data = yaml.safe_load(text)['data']
    assert data[:128] == list(range(101)) + list(range(27)) and data[128:] == ['...']
    full = yaml.safe_load(messages.message_to_yaml(_grid(200)))
    assert len(full['data']) == 200
    assert full['info']['resolution'] == pytest.approx(0.05)


def test_no_arr_and_no_str_abbreviate_like_ros2cli() -> None:
    plain = messages.to_plain(_grid(7), no_arr=True, no_str=True)
    assert plain['data'] == '<sequence type: int8, length: 7>'
    assert plain['header']['frame_id'] == '<string length: <3>>'
    from geometry_msgs.msg import PoseWithCovariance
    plain = messages.to_plain(PoseWithCovariance(), no_arr=True)
    assert plain['covariance'] == '<array type: double[36]>'
    poses = PoseArray()
    poses.poses = [messages.message_class('geometry_msgs/msg/Pose')() for _ in range(3)]
    assert messages.to_plain(poses, no_arr=True)['poses'] == (
        '<sequence type: geometry_msgs/msg/Pose, length: 3>')


def test_nested_message_sequences_become_lists_of_dicts() -> None:
    poses = PoseArray()
    pose = messages.message_class('geometry_msgs/Pose')()
    pose.position = Point(x=1.5, y=-2.0, z=0.25)
    poses.poses = [pose, pose]
    plain = yaml.safe_load(messages.message_to_yaml(poses))
    assert [p['position'] for p in plain['poses']] == [{'x': 1.5, 'y': -2.0, 'z': 0.25}] * 2


@pytest.mark.parametrize('name', ['std_msgs/msg/NoSuchType', 'no_such_pkg/msg/X', 'String',
                                  'std_msgs/srv/String', ''])
def test_message_class_refuses_bad_names(name: str) -> None:
    with pytest.raises(ValueError, match='invalid'):
        messages.message_class(name)


def test_rate_meter_reports_once_per_second_with_ros2cli_statistics() -> None:
    meter = topic.RateMeter(window_size=100)
    period = 50_000_000                     # 20 Hz in ns
    reports = []
    for i in range(1, 50):                  # 2.45 s of messages
        meter.add(i * period + (0 if i % 2 else 10_000_000))    # alternate 40 / 60 ms
        text = meter.report()
        if text:
            reports.append(text)
    assert len(reports) == 2                # at 1 s and 2 s after the first interval
    rate, low, high, std, window = topic_report_numbers(reports[0])
    assert rate == pytest.approx(20.0, rel=0.01)
    assert (low, high) == (0.04, 0.06)
    assert std == pytest.approx(0.01, abs=1e-5)
    assert window > 0 and topic_report_numbers(reports[1])[4] > window


def topic_report_numbers(text: str) -> tuple[float, float, float, float, int]:
    import re
    match = re.fullmatch(r'average rate: (\S+)\n\tmin: (\S+)s max: (\S+)s std dev: (\S+)s '
                         r'window: (\d+)', text)
    assert match, text
    return (*(float(v) for v in match.groups()[:4]), int(match.group(5)))


def test_rate_meter_window_and_time_reset() -> None:
    meter = topic.RateMeter(window_size=3)
    for i in range(10):
        meter.add(1_000_000_000 + i * 100_000_000)
    assert len(meter.intervals) == 3
    meter.add(5)                            # time went backwards (a restarted sim clock)
    assert len(meter.intervals) == 0
    meter.add(0)                            # no time yet: ignored
    assert meter.last_ns == 5


def _offered(reliable: bool, latched: bool):
    return SimpleNamespace(
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


def test_echo_qos_matches_all_publishers(capsys) -> None:
    qos = topic.matching_qos([_offered(True, True)])
    assert (qos.reliability, qos.durability) == (ReliabilityPolicy.RELIABLE,
                                                 DurabilityPolicy.TRANSIENT_LOCAL)
    qos = topic.matching_qos([_offered(True, True), _offered(False, False)])
    assert (qos.reliability, qos.durability) == (ReliabilityPolicy.BEST_EFFORT,
                                                 DurabilityPolicy.VOLATILE)
    assert 'Some, but not all, publishers' in capsys.readouterr().out
    qos = topic.matching_qos([])            # nobody yet: sensor_data
    assert qos.reliability == ReliabilityPolicy.BEST_EFFORT and qos.depth == 5
    qos = topic.matching_qos([_offered(True, True)], durability='volatile', depth=3)
    assert (qos.durability, qos.depth) == (DurabilityPolicy.VOLATILE, 3)


def test_parameter_values_follow_the_declared_type() -> None:
    assert param.coerce(param.parse_text('1'), param.DOUBLE, '1') == 1.0
    assert isinstance(param.coerce(1, param.DOUBLE), float)
    assert param.coerce([1, 2], param.DOUBLE_ARRAY) == [1.0, 2.0]
    assert param.coerce(param.parse_text('true'), param.STRING, 'true') == 'true'
    assert param.coerce(1, param.INTEGER) == 1
    assert param.coerce(1.5, param.INTEGER) == 1.5          # not lossless: the node decides
    assert param.value_type(True) == param.BOOL
    assert param.value_type([1, 2.5]) == param.DOUBLE_ARRAY
    assert param.value_type([], param.INTEGER_ARRAY) == param.INTEGER_ARRAY
    with pytest.raises(ValueError, match='cannot be a parameter value'):
        param.value_type([1, 'a'])
    msg = param.parameter_value_msg([1, 2], param.DOUBLE_ARRAY)
    assert (msg.type, list(msg.double_array_value)) == (param.DOUBLE_ARRAY, [1.0, 2.0])
    assert param.python_value(msg) == [1.0, 2.0]
    assert param.parse_text('[unclosed') == '[unclosed'
    assert param.parse_text('') == ''


def test_nested_parameters_flatten_and_nest_back() -> None:
    values = {'a': 1, 'group.b': 2.0, 'group.inner.c': 'x'}
    assert param.nest(values) == {'a': 1, 'group': {'b': 2.0, 'inner': {'c': 'x'}}}
    assert param.flatten(param.nest(values)) == values


def test_parameter_files_select_the_node_sections(tmp_path: Path) -> None:
    path = tmp_path / 'p.yaml'
    path.write_text('/**:\n  ros__parameters:\n    a: 1\n    b: 1\n'
                    'mapper:\n  ros__parameters:\n    b: 2\n    g:\n      c: 3\n'
                    '/fsm:\n  ros__parameters:\n    z: 9\n')
    assert param.file_parameters(str(path), '/mapper') == {'a': 1, 'b': 2, 'g.c': 3}
    assert param.file_parameters(str(path), '/mapper', use_wildcard=False) == {'b': 2, 'g.c': 3}
    with pytest.raises(VerbError, match='does not contain parameters for /viz'):
        param.file_parameters(str(path), '/viz', use_wildcard=False)
    path.write_text('mapper: 3\n')
    with pytest.raises(VerbError, match='not a valid ROS parameter file'):
        param.file_parameters(str(path), '/mapper')
    path.write_text('mapper: [\n')
    with pytest.raises(VerbError, match='not valid YAML: line 2, column 1: ') as info:
        param.file_parameters(str(path), '/mapper')
    assert '\n' not in str(info.value)


def test_run_passes_every_remaining_argument() -> None:
    args = build_parser().parse_args(
        ['run', 'whisker_slam', 'mapper', '--ros-args', '-p', 'seed:=2', '--log-level', 'debug'])
    assert (args.package_name, args.executable_name) == ('whisker_slam', 'mapper')
    assert args.argv == ['--ros-args', '-p', 'seed:=2', '--log-level', 'debug']


@pytest.mark.parametrize('argv', [['topic', 'hz', '/x', '--window', '0'],
                                  ['topic', 'echo', '/x', '--timeout', 'nan'],
                                  ['node', 'list', '--spin-time', '-1']])
def test_bad_option_values_are_refused_by_the_parser(argv: list[str]) -> None:
    with pytest.raises(SystemExit) as exit_info:
        build_parser().parse_args(argv)
    assert exit_info.value.code == 2
