"""Fusing an observation into every particle's occupancy grid (paper II-E, eq. 3).

Maps are log-odds arrays (N, H, W), prior probability 0.5 = log-odds 0. A mapping method adds
the evidence of one observation to all N maps at once, each at its own particle's pose, so the
filter never loops over particles in Python. The angle-based methods of II-F/II-G (eq. 4) are to
sit beside `BlobMapper` behind the same `MappingMethod.fuse` protocol.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Protocol, runtime_checkable

from create_base.geometry import transform_points
from create_base.grid import GridSpec
import numpy as np

from whisker_slam.observation import Observation

__all__ = [
    'EXPLORED_EPS',
    'BlobMapper',
    'BlobParams',
    'MappingMethod',
    'expit',
    'fuse_gaussian_blobs',
    'logit',
]


# A cell counts as explored once |log-odds| > EXPLORED_EPS (p off 0.5 by more than 0.5 %): the
# far tails at the edge of a blob's window (~exp(-4.5) of its peak) do not explore a cell.
EXPLORED_EPS = 0.02


def logit(p):
    """Log-odds of a probability."""
    p = np.asarray(p, dtype=float)
    return np.log(p) - np.log1p(-p)


def expit(log_odds):
    """Probability of a log-odds value (numerically safe for large magnitudes)."""
    return 0.5 * (1.0 + np.tanh(0.5 * np.asarray(log_odds)))


@runtime_checkable
class MappingMethod(Protocol):
    """Adds one observation's evidence to N particle maps, in place.

    `log_odds` is (N, H, W) C-contiguous float32 over `grid`; `poses` (N, 3) are the particles'
    base_link poses in the map frame at the observation. Methods must be vectorised over N.
    """

    name: str

    def fuse(self, log_odds: np.ndarray, poses: np.ndarray, obs: Observation,
             grid: GridSpec) -> None: ...


def fuse_gaussian_blobs(log_odds: np.ndarray, centres: np.ndarray, occupancy: np.ndarray,
                        sigma: float, grid: GridSpec, limit: float,
                        window_sigmas: float = 3.0) -> None:
    """Bayes-fuse Gaussian likelihood blobs (eq. 3) into N maps, in place.

    `centres` (N, B, 2) are map-frame points, one set of B blobs per particle (NaN rows are
    skipped); `occupancy` (B,) is each blob's centre value c. Each blob is centred on the cell
    containing its point and is the likelihood field l = 0.5 + (c - 0.5) exp(-d^2 / 2 sigma^2)
    over cells within +/- ceil(window_sigmas * sigma / resolution) cells; logit(l) is added to
    the log-odds and the touched cells are clamped to +/- `limit`.
    """
    if log_odds.ndim != 3 or not log_odds.flags.c_contiguous:
        raise ValueError('log_odds must be a C-contiguous (N, H, W) array')
    n, h, w = log_odds.shape
    centres = np.asarray(centres, dtype=float)
    occupancy = np.broadcast_to(np.asarray(occupancy, dtype=float), centres.shape[1:2])
    if centres.shape[0] != n or centres.shape[1] == 0:
        return
    half = max(1, math.ceil(window_sigmas * sigma / grid.resolution))
    offsets = np.arange(-half, half + 1)
    valid = np.isfinite(centres).all(axis=-1)
    safe = np.where(valid[..., np.newaxis], centres, 0.0)
    cx, cy = grid.world_to_cell(safe[..., 0], safe[..., 1])         # (N, B) ints
    # Distances from the centre cell depend only on the offsets: one (K, K) kernel per blob.
    d2 = (offsets[np.newaxis, :] ** 2 + offsets[:, np.newaxis] ** 2) * grid.resolution ** 2
    shape = np.exp(-d2 / (2.0 * sigma * sigma))                     # (K, K) rows = dy
    field = 0.5 + (occupancy[:, np.newaxis, np.newaxis] - 0.5) * shape  # (B, K, K)
    delta = logit(field).astype(log_odds.dtype)
    # Rows (N, B, K, 1) and columns (N, B, 1, K) broadcast into the (N, B, K, K) window.
    iy = cy[:, :, np.newaxis, np.newaxis] + offsets[:, np.newaxis]
    ix = cx[:, :, np.newaxis, np.newaxis] + offsets[np.newaxis, :]
    row_ok = (iy >= 0) & (iy < h) & valid[:, :, np.newaxis, np.newaxis]
    col_ok = (ix >= 0) & (ix < w)
    start = np.arange(n).reshape(n, 1, 1, 1) * (h * w) + iy * w
    flat_index = start + ix
    values = np.broadcast_to(delta[np.newaxis], flat_index.shape)
    if row_ok.all() and col_ok.all():
        flat_index = flat_index.reshape(-1)
        values = values.reshape(-1)
    else:
        inside = row_ok & col_ok
        flat_index = flat_index[inside]
        values = values[inside]
    flat = log_odds.reshape(-1)
    if centres.shape[1] == 1:
        # One blob per particle: its cells are distinct, so a buffered update is exact.
        updated = flat[flat_index] + values
        np.clip(updated, -limit, limit, out=updated)
        flat[flat_index] = updated
    else:
        # Blobs of one particle may overlap, so accumulate rather than assign.
        np.add.at(flat, flat_index, values)
        flat[flat_index] = np.clip(flat[flat_index], -limit, limit)


@dataclass(frozen=True)
class BlobParams:
    """Eq. 3 blobs: a positive one per contact, negative ones for free shafts and the body."""

    sigma: float = 0.033                # [m] contact blob: 3 sigma = 2 cells of 50 mm
    contact_occupancy: float = 0.8      # centre value at a contact, > 0.5
    free_sigma: float = 0.05            # [m] blob at the centre of a non-contacting shaft
    free_occupancy: float = 0.4         # centre value there, < 0.5 (0.5 switches it off)
    contact_shaft_occupancy: float = 0.4  # centre value of a blob half-way to a contact
                                        # (sigma free_sigma), < 0.5 (0.5 = off, paper-literal)
    body_sigma: float = 0.0825          # [m] Create body radius (0.165 m) / 2
    body_occupancy: float = 0.35        # centre value at the body, < 0.5 (0.5 switches it off)
    body_offset_x: float = 0.0          # [m] body centre in base_link
    body_offset_y: float = 0.0          # [m]
    log_odds_limit: float = 5.0         # clamp of every cell's log-odds (p in 0.0067..0.9933)
    window_sigmas: float = 3.0          # cells within +/- this many sigmas are touched

    def __post_init__(self) -> None:
        for name in ('sigma', 'free_sigma', 'body_sigma', 'log_odds_limit', 'window_sigmas'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f'{name} must be positive and finite, got {value}')
        if not (0.5 <= self.contact_occupancy < 1.0):
            raise ValueError(
                f'contact_occupancy must be in [0.5, 1), got {self.contact_occupancy}')
        for name in ('free_occupancy', 'contact_shaft_occupancy', 'body_occupancy'):
            value = getattr(self, name)
            if not (0.0 < value <= 0.5):
                raise ValueError(f'{name} must be in (0, 0.5], got {value}')
        if not (math.isfinite(self.body_offset_x) and math.isfinite(self.body_offset_y)):
            raise ValueError('body offset must be finite')


class BlobMapper:
    """Blob-based mapping (paper II-E).

    Eq. 3 is read as a likelihood field: the blob value Delta m[x, y] = 0.5 + (c - 0.5) *
    exp(-d^2 / 2 sigma^2) is the probability that cell (x, y) is occupied given this contact
    alone (c at the contact cell, 0.5 = "no information" far away), and it is fused with the
    cell's current belief by Bayes' rule, i.e. by adding logit(Delta m) to the cell's log-odds.
    Contacting whiskers get a blob with c = `contact_occupancy` at their contact point; sensing
    whiskers without contact get one with c = `free_occupancy` at the centre of their shaft; the
    body gets one with c = `body_occupancy`. Non-sensing whiskers add nothing. Every blob is
    centred on the cell containing its point (the paper's "contact cell").

    Beyond the paper, a contacting whisker also says that its shaft up to the contact is free
    (eq. 2 scores exactly that), so it gets a negative blob with c = `contact_shaft_occupancy`
    half-way to the contact. Without it, repeated contacts along a wall (each fused as
    independent evidence) saturate the cells on the robot's side of the contact through the
    blob's tails; eq. 2 then finds the wall about a cell nearer than it is and the filter
    drifts away from it. The default sigma (3 sigma = 2 cells, the paper's "radius of about two
    pixels") keeps those tails short for the same reason.
    """

    name = 'blob'

    def __init__(self, params: BlobParams | None = None) -> None:
        self.params = params or BlobParams()

    def fuse(self, log_odds: np.ndarray, poses: np.ndarray, obs: Observation,
             grid: GridSpec) -> None:
        p = self.params
        poses = np.asarray(poses, dtype=float).reshape(-1, 3)
        touching = obs.touching
        free = obs.free
        if touching.any():
            points = obs.contact_points()[touching]                         # (B, 2)
            centres = transform_points(poses, points[np.newaxis])           # (N, B, 2)
            fuse_gaussian_blobs(log_odds, centres, np.full(len(points), p.contact_occupancy),
                                p.sigma, grid, p.log_odds_limit, p.window_sigmas)
        # Negative blobs along shafts (one call, as they share sigma): half-way to the contact
        # for contacting whiskers, at the shaft centre for free ones.
        shaft = (touching & (p.contact_shaft_occupancy < 0.5)) | (free & (p.free_occupancy < 0.5))
        if shaft.any():
            half = 0.5 * np.where(touching, obs.radial_distance, obs.length)[shaft]
            points = np.stack((obs.base_x[shaft] + half * np.cos(obs.yaw[shaft]),
                               obs.base_y[shaft] + half * np.sin(obs.yaw[shaft])), axis=-1)
            occupancy = np.where(touching[shaft], p.contact_shaft_occupancy, p.free_occupancy)
            centres = transform_points(poses, points[np.newaxis])
            fuse_gaussian_blobs(log_odds, centres, occupancy, p.free_sigma, grid,
                                p.log_odds_limit, p.window_sigmas)
        if p.body_occupancy < 0.5:
            body = np.array([[[p.body_offset_x, p.body_offset_y]]])
            centres = transform_points(poses, body)                         # (N, 1, 2)
            fuse_gaussian_blobs(log_odds, centres, np.array([p.body_occupancy]),
                                p.body_sigma, grid, p.log_odds_limit, p.window_sigmas)
