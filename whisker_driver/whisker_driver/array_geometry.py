"""Mounting geometry of a whisker array in the robot body frame (base_link).

The paper (II-A, II-B) mounts four 140 mm whiskers on ball joints in the iRobot Create's front
cargo bay but gives no coordinates. `default_array()` is this project's documented choice: two
whiskers per side, fanned out so that together they sweep a ~100 degree sector ahead of the
robot, with their bases inside the Create's 0.17 m body radius.

The mapper discretises each shaft into the paper's five equally spaced segment points
(II-D: G = 1..5 at s = L * G / 5); `segment_points` is the one shared definition of them.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np

__all__ = ['MAX_WHISKERS', 'WhiskerArrayGeometry', 'default_array']

MAX_WHISKERS = 28  # the paper's FPGA bridge takes up to 28 whiskers


def _as_float_array(name: str, values) -> np.ndarray:
    try:
        arr = np.asarray(values, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ValueError(f'{name} must be a sequence of numbers: {exc}') from exc
    return arr


@dataclass
class WhiskerArrayGeometry:
    """Whisker mounts in the body frame: base position [m], resting shaft yaw [rad], length [m].

    Arrays have one entry per whisker, in sample order. `contact_radius` is the fixed radius
    (paper: 130 mm) at which the localisation declares a contact once a strain threshold is
    exceeded.
    """

    names: list[str]
    base_x: np.ndarray
    base_y: np.ndarray
    yaw: np.ndarray
    length: np.ndarray
    contact_radius: float = 0.13

    def __post_init__(self) -> None:
        self.names = [str(n) for n in self.names]
        self.base_x = _as_float_array('base_x', self.base_x)
        self.base_y = _as_float_array('base_y', self.base_y)
        self.yaw = _as_float_array('yaw', self.yaw)
        self.length = _as_float_array('length', self.length)
        self.validate()

    def validate(self) -> None:
        """Raise ValueError with a clear message when the geometry is unusable."""
        count = len(self.names)
        if not 1 <= count <= MAX_WHISKERS:
            raise ValueError(
                f'a whisker array needs 1..{MAX_WHISKERS} whiskers, got {count} names')
        if len(set(self.names)) != count:
            raise ValueError(f'whisker names must be unique, got {self.names}')
        for label, arr in (('base_x', self.base_x), ('base_y', self.base_y),
                           ('yaw', self.yaw), ('length', self.length)):
            if arr.shape != (count,):
                raise ValueError(
                    f'{label} has {arr.size} values but there are {count} whisker names; '
                    'every per-whisker array needs one value per whisker')
            if not np.all(np.isfinite(arr)):
                raise ValueError(f'{label} must be finite, got {arr.tolist()}')
        if np.any(self.length <= 0.0):
            raise ValueError(f'length must be > 0 m, got {self.length.tolist()}')
        radius = float(self.contact_radius)
        if not math.isfinite(radius) or radius <= 0.0:
            raise ValueError(f'contact_radius must be a finite value > 0 m, got {radius}')
        self.contact_radius = radius

    @property
    def count(self) -> int:
        """Number of whiskers W."""
        return len(self.names)

    @property
    def bases(self) -> np.ndarray:
        """Base positions in the body frame, (W, 2) [m]."""
        return np.stack((self.base_x, self.base_y), axis=-1)

    @property
    def directions(self) -> np.ndarray:
        """Unit resting shaft directions in the body frame, (W, 2)."""
        return np.stack((np.cos(self.yaw), np.sin(self.yaw)), axis=-1)

    def points_at(self, arc_length: np.ndarray) -> np.ndarray:
        """Body-frame points of the resting shafts at arc lengths (W, K) [m] -> (W, K, 2)."""
        s = np.asarray(arc_length, dtype=float)
        if s.ndim == 1:
            s = np.broadcast_to(s, (self.count, s.size))
        return self.bases[:, None, :] + s[..., None] * self.directions[:, None, :]

    def segment_points(self, n: int = 5) -> np.ndarray:
        """Body-frame points of the paper's n equally spaced shaft segments -> (W, n, 2).

        Segment G = 1..n sits at arc length s = L * G / n, so G = n is the tip (II-D).
        """
        if int(n) < 1:
            raise ValueError(f'need at least one segment, got n={n}')
        g = np.arange(1, int(n) + 1, dtype=float) / int(n)
        return self.points_at(self.length[:, None] * g[None, :])

    def contact_points(self) -> np.ndarray:
        """Body-frame points at the fixed contact radius on every resting shaft -> (W, 2)."""
        return self.bases + self.contact_radius * self.directions


def default_array() -> WhiskerArrayGeometry:
    """Four 140 mm whiskers fanned out in the Create's front cargo bay (project's choice)."""
    return WhiskerArrayGeometry(
        names=['left_outer', 'left_inner', 'right_inner', 'right_outer'],
        base_x=np.array([0.13, 0.16, 0.16, 0.13]),
        base_y=np.array([0.10, 0.04, -0.04, -0.10]),
        yaw=np.radians([50.0, 15.0, -15.0, -50.0]),
        length=np.full(4, 0.14),
        contact_radius=0.13,
    )
