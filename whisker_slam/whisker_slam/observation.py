"""The mapper's input: one FSM step's report (whisker_msgs/TactileObservation without ROS).

The same record feeds the live mapper node and offline batch runs, so it carries everything the
filter and the mapping methods read: odometry over the step, per-whisker contact reports, the
whisker geometry in base_link, and the optional surface-angle data used by the angle mappers
(paper II-F, II-G).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = [
    'ANGLE_GEOMETRIC',
    'ANGLE_NONE',
    'ANGLE_TEMPLATE',
    'Observation',
]

ANGLE_NONE = 0
ANGLE_GEOMETRIC = 1
ANGLE_TEMPLATE = 2

# A contact may be reported a little beyond the nominal shaft end by a radial-distance
# estimator; anything further out is a corrupt report rather than noise.
_RADIAL_TOLERANCE = 1.05


def _vector(values, dtype=float) -> np.ndarray:
    return np.atleast_1d(np.asarray(values, dtype=dtype)).reshape(-1)


@dataclass
class Observation:
    """One FSM step: odometry, per-whisker radial distances and whisker geometry (base_link).

    Per-whisker arrays are (W,) in the array's sample order. `radial_distance` is NaN where
    there is no contact. `sensing` False means the whisker says nothing this step (missing or
    invalid strain), which is different from "no contact".
    """

    delta_trans: float                      # [m] forward translation over the step
    delta_rot: float                        # [rad] anticlockwise rotation over the step
    sensing: np.ndarray                     # (W,) bool
    contact: np.ndarray                     # (W,) bool
    radial_distance: np.ndarray             # (W,) m along the shaft, NaN = none
    base_x: np.ndarray                      # (W,) m, whisker base in base_link
    base_y: np.ndarray                      # (W,) m
    yaw: np.ndarray                         # (W,) rad, resting shaft direction in base_link
    length: np.ndarray                      # (W,) m
    step: int = 0
    state: int = 0
    stamp: float = 0.0                      # [s] end of the step (0 = unknown)
    has_first_contact: bool = False
    first_contact_point: np.ndarray = field(
        default_factory=lambda: np.full(2, np.nan))  # (2,) m in base_link
    angle_source: int = ANGLE_NONE
    surface_angle: float = float('nan')     # [rad] edge direction in base_link, [0, pi)
    surface_point: np.ndarray = field(
        default_factory=lambda: np.full(2, np.nan))  # (2,) m in base_link
    strain_window: np.ndarray = field(
        default_factory=lambda: np.zeros((0, 0)))  # (N, C) microstrain

    def __post_init__(self) -> None:
        self.sensing = _vector(self.sensing, bool)
        self.contact = _vector(self.contact, bool)
        self.radial_distance = _vector(self.radial_distance)
        self.base_x = _vector(self.base_x)
        self.base_y = _vector(self.base_y)
        self.yaw = _vector(self.yaw)
        self.length = _vector(self.length)
        self.first_contact_point = _vector(self.first_contact_point)
        self.surface_point = _vector(self.surface_point)
        window = np.asarray(self.strain_window, dtype=float)
        if window.ndim == 1 and window.size == 0:
            window = window.reshape(0, 0)
        self.strain_window = window
        self.delta_trans = float(self.delta_trans)
        self.delta_rot = float(self.delta_rot)

    @property
    def num_whiskers(self) -> int:
        return int(self.sensing.size)

    @property
    def touching(self) -> np.ndarray:
        """(W,) bool: whiskers that sense and report a contact (their radial distance is used)."""
        return self.sensing & self.contact

    @property
    def free(self) -> np.ndarray:
        """(W,) bool: whiskers that sense and report no contact (negative evidence)."""
        return self.sensing & ~self.contact

    def contact_points(self) -> np.ndarray:
        """(W, 2) contact points in base_link: base + r (cos yaw, sin yaw); NaN where none."""
        r = np.where(self.touching, self.radial_distance, np.nan)
        return np.stack((self.base_x + r * np.cos(self.yaw),
                         self.base_y + r * np.sin(self.yaw)), axis=-1)

    def validate(self) -> Observation:
        """Raise ValueError naming the first problem found; return self when usable."""
        if not (np.isfinite(self.delta_trans) and np.isfinite(self.delta_rot)):
            raise ValueError(
                f'odometry is not finite (delta_trans={self.delta_trans}, '
                f'delta_rot={self.delta_rot})')
        if abs(self.delta_rot) > np.pi + 1e-9:
            raise ValueError(f'delta_rot {self.delta_rot} rad is outside [-pi, pi]')
        w = self.num_whiskers
        if w == 0:
            raise ValueError('the observation has no whiskers')
        sizes = {
            'sensing': self.sensing.size, 'contact': self.contact.size,
            'radial_distance': self.radial_distance.size, 'whisker_base_x': self.base_x.size,
            'whisker_base_y': self.base_y.size, 'whisker_yaw': self.yaw.size,
            'whisker_length': self.length.size,
        }
        if any(n != w for n in sizes.values()):
            raise ValueError(f'per-whisker arrays differ in size: {sizes}')
        geometry = np.concatenate((self.base_x, self.base_y, self.yaw, self.length))
        if not np.all(np.isfinite(geometry)):
            raise ValueError('whisker geometry contains NaN or infinity')
        if np.any(self.length <= 0.0):
            raise ValueError(f'whisker lengths must be positive, got {self.length.tolist()}')
        touching = self.touching
        r = self.radial_distance[touching]
        if not np.all(np.isfinite(r)):
            raise ValueError('a sensing whisker reports contact with a non-finite radial distance')
        if np.any(r < 0.0) or np.any(r > _RADIAL_TOLERANCE * self.length[touching]):
            raise ValueError(
                f'radial distances {r.tolist()} m are outside [0, length] of their whiskers')
        if self.has_first_contact and not (
                self.first_contact_point.size == 2
                and np.all(np.isfinite(self.first_contact_point))):
            raise ValueError('has_first_contact is set but first_contact_point is not finite')
        if self.angle_source not in (ANGLE_NONE, ANGLE_GEOMETRIC, ANGLE_TEMPLATE):
            raise ValueError(f'unknown angle_source {self.angle_source}')
        if self.angle_source != ANGLE_NONE and not (
                np.isfinite(self.surface_angle) and self.surface_point.size == 2
                and np.all(np.isfinite(self.surface_point))):
            raise ValueError(
                'an angle source is set but surface_angle/surface_point are not finite')
        if self.strain_window.ndim != 2:
            raise ValueError(
                f'strain_window must be 2-D (samples, channels), got {self.strain_window.shape}')
        return self
