"""Type stubs for the native module ``ddafs._ddafs`` (checked with ``mypy.stubtest``)."""

import os
from typing import Any, Literal, Optional, Sequence, Union
from typing import Any, Literal, Optional, Union

from typing_extensions import disjoint_base, final

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "Contact",
    "ConvexPolygon",
    "DdafsError",
    "Episode",
    "GridBelief",
    "GuardedSweep",
    "Localizer",
    "ParticleBelief",
    "Rectangle",
    "Scenario",
    "Sweep",
    "SweepRecord",
    "TaskSpec",
    "WrenchContact",
    "__version__",
    "contact_from_wrench",
    "contact_likelihood",
    "depth_alpha",
    "intersected_area",
    "max_sweepable_area",
    "no_contact_likelihood",
    "penetration_depth",
    "plot_episode",
    "read_episode",
    "replay_log",
    "run_episode",
    "expected_information_gain",
    "face_candidates",
    "motion_cost",
    "reward_terms",
]

_ArrayLike = npt.ArrayLike
_F64Array = npt.NDArray[np.float64]
_Seed = Union[int, np.random.Generator]
_Bounds = tuple[float, float, float, float]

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

    def __new__(cls, start: _ArrayLike, end: _ArrayLike, radius: float) -> "Sweep": ...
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
        cls, point: _ArrayLike, normal: Optional[_ArrayLike] = None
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
    vertex_normals: bool = False,
    sweep: Optional[Sweep] = None,
    friction: Optional[Union[float, tuple[float, float]]] = None,
    friction_point: str = "frictionless",
    spurious: float = 0.0,
    spurious_area: float = 1.0,
) -> _F64Array:
    """Eq. 15 at each pose; `friction` (μ or a (min, max) prior) tilts the expected normal
    by atan μ away from the sliding direction of `sweep` (either way without it) and, with
    friction_point="frictionless", shifts the expected point to the sphere point opposite
    the force; `spurious` = ε mixes in a spurious-contact density ε / (spurious_area · 2π)."""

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
        no_contact_area: Optional[float] = None,
        vertex_normals: bool = False,
        stop_sigma: Optional[float] = None,
        friction: Optional[Union[float, tuple[float, float]]] = None,
        friction_point: str = "frictionless",
        spurious: float = 0.0,
        spurious_area: float = 1.0,
        friction_grid: int = 0,
    ) -> "ParticleBelief":
        """Particles at `poses` (N, 3). Robust contact models (docs/robust-models.md):
        `friction` a known μ or a (min, max) uniform prior (the measured normal tilted by
        atan μ away from the sliding direction), `friction_point` "frictionless" (the
        sensor reports the sphere point opposite the force) or "line", `friction_grid` K
        >= 2 to share one μ across contacts (marginalised over K values), `spurious` = ε
        of the spurious-contact mixture over a region of `spurious_area` m²."""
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
    def update_blocked(self, start: _ArrayLike) -> dict[str, int]: ...
    @property
    def history_len(self) -> int: ...
    @property
    def log_likelihoods(self) -> _F64Array: ...
    def estimate(self) -> tuple[float, float, float]: ...
    def map_estimate(self) -> tuple[float, float, float]: ...
    def covariance(self) -> _F64Array: ...
    def is_converged(self, max_linear: float, max_angular: float) -> bool: ...
    def friction_posterior(self, n: int = 11) -> _F64Array:
        """(n, 2) rows (μ, probability) of the posterior over μ on a grid across the
        friction prior; DdafsError without a friction model."""
    def spurious_probabilities(self) -> _F64Array:
        """Per evidence in the history, the posterior probability its contact was spurious."""
    def __len__(self) -> int: ...

@final
class TaskSpec:
    """A localisation task (paper, Section IV-B): uncertain DOFs, assumed sensor noise, the tip
    and the subtasks. The object's shape and the table are not part of it."""

    @staticmethod
    def paper_rectangle(
        particles: int = 16000, policy: str = "open-loop", mode: str = "ddafs"
    ) -> "TaskSpec":
        """The paper's task: S1 grid + raster until the first contact, then S2 with
        ``particles`` particles and the open-loop face sequence. ``policy``: only
        "open-loop"; ``mode``: "ddafs" (contact hand-off, resample-move) or "paper" (grid
        hand-off, pruning only). Other values raise DdafsError."""
    @staticmethod
    def from_toml(text_or_path: Union[str, "os.PathLike[str]"]) -> "TaskSpec":
        """A str naming an existing file (or a path-like) is read; any other str is parsed
        as TOML text. Errors raise DdafsError naming the field and the problem."""
    def to_toml(self) -> str: ...
    @property
    def name(self) -> str: ...
    @property
    def particles(self) -> Optional[int]:
        """The particle count of the first particle subtask (S2), or None."""
    @property
    def subtasks(self) -> list[str]:
        """The subtasks' names, in order."""
    @property
    def tip_radius(self) -> float: ...
    @property
    def sigma_p(self) -> float: ...
    @property
    def sigma_n(self) -> float:
        """Assumed contact-normal noise, radians."""

@final
class GuardedSweep:
    """What ``Localizer.next_action()`` returns: move the tip from ``sweep.start`` towards
    ``sweep.end`` at ``speed`` (m/s), stopping at the first contact."""

    def __new__(cls, sweep: Sweep, speed: float) -> "GuardedSweep": ...
    @property
    def sweep(self) -> Sweep: ...
    @property
    def speed(self) -> float: ...

@final
class Localizer:
    """Runs a TaskSpec for one object on one table, driven by any robot::

        while (action := loc.next_action()) is not None:
            travelled, contact, blocked = robot.execute(action.sweep, action.speed)
            loc.observe(travelled, contact, blocked=blocked)

    ``seed`` (default 0) is an int or a numpy Generator."""

    def __new__(
        cls, task: TaskSpec, shape: ConvexPolygon, table: _Bounds, seed: _Seed = ...
    ) -> "Localizer": ...
    def next_action(self) -> Optional[GuardedSweep]:
        """The next guarded sweep (the same one until observed), or None once done."""
    def observe(
        self, travelled: Sweep, contact: Optional[Contact] = None, blocked: bool = False
    ) -> None:
        """The outcome of the last planned sweep: ``travelled`` from its start to the stop;
        ``contact`` if it stopped on one; ``blocked`` if the tip could not start."""
    def estimate(self) -> tuple[float, float, Optional[float]]:
        """(x, y, yaw); yaw is None until a subtask estimates it (S2)."""
    def covariance(self) -> _F64Array:
        """Covariance of (x, y, yaw), shape (3, 3); yaw row/column zero while unknown."""
    def subtask(self) -> Union[int, Literal["finished", "not-found"]]:
        """The running subtask's index, or "finished" / "not-found"."""
    def is_done(self) -> bool: ...
    @property
    def events(self) -> list[tuple[int, str]]:
        """(observations before it, message) for each event so far."""
    @property
    def total_sweeps(self) -> int: ...
    @property
    def task(self) -> TaskSpec: ...
    @property
    def shape(self) -> ConvexPolygon: ...
    @property
    def region(self) -> _Bounds: ...
    def grid(self) -> Optional[GridBelief]:
        """A copy of S1's grid while S1 runs, else None."""
    def particles(self) -> Optional[ParticleBelief]:
        """A copy of S2's particles while S2 runs or after it finished, else None."""
    def last_choice(self) -> Optional[dict[str, float]]:
        """The reward terms of the information-driven policy's last choice, or None."""

@final
class Scenario:
    """A simulated scene: the object's shape and true pose (x, y, yaw), the table, and the
    sensor ("ideal", or "arm": the 1 kHz guarded-motion arm with a wrist FT sensor, whose
    keyword-only parameters default to None for the documented defaults). The whole object
    must lie on the table."""

    def __new__(
        cls,
        shape: ConvexPolygon,
        pose: _ArrayLike,
        table: _Bounds,
        sensor: str = "ideal",
        sigma_p: float = 0.005,
        sigma_n: float = ...,
        tip_radius: float = 0.0125,
        height: float = 0.1,
        *,
        threshold: Optional[float] = None,
        stiffness: Optional[float] = None,
        damping: Optional[float] = None,
        friction: Optional[float] = None,
        force_noise: Optional[float] = None,
        torque_noise: Optional[float] = None,
        force_bias: Optional[float] = None,
        torque_bias: Optional[float] = None,
        speed: Optional[float] = None,
        acceleration: Optional[float] = None,
        control_rate: Optional[float] = None,
        sensor_offset: Optional[float] = None,
        tip_height: Optional[float] = None,
        kinematic_sigma: Optional[float] = None,
        average_samples: Optional[int] = None,
        max_line_distance: Optional[float] = None,
        record_wrenches: Optional[bool] = None,
        line_of_action: Optional[bool] = None,
    ) -> "Scenario": ...
    @property
    def arm(self) -> Optional[dict[str, Union[float, int, bool, None]]]:
        """The arm's parameters (sensor "arm"), else None."""
    @property
    def shape(self) -> ConvexPolygon: ...
    @property
    def pose(self) -> tuple[float, float, float]: ...
    @property
    def table(self) -> _Bounds: ...
    @property
    def sensor(self) -> str: ...
    @property
    def sigma_p(self) -> float: ...
    @property
    def sigma_n(self) -> float: ...
    @property
    def tip_radius(self) -> float: ...
    @property
    def height(self) -> float: ...

@final
class SweepRecord:
    """One sweep of an episode."""

    @property
    def subtask(self) -> int: ...
    @property
    def planned(self) -> Sweep: ...
    @property
    def executed(self) -> Sweep: ...
    @property
    def contact(self) -> Optional[Contact]: ...
    @property
    def blocked(self) -> bool: ...
    @property
    def compute_s(self) -> float: ...
    @property
    def duration_s(self) -> float: ...

@final
class Episode:
    """The record of one ``run_episode``."""

    @property
    def estimate(self) -> tuple[float, float, float]:
        """Final (x, y, yaw); yaw 0.0 if the task ended before estimating it."""
    @property
    def covariance(self) -> _F64Array: ...
    @property
    def truth(self) -> tuple[float, float, float]: ...
    @property
    def seed(self) -> int: ...
    @property
    def error_translation(self) -> float: ...
    @property
    def error_yaw(self) -> float: ...
    @property
    def success(self) -> bool: ...
    @property
    def sweeps(self) -> int: ...
    @property
    def compute_time_s(self) -> float: ...
    @property
    def path_length(self) -> float: ...
    @property
    def found(self) -> bool: ...
    @property
    def state(self) -> Union[int, Literal["finished", "not-found"]]: ...
    @property
    def events(self) -> list[tuple[int, str]]: ...
    @property
    def sweep_records(self) -> list[SweepRecord]: ...
    @property
    def wrenches(self) -> _F64Array:
        """The arm's FT stream, shape (N, 11): t, sweep, force (3), torque (3), tip (3)."""

# ----------------------------------------------------------------------------- planning

def expected_information_gain(
    belief: Union[ParticleBelief, GridBelief],
    sweep: Sweep,
    resolution: Optional[float] = None,
    noise: Optional[float] = None,
    method: str = "analytic",
    max_hypotheses: Optional[int] = None,
) -> float: ...
def reward_terms(
    belief: ParticleBelief,
    sweeps: Union[Sweep, Sequence[Sweep]],
    tip: Optional[tuple[float, float]] = None,
    weights: tuple[float, float, float] = ...,
    speed: Optional[float] = None,
    acceleration: Optional[float] = None,
    per_element_ns: float = 90.0,
    resolution: Optional[float] = None,
    noise: Optional[float] = None,
    max_hypotheses: Optional[int] = None,
) -> dict[str, Any]: ...
def face_candidates(
    shape: ConvexPolygon,
    estimate: tuple[float, float, float],
    radius: float,
    standoff: float,
    depth: float,
    offsets: Sequence[float] = ...,
    angles_deg: Sequence[float] = ...,
    table: Optional[tuple[float, float, float, float]] = None,
) -> list[tuple[Sweep, int]]: ...
def motion_cost(
    sweep: Sweep,
    tip: Optional[tuple[float, float]] = None,
    speed: Optional[float] = None,
    acceleration: Optional[float] = None,
) -> float: ...
@final
class WrenchContact:
    """A contact estimated from a wrist wrench by ``contact_from_wrench``."""

    @property
    def point(self) -> tuple[float, float, float]: ...
    @property
    def normal(self) -> tuple[float, float, float]: ...
    @property
    def contact(self) -> Contact: ...
    @property
    def force(self) -> float: ...
    @property
    def torque_residual(self) -> float: ...
    @property
    def line_distance(self) -> float: ...
    def plausible(self, max_line_distance: float) -> bool: ...

def contact_from_wrench(
    force: _ArrayLike,
    torque: _ArrayLike,
    tip_centre: _ArrayLike,
    tip_radius: float,
    sensor_position: Optional[_ArrayLike] = None,
    sensor_rotation: Optional[_ArrayLike] = None,
    min_force: float = 1.0,
    model: str = "frictionless",
) -> WrenchContact:
    """Contact point and normal from a wrist wrench, for a frictionless contact on a
    spherical tip, with the torque check."""

def run_episode(
    task: TaskSpec,
    scenario: Scenario,
    seed: _Seed,
    record: Optional[Union[str, os.PathLike[str]]] = None,
) -> Episode: ...
def read_episode(path: Union[str, os.PathLike[str]], lenient: bool = False) -> dict[str, Any]:
    """A recorded episode as a dict of numpy arrays (see the module docs)."""
def replay_log(
    path: Union[str, os.PathLike[str]],
    task: Optional[TaskSpec] = None,
    shape: Optional[ConvexPolygon] = None,
    table: Optional[_Bounds] = None,
    seed: Optional[_Seed] = None,
    lenient: bool = False,
    contacts_from_wrenches: bool = False,
    arm: Optional[dict[str, float]] = None,
) -> dict[str, Any]:
    """Re-runs the estimator on a log's /ddafs/observation messages (contacts from its
    /wrench stream with contacts_from_wrenches)."""
def plot_episode(
    path: Union[str, os.PathLike[str]], out_dir: Union[str, os.PathLike[str]]
) -> list[str]:
    """Writes grid.png and particles.png of a recorded episode; returns their paths."""
