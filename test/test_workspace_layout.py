"""The workspace has the layout colcon and `ros2 run` expect (the design card's top level)."""

from __future__ import annotations

import configparser
from pathlib import Path
import xml.etree.ElementTree as ET

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest

ROOT = Path(__file__).resolve().parent.parent
PYTHON_PACKAGES = {
    'create_base': ['sim_base', 'base'],
    'whisker_driver': ['sim_whiskers', 'driver'],
    'whisker_fsm': ['fsm'],
    'whisker_slam': ['mapper', 'recorder', 'player', 'viz', 'map_saver', 'trial', 'evaluate',
                     'map_bag', 'bag_to_rrd'],
    'whisker_templates': ['collect', 'classifier', 'collect_sim', 'train', 'evaluate'],
}
# Command-line programs (no node, so no config YAML).
RUNNERS = {'trial', 'collect_sim', 'train', 'evaluate', 'map_bag', 'bag_to_rrd'}


def test_top_level_folders() -> None:
    for name in ('whisker_driver', 'create_base', 'whisker_fsm', 'whisker_slam',
                 'whisker_templates', 'whisker_msgs', 'bags', 'test', 'README.md'):
        assert (ROOT / name).exists(), name


@pytest.mark.parametrize('package', sorted(PYTHON_PACKAGES))
def test_ament_python_package(package: str) -> None:
    folder = ROOT / package
    manifest = ET.parse(folder / 'package.xml').getroot()
    assert manifest.get('format') == '3'
    assert manifest.findtext('name') == package
    assert manifest.find('export').findtext('build_type') == 'ament_python'
    cfg = configparser.ConfigParser()
    cfg.read(folder / 'setup.cfg')
    assert cfg['develop']['script_dir'] == f'$base/lib/{package}'
    assert cfg['install']['install_scripts'] == f'$base/lib/{package}'
    assert (folder / 'resource' / package).is_file()
    assert (folder / 'config').is_dir() and (folder / 'test').is_dir()
    assert (folder / package / '__init__.py').is_file()


@pytest.mark.parametrize('package', sorted(PYTHON_PACKAGES))
def test_executables_installed_where_ros2_run_looks(package: str) -> None:
    prefix = Path(get_package_prefix(package))
    for exe in PYTHON_PACKAGES[package]:
        path = prefix / 'lib' / package / exe
        assert path.is_file(), path
    for node in PYTHON_PACKAGES[package]:
        if node not in RUNNERS:
            config = Path(get_package_share_directory(package)) / 'config' / f'{node}.yaml'
            assert config.is_file(), config


def test_interfaces_package() -> None:
    manifest = ET.parse(ROOT / 'whisker_msgs' / 'package.xml').getroot()
    assert manifest.get('format') == '3'
    assert manifest.find('export').findtext('build_type') == 'ament_cmake'
    groups = [g.text for g in manifest.findall('member_of_group')]
    assert 'rosidl_interface_packages' in groups
