"""Type stubs for the native module ``ddafs._ddafs`` (checked with ``mypy.stubtest``)."""

from typing import Optional, Sequence, Union

from typing_extensions import disjoint_base, final

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "Contact",
    "ConvexPolygon",
    "DdafsError",
    "GridBelief",
    "ParticleBelief",
    "Rectangle",
    "Sweep",
    "__version__",
    "contact_likelihood",
    "depth_alpha",
    "intersected_area",
    "max_sweepable_area",
    "no_contact_likelihood",
    "penetration_depth",
]

_ArrayLike = npt.ArrayLike
_F64Array = npt.NDArray[np.float64]
_Seed = Union[int, np.random.Generator]

class DdafsError(ValueError):
    """Raised for invalid input to ddafs; a subclass of ValueError."""

@disjoint_base
class ConvexPolygon:
    """A convex polygon in its own frame (the origin is the tracked reference point)."""

    def __new__(cls, vertices: _ArrayLike) -> "ConvexPolygon": ...
    @property
    def vertices(self) -> _F64Array: ...
    @property
    def bounding_radius(self) -> float: ...
    @property
    def area(self) -> float: ...
    @property
    def short_side(self) -> float: ...
    @property
    def symmetry(self) -> int: ...
    @property
    def centroid(self) -> tuple[float, float]: ...
    def __len__(self) -> int: ...

@final
class Rectangle(ConvexPolygon):
    """A rectangle centred at the origin: ``length`` along local x, ``width`` along local y."""

    def __new__(cls, length: float, width: float) -> "Rectangle": ...
    @property
    def length(self) -> float: ...
    @property
    def width(self) -> float: ...

@final
class Sweep:
    """The capsule of radius ``radius`` swept by the tip from ``start`` to ``end``."""

    def __new__(cls, start: Sequence[float], end: Sequence[float], radius: float) -> "Sweep": ...
    @property
    def start(self) -> tuple[float, float]: ...
    @property
    def end(self) -> tuple[float, float]: ...
    @property
    def radius(self) -> float: ...
    @property
    def length(self) -> float: ...

@final
class Contact:
    """A measured contact point with an optional outward normal (normalised)."""

    def __new__(
        cls, point: Sequence[float], normal: Optional[Sequence[float]] = None
    ) -> "Contact": ...
    @property
    def point(self) -> tuple[float, float]: ...
    @property
    def normal(self) -> Optional[tuple[float, float]]: ...

def penetration_depth(rho: float, sweep: Sweep, centers: _ArrayLike) -> _F64Array: ...
def depth_alpha(
    shape: ConvexPolygon, sweep: Sweep, centers: _ArrayLike, model: str = "linear"
) -> _F64Array: ...
def intersected_area(shape: ConvexPolygon, sweep: Sweep, poses: _ArrayLike) -> _F64Array: ...
def max_sweepable_area(shape: ConvexPolygon, sweep: Sweep) -> float: ...
def no_contact_likelihood(
    shape: ConvexPolygon, sweep: Sweep, poses: _ArrayLike, log: bool = False
) -> _F64Array: ...
def contact_likelihood(
    shape: ConvexPolygon,
    poses: _ArrayLike,
    contact: Contact,
    sigma_p: float,
    sigma_n: float,
    log: bool = False,
) -> _F64Array: ...

@final
class GridBelief:
    """S1's estimator: a uniform grid over the table of the bounding circle's centre."""

    def __new__(
        cls,
        bounds: tuple[float, float, float, float],
        spacing: float,
        shape: ConvexPolygon,
        radius: float,
        model: str = "linear",
    ) -> "GridBelief": ...
    def update(self, sweep: Sweep, contact: Optional[Contact] = None) -> None: ...
    @property
    def centers(self) -> _F64Array: ...
    @property
    def probabilities(self) -> _F64Array: ...
    @property
    def log_weights(self) -> _F64Array: ...
    @property
    def nx(self) -> int: ...
    @property
    def ny(self) -> int: ...
    @property
    def cell_size(self) -> tuple[float, float]: ...
    @property
    def bounds(self) -> tuple[float, float, float, float]: ...
    @property
    def radius(self) -> float: ...
    @property
    def rho(self) -> float: ...
    def mean(self) -> tuple[float, float]: ...
    def covariance(self) -> _F64Array: ...
    def entropy(self) -> float: ...
    def __len__(self) -> int: ...

@final
class ParticleBelief:
    """S2's estimator: weighted particles over (x, y, yaw)."""

    def __new__(
        cls,
        shape: ConvexPolygon,
        poses: _ArrayLike,
        radius: float,
        weights: Optional[_ArrayLike] = None,
        sigma_p: float = 0.005,
        sigma_n: float = ...,
    ) -> "ParticleBelief": ...
    @staticmethod
    def from_grid(
        grid: GridBelief,
        n: int,
        seed: _Seed,
        sigma_p: float = 0.005,
        sigma_n: float = ...,
    ) -> "ParticleBelief": ...
    @staticmethod
    def from_grid_and_contact(
        grid: GridBelief,
        contact: Contact,
        n: int,
        seed: _Seed,
        sigma_p: float = 0.005,
        sigma_n: float = ...,
    ) -> "ParticleBelief": ...
    def update(self, sweep: Sweep, contact: Optional[Contact] = None) -> dict[str, int]: ...
    @property
    def poses(self) -> _F64Array: ...
    @property
    def weights(self) -> _F64Array: ...
    @property
    def log_weights(self) -> _F64Array: ...
    @property
    def radius(self) -> float: ...
    def effective_sample_size(self) -> float: ...
    def resample(
        self,
        seed: _Seed,
        jitter_scale: float = 1.0,
        particles: Optional[int] = None,
        move_steps: int = 0,
    ) -> None: ...
    def add_evidence(self, sweep: Sweep, contact: Optional[Contact] = None) -> None: ...
    @property
    def history_len(self) -> int: ...
    @property
    def log_likelihoods(self) -> _F64Array: ...
    def estimate(self) -> tuple[float, float, float]: ...
    def map_estimate(self) -> tuple[float, float, float]: ...
    def covariance(self) -> _F64Array: ...
    def is_converged(self, max_linear: float, max_angular: float) -> bool: ...
    def __len__(self) -> int: ...
