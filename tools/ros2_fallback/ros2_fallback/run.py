"""`ros2 run PKG EXE [args...]`: find install/<prefix>/lib/PKG/EXE through the ament index and
replace this process with it, passing every remaining argument (`--ros-args ...` included).

Replacing (exec) rather than supervising keeps signals simple: Ctrl-C and kill reach the node
itself. The error messages are ros2cli's.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

from ros2_fallback.direct import VerbError


def executable_path(package: str, name: str) -> Path:
    """The executable `ros2 run package name` starts; VerbError with ros2cli's message."""
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    try:
        prefix = Path(get_package_prefix(package))
    except PackageNotFoundError:
        raise VerbError(f"Package '{package}' not found") from None
    except ValueError as exc:     # an invalid package name
        raise VerbError(str(exc)) from None
    path = prefix / 'lib' / package / name
    if not path.is_file() or not os.access(path, os.X_OK):
        raise VerbError('No executable found')
    return path


def _main(args: argparse.Namespace) -> int:
    path = executable_path(args.package_name, args.executable_name)
    try:
        os.execv(str(path), [str(path), *args.argv])
    except OSError as exc:
        raise VerbError(f'Cannot run {path}: {exc}') from None
    return 1  # not reached


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        'run', help='Run a package specific executable',
        description='Run a package specific executable')
    parser.add_argument('package_name', help='Name of the ROS package')
    parser.add_argument('executable_name', help='Name of the executable')
    parser.add_argument('argv', nargs=argparse.REMAINDER,
                        help='Pass arbitrary arguments to the executable')
    parser.set_defaults(main=_main, command_parser=parser)
