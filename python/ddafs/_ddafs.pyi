"""Type stubs for the native module ``ddafs._ddafs`` (checked with ``mypy.stubtest``)."""

import os
from typing import Any, Literal, Optional, Sequence, Union

from typing_extensions import disjoint_base, final

import numpy as np
import numpy.typing as npt

__version__: str
__all__ = [
    "Contact",
    "Contact3",
    "ConvexPolygon",
    "DdafsError",
    "Episode",
    "GridBelief",
    "GuardedSweep",
    "GuardedSweep3",
    "Localizer",
    "Mesh",
    "ParticleBelief",
    "Rectangle",
    "Scenario",
    "Sweep",
    "Sweep3",
    "SweepRecord",
    "TaskSpec",
    "WrenchContact",
    "DEFAULT_LINE_DISTANCE_NOISE",
    "DEFAULT_LINE_DISTANCE_RATIO",
    "MAX_NORMAL_ALONG_TRAVEL",
    "__version__",
    "contact_from_wrench",
    "judge_stop_profile",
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
    "_campaign_plan",
    "_cell_episodes",
    "_episode_seed",
    "_restore",
    "_run_batch",
    "_summarise_cell",
    "_task_labels",
    "_decoupling_rows",
    "_run_decoupling",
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
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

@final
class Rectangle(ConvexPolygon):
    """A rectangle centred at the origin: ``length`` along local x, ``width`` along local y."""

    def __new__(cls, length: float, width: float) -> "Rectangle": ...
    @property
    def length(self) -> float: ...
    @property
    def width(self) -> float: ...
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

@final
class Mesh:
    """A closed, outward-oriented triangle mesh in its own frame, resting base on z = 0."""

    def __new__(cls, vertices: _ArrayLike, triangles: _ArrayLike) -> "Mesh": ...
    @staticmethod
    def from_file(
        path: Union[str, os.PathLike[str]], scale: float = 1.0, place_on_base: bool = False
    ) -> "Mesh": ...
    @staticmethod
    def box(lx: float, ly: float, lz: float) -> "Mesh": ...
    @staticmethod
    def extrude(polygon: ConvexPolygon, height: float) -> "Mesh": ...
    @staticmethod
    def l_bracket(length: float, width: float, height: float, thickness: float) -> "Mesh": ...
    @staticmethod
    def v_block(
        length: float,
        width: float,
        height: float,
        groove_width: float,
        groove_depth: float,
        groove_offset: float,
    ) -> "Mesh": ...
    @property
    def vertices(self) -> _F64Array: ...
    @property
    def triangles(self) -> npt.NDArray[np.int64]: ...
    @property
    def volume(self) -> float: ...
    @property
    def bounding_radius(self) -> float: ...
    @property
    def footprint(self) -> ConvexPolygon: ...
    @property
    def centroid(self) -> tuple[float, float, float]: ...
    @property
    def symmetry(self) -> int: ...
    def signed_distance(self, points: _ArrayLike) -> _F64Array: ...
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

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
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

@final
class Sweep3:
    """A 3-D guarded sweep of the tip's centre from ``start`` to ``end`` (table frame),
    tip radius ``radius``: what a 6-DOF ``Localizer`` plans and takes back."""

    def __new__(cls, start: _ArrayLike, end: _ArrayLike, radius: float) -> "Sweep3": ...
    @property
    def start(self) -> tuple[float, float, float]: ...
    @property
    def end(self) -> tuple[float, float, float]: ...
    @property
    def radius(self) -> float: ...
    @property
    def length(self) -> float: ...
    def truncated(self, travel: float) -> "Sweep3":
        """The sweep cut at ``travel`` metres from its start (0 < travel <= length)."""
    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]: ...

@final
class Contact3:
    """A measured 3-D contact point with an optional outward normal (normalised)."""

    def __new__(
        cls, point: _ArrayLike, normal: Optional[_ArrayLike] = None
    ) -> "Contact3": ...
    @property
    def point(self) -> tuple[float, float, float]: ...
    @property
    def normal(self) -> Optional[tuple[float, float, float]]: ...
    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]: ...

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
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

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
    def to_bytes(self) -> bytes:
        """The belief's state as versioned bytes; ``GridBelief.from_bytes`` restores it."""
    @staticmethod
    def from_bytes(data: bytes) -> "GridBelief":
        """The belief saved by ``to_bytes``, exactly; DdafsError for invalid bytes."""
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...
    def copy(self) -> "GridBelief":
        """An independent copy (the Rust value cloned, without the pickle round trip)."""
    def __copy__(self) -> "GridBelief": ...
    def __deepcopy__(self, memo: Any) -> "GridBelief": ...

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
        kld: Optional[dict[str, float]] = None,
        move_particles: Literal["all", "copies"] = "all",
        move_until_accepted: Optional[float] = None,
    ) -> None:
        """Systematic resampling, then jitter or `move_steps` Metropolis–Hastings moves.
        `kld` (the task file's `resampling.kld` fields; `{}` for the defaults) makes the
        count adaptive (KLD-sampling, Fox 2003), at most `particles`. `move_particles`
        ("copies": only the later copies of a particle selected more than once) and
        `move_until_accepted` (stop once that many proposals per moving particle were
        accepted) schedule the moves, as the task file's fields of the same names."""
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
    def to_bytes(self) -> bytes:
        """The belief's state as versioned bytes; ``ParticleBelief.from_bytes`` restores it."""
    @staticmethod
    def from_bytes(data: bytes) -> "ParticleBelief":
        """The belief saved by ``to_bytes``, exactly (the same later updates give the same
        results); DdafsError for invalid bytes."""
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...
    def copy(self) -> "ParticleBelief":
        """An independent copy (the Rust value cloned, without the pickle round trip)."""
    def __copy__(self) -> "ParticleBelief": ...
    def __deepcopy__(self, memo: Any) -> "ParticleBelief": ...

@final
class TaskSpec:
    """A localisation task (paper, Section IV-B): uncertain DOFs, assumed sensor noise, the tip
    and the subtasks. The object's shape and the table are not part of it."""

    @staticmethod
    def paper_rectangle(
        particles: int = 16000, policy: str = "open-loop", mode: str = "ddafs"
    ) -> "TaskSpec":
        """The paper's task: S1 grid + raster until the first contact, then S2 with
        ``particles`` particles. ``policy``: "open-loop" (the paper's face sequence) or
        "info" (information-driven, Eq. 1); ``mode``: "ddafs" (contact hand-off,
        resample-move, the consistency gate and collapse guard) or "paper" (grid hand-off,
        pruning only, convergence on the bounds alone, an error when no particle survives).
        Other values raise DdafsError."""
    @staticmethod
    def arm_rectangle(
        particles: int = 16000, policy: str = "open-loop", mode: str = "ddafs"
    ) -> "TaskSpec":
        """The rectangle task for an arm with a wrist FT sensor and the line-of-action
        wrench model (examples/tasks/rectangle-arm.toml): the paper's task with stop_sigma
        4 mm, the spurious-contact mixture (0.05), re-probing, the covariance inflated 9
        times and the stop at 1.2 reported σ with a budget of 10 contacts; ``policy`` and
        ``mode`` as for ``paper_rectangle`` ("paper" turns the filter's departures off)."""
    @staticmethod
    def builtin(name: str) -> "TaskSpec":
        """A built-in task by name (``TaskSpec.builtin_names()``): the shipped task files,
        each under its ``name``, with 16 000 particles; DdafsError for an unknown name."""
    @staticmethod
    def builtin_names() -> list[str]:
        """The names ``TaskSpec.builtin`` takes."""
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
    @property
    def checks(self) -> dict[str, Union[bool, float]]:
        """The ``[checks]`` section: enabled, start_tolerance, direction_tolerance_deg,
        min_direction_length, reach_tolerance, reach_sigmas, normal_tolerance_deg,
        end_tolerance (see docs/controller.md)."""
    @property
    def consistency(self) -> dict[str, Union[bool, float, int, str]]:
        """The ``[consistency]`` section: level, surprise_level, window, max_surprising,
        gate, collapse ("reseed" or "error"), collapse_surprise, covariance_inflation,
        peak_sigmas, peak_gain."""
    @property
    def reprobe(self) -> dict[str, Union[bool, float, int]]:
        """The ``[reprobe]`` section: first_contact, surprising, tolerance, back_off,
        overshoot, max_attempts (see docs/faults.md)."""
    def with_reprobe(self, **fields: Union[bool, float, int]) -> "TaskSpec":
        """A copy with ``[reprobe]`` fields replaced; unknown names or bad values raise
        DdafsError naming the field."""
    def with_checks(self, **fields: Union[bool, float]) -> "TaskSpec":
        """A copy with ``[checks]`` fields replaced; unknown names or bad values raise
        DdafsError naming the field."""
    def with_consistency(self, **fields: Union[bool, float, int, str]) -> "TaskSpec":
        """A copy with ``[consistency]`` fields replaced."""
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

@final
class GuardedSweep:
    """What ``Localizer.next_action()`` returns: move the tip from ``sweep.start`` towards
    ``sweep.end`` at ``speed`` (m/s), stopping at the first contact."""

    def __new__(cls, sweep: Sweep, speed: float) -> "GuardedSweep": ...
    @property
    def sweep(self) -> Sweep: ...
    @property
    def speed(self) -> float: ...
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

@final
class GuardedSweep3:
    """What a 6-DOF ``Localizer.next_action()`` returns: move the tip from ``sweep.start``
    towards ``sweep.end`` at ``speed`` (m/s), stopping at the first contact."""

    def __new__(cls, sweep: Sweep3, speed: float) -> "GuardedSweep3": ...
    @property
    def sweep(self) -> Sweep3: ...
    @property
    def speed(self) -> float: ...
    def __reduce__(self) -> tuple[Any, tuple[Any, ...]]: ...

@final
class Localizer:
    """Runs a TaskSpec for one object on one table, driven by any robot::

        while (action := loc.next_action()) is not None:
            travelled, contact, blocked = robot.execute(action.sweep, action.speed)
            loc.observe(travelled, contact, blocked=blocked)

    ``seed`` (default 0) is an int or a numpy Generator. With a :class:`Mesh` for ``shape``
    and a 6-DOF task (``TaskSpec.builtin("plate-6dof")``) it plans :class:`GuardedSweep3`
    and takes :class:`Sweep3` and :class:`Contact3`; the estimate has six numbers."""

    def __new__(
        cls,
        task: TaskSpec,
        shape: Union[ConvexPolygon, Mesh],
        table: _Bounds,
        seed: _Seed = ...,
    ) -> "Localizer": ...
    def next_action(self) -> Union[GuardedSweep, GuardedSweep3, None]:
        """The next guarded sweep (the same one until observed), or None once done."""
    def observe(
        self,
        travelled: Union[Sweep, Sweep3],
        contact: Union[Contact, Contact3, None] = None,
        blocked: bool = False,
    ) -> None:
        """The outcome of the last planned sweep, in the table frame: ``travelled`` from its
        start to the stop; ``contact`` if it stopped on one; ``blocked`` if the tip could not
        start. Checked against the planned sweep (the task's ``[checks]``): an observation
        with no sweep pending, a start or direction off the plan, a contact out of reach of
        the stop, a normal along the motion, a contact on a sweep that ran to its end, or a
        blocked sweep that moved raises DdafsError naming the check (e.g. "'reach'"), and the
        Localizer is unchanged."""
    def estimate(self) -> tuple[Optional[float], ...]:
        """(x, y, yaw) in the table frame; yaw is None until a subtask estimates it (S2), and
        is the circular mean modulo the shape's rotational symmetry, in [0, 2 pi / k) (a
        rectangle's yaw and yaw + pi are the same object: k = 2). A 6-DOF task: (x, y, z,
        roll, pitch, yaw), S3's mean once it runs."""
    def covariance(self) -> _F64Array:
        """Covariance of (x, y, yaw), shape (3, 3); yaw row/column zero while unknown. A
        6-DOF task: shape (6, 6), S3's in the tangent space at its mean."""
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
    def mesh(self) -> Optional[Mesh]:
        """The mesh of a 6-DOF task, else None."""
    def table_estimate(self) -> Optional[dict[str, Any]]:
        """What the table's subtasks estimated (their current estimate while they run), or
        None for a task without them: "pose" (table_x, table_y, table_yaw), "pose_covariance"
        (3, 3), "top" ((z, roll, pitch) at the table's centre, or None), "top_covariance"."""
    def particles3(self) -> Optional[tuple[_F64Array, _F64Array]]:
        """S3's particles once it runs: (poses (N, 6), weights (N,)), else None."""
    @property
    def region(self) -> _Bounds: ...
    def grid(self) -> Optional[GridBelief]:
        """A copy of S1's grid while S1 runs, else None."""
    def particles(self) -> Optional[ParticleBelief]:
        """A copy of S2's particles while S2 runs or after it finished, else None."""
    def last_choice(self) -> Optional[dict[str, float]]:
        """The reward terms of the information-driven policy's last choice, or None."""
    def consistency(self) -> dict[str, Any]:
        """The consistency diagnostic: contacts, chi2, dof, threshold, p_value, consistent,
        chi2_consistent, last_surprise, max_surprise, recent_surprising, observations,
        collapses, peak (the peak search of the evidence's likelihood from the estimate:
        None before S2's first contact or with ``peak_sigmas = 0``, else a dict of
        log_likelihood, best_log_likelihood, best (x, y, yaw), sigmas (the best pose's
        distance in reported σ) and missed). "converged" is never reported while
        ``consistent`` is False; a missed peak makes it False."""
    def fits(self) -> list[dict[str, Any]]:
        """Per S2 observation: observation, contact, log_predictive, log_peak, surprise,
        terms, surprising."""
    def finish_reason(self) -> Optional[str]:
        """Why the task ended: "converged", "contact-budget", "sweep-budget",
        "inconsistent", "no-gain", "policy-error", "contact", "not-found"; None while it
        runs."""
    @property
    def event_records(self) -> list[tuple[int, str, str]]:
        """(observations before it, kind, message) for each event; kinds: "start",
        "switch", "blocked", "back-off", "resample", "converged", "budget-spent",
        "inconsistent", "consistent", "collapse", "not-found", "fallback", "no-gain",
        "policy-error", "ignored", "reprobe", "confirmed", "spurious" ("rejected", "lost"
        from callers)."""
    def event_counts(self) -> dict[str, int]:
        """Events of each kind so far (kinds that did not occur are left out)."""
    def pending(self) -> Union[GuardedSweep, GuardedSweep3, None]:
        """The planned sweep no observation has answered yet, or None."""
    def checkpoint(self) -> bytes:
        """The Localizer's state (a planar or a 6-DOF task's) as a versioned checkpoint;
        ``Localizer.restore`` resumes it exactly (the same next action, the same estimate).
        ``pickle`` and ``copy`` use it."""
    @staticmethod
    def restore(data: bytes) -> "Localizer":
        """The Localizer saved by ``checkpoint()``, planar or 6-DOF (the bytes say which).
        DdafsError for bytes that are not a Localizer checkpoint, are truncated or corrupt,
        have another format version, or replay to another state in this build."""
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...
    def copy(self) -> "Localizer":
        """An independent copy (the Rust value cloned, without the pickle round trip)."""
    def __copy__(self) -> "Localizer": ...
    def __deepcopy__(self, memo: Any) -> "Localizer": ...
    @property
    def confirming(self) -> bool:
        """Whether a contact is held back for its confirmation sweep (``[reprobe]``)."""

@final
class Scenario:
    """A simulated scene: the object's shape and true pose (x, y, yaw), the table, and the
    sensor ("ideal": Gaussian point and normal noise, the reported stop off by the arm's stop
    error, kinematic 1 mm per axis and 1.4 mm past the first touch; "ideal-exact": the
    paper's exact stop; or "arm": the 1 kHz guarded-motion arm with a wrist FT sensor, whose
    keyword-only parameters default to None for the documented defaults; a given ``speed``
    must be positive, None keeps the task's). The whole object must lie on the table.

    ``faults`` (sensor "arm" only) adds simulated force-torque faults: a profile name
    (``"none"``, ``"harsh"``) or a dict of fault parameters (spike_rate, spike_magnitude,
    spike_duration, drop_probability, drop_hold, stale_probability, force_drift,
    torque_drift, force_walk, torque_walk, force_range, torque_range, burst_rate,
    burst_duration, burst_sigma, late_stop_samples, late_stop_probability,
    kinematic_sigma) with an optional ``"profile"`` key applied first. Unknown keys and
    bad values raise DdafsError naming them. See docs/faults.md.

    ``profile_fraction`` and ``profile_samples`` set the arm's stop-profile check
    (``StopProfile``): a stop whose force does not keep ``profile_fraction`` (default 0.5)
    of the threshold over half of the ``profile_samples`` (default 10) readings after it is
    thrown away as a transient and the sweep goes on; ``profile_fraction=0`` turns the
    check off.

    With a Mesh for ``shape`` the scene is 6-DOF: ``pose`` has six numbers (x, y, z, roll,
    pitch, yaw), the object rests on a support plate raised and tilted with it that the tip
    can touch too, and the sensor is the 3-D ideal one or the arm, whose contact physics
    acts on the mesh and the plate (``tip_height`` unused: each 3-D sweep has its own
    heights). ``friction_bound`` (default 0.5) is the bound on μ its 3-D contact estimate
    assumes (``contact_from_wrench_in_cone``; ``friction_cone=False`` gives the raw line of
    action in 3-D instead). ``height`` is the mesh's own; another value raises
    DdafsError.

    ``table_pose`` (keyword-only, 6-DOF only; DdafsError for a planar scene) is the
    table's planar pose (x, y, yaw) in the robot frame, (0, 0, 0) by default: ``pose`` and
    ``table`` stay in the table's frame, while sweeps, contacts and an episode's ``truth``
    and ``estimate`` are in the robot's. The table is a solid under the plate whose
    vertical sides the tip can touch too."""

    def __new__(
        cls,
        shape: Union[ConvexPolygon, Mesh],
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
        profile_fraction: Optional[float] = None,
        profile_samples: Optional[int] = None,
        friction_bound: Optional[float] = None,
        friction_cone: Optional[bool] = None,
        faults: Union[str, dict[str, Union[float, int, bool, str, None]], None] = None,
        table_pose: Optional[tuple[float, float, float]] = None,
    ) -> "Scenario": ...
    @property
    def stop_error(self) -> Optional[dict[str, float]]:
        """The ideal sensor's stop error (kinematic_sigma, depth_mean, depth_sigma, metres;
        all 0 for "ideal-exact"), else None."""
    @property
    def arm(self) -> Optional[dict[str, Union[float, int, bool, None]]]:
        """The arm's parameters (sensor "arm"), else None."""
    @property
    def shape(self) -> ConvexPolygon: ...
    @property
    def mesh(self) -> Optional[Mesh]:
        """The mesh of a 6-DOF scenario, else None."""
    @property
    def pose(self) -> tuple[float, ...]:
        """(x, y, yaw), or (x, y, z, roll, pitch, yaw) for a Mesh."""
    @property
    def table(self) -> _Bounds: ...
    @property
    def table_pose(self) -> Optional[tuple[float, float, float]]:
        """The table's pose (x, y, yaw) in the robot frame of a 6-DOF scenario ((0, 0, 0)
        unless given), else None."""
    @property
    def sensor(self) -> str: ...
    @property
    def faults(self) -> Optional[dict[str, Union[float, int, bool, None]]]:
        """The arm's fault parameters (sensor "arm"; all off unless set), else None."""
    @property
    def sigma_p(self) -> float: ...
    @property
    def sigma_n(self) -> float: ...
    @property
    def tip_radius(self) -> float: ...
    @property
    def height(self) -> float: ...
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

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
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

@final
class Episode:
    """The record of one ``run_episode``. A 6-DOF episode has six-number ``estimate`` and
    ``truth``, the 3-D ``error_translation`` and the geodesic ``error_rotation``; the
    planar-only fields (covariance, error_yaw, path_length, state, event_records,
    consistent, collapses, truth_sigmas, sweep_records, wrenches, faults) raise
    DdafsError for it."""

    @property
    def estimate(self) -> tuple[float, ...]:
        """Final (x, y, yaw), yaw 0.0 if the task ended before estimating it; a 6-DOF task:
        (x, y, z, roll, pitch, yaw)."""
    @property
    def covariance(self) -> _F64Array: ...
    @property
    def truth(self) -> tuple[float, ...]: ...
    @property
    def seed(self) -> int: ...
    @property
    def error_translation(self) -> float: ...
    @property
    def error_yaw(self) -> float: ...
    @property
    def error_rotation(self) -> float:
        """Geodesic rotation error modulo the mesh's symmetries (6-DOF), or the yaw error."""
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
    def event_records(self) -> list[tuple[int, str, str]]:
        """(observations before it, kind, message), kinds as ``Localizer.event_records``."""
    @property
    def finish_reason(self) -> Optional[str]:
        """As ``Localizer.finish_reason()``; None if the episode stopped before the task ended."""
    @property
    def consistent(self) -> bool:
        """Whether the consistency diagnostic held at the end."""
    @property
    def collapses(self) -> int:
        """Collapses the guard re-seeded from."""
    @property
    def converged(self) -> bool:
        """The task ended "converged": its stop rule's bounds met with the consistency
        diagnostic silent (not on a budget, not "inconsistent")."""
    @property
    def truth_sigmas(self) -> float:
        """The truth's Mahalanobis distance from the final estimate in the reported
        covariance, yaw modulo the symmetry; above 3 the truth is outside the 3σ ellipsoid
        (inf for a singular covariance and a non-zero error)."""
    @property
    def converged_wrong(self) -> bool:
        """converged, the diagnostic silent at the end and truth_sigmas > 3: a confident
        wrong answer, as the campaign summaries' ``converged_wrong`` counts."""
    @property
    def sweep_records(self) -> list[SweepRecord]: ...
    @property
    def sweeps3(self) -> list[dict[str, Any]]:
        """A 6-DOF episode's sweeps: subtask, planned, stop, contact, blocked, compute_s."""
    @property
    def wrenches(self) -> _F64Array:
        """The arm's FT stream, shape (N, 11): t, sweep, force (3), torque (3), tip (3)."""
    @property
    def faults(self) -> dict[str, int]:
        """What the simulated faults did: spikes, drops, stale, saturated (samples),
        bursts, late_stops, free_space_stops, transient_stops (stops the stop-profile
        check threw away, ``arm={"profile_fraction": ...}``) and rejected_contacts (of
        those, with the tip touching); all 0 without faults."""
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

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
    offsets: Optional[_ArrayLike] = None,
    angles_deg: Optional[_ArrayLike] = None,
    table: Optional[tuple[float, float, float, float]] = None,
) -> list[tuple[Sweep, int]]:
    """The candidate sweeps of Fig. 7 around ``estimate``. With ``table``, a candidate whose
    aim point is off the table is dropped; a start off the table moves in along the sweep to
    its edge, the end is clipped at the edge, and a candidate left no longer than the tip
    radius is dropped. Returns (Sweep, face index) pairs."""
def motion_cost(
    sweep: Sweep,
    tip: Optional[tuple[float, float]] = None,
    speed: Optional[float] = None,
    acceleration: Optional[float] = None,
) -> float: ...
DEFAULT_LINE_DISTANCE_RATIO: float
"""``WrenchContact.plausible()``'s default allowance for ``line_distance``, as a fraction of
the tip radius: sin(atan 1) = 0.7071, what friction up to mu = 1 produces."""
DEFAULT_LINE_DISTANCE_NOISE: float
"""... plus this many metres (0.003) for sensor noise."""
MAX_NORMAL_ALONG_TRAVEL: float
"""The largest n . t (0.5 = cos 60 degrees) a normal may have along the travel direction."""

@final
class WrenchContact:
    """A contact estimated from a wrist wrench by ``contact_from_wrench``. ``point``,
    ``normal`` and ``contact`` are in the table (world) frame."""

    @property
    def point(self) -> tuple[float, float, float]:
        """The contact point, table frame, metres."""
    @property
    def normal(self) -> tuple[float, float, float]:
        """The unit normal, table frame, out of the object towards the tip."""
    @property
    def contact(self) -> Contact:
        """The planar contact for ``Localizer.observe`` (no normal for a touch from above)."""
    @property
    def force(self) -> float:
        """|F|, newtons."""
    @property
    def torque_residual(self) -> float:
        """|tau - c x F|, N m: the torque a frictionless sphere contact does not explain."""
    @property
    def line_distance(self) -> float:
        """Distance of the force's line of action from the tip centre, metres."""
    @property
    def tip_radius(self) -> float: ...
    @property
    def opposes_travel(self) -> Optional[bool]:
        """Whether the normal opposes the direction of travel (n . t <= 0.5); None without
        ``travel``. False is the signature of a force with the wrong sign."""
    @property
    def along_travel(self) -> Optional[float]:
        """n . t, the cosine between the normal and the travel direction; None without
        ``travel``."""
    def plausible(self, max_line_distance: Optional[float] = None) -> bool:
        """``line_distance <= max_line_distance`` (default DEFAULT_LINE_DISTANCE_RATIO x
        tip_radius + DEFAULT_LINE_DISTANCE_NOISE) and, with ``travel``, ``opposes_travel``."""
    def __reduce__(self) -> tuple[Any, tuple[str, bytes]]: ...

def contact_from_wrench(
    force: _ArrayLike,
    torque: _ArrayLike,
    tip_centre: _ArrayLike,
    tip_radius: float,
    sensor_position: Optional[_ArrayLike] = None,
    sensor_rotation: Optional[_ArrayLike] = None,
    min_force: float = 1.0,
    model: str = "frictionless",
    travel: Optional[_ArrayLike] = None,
    friction_bound: float = 0.5,
    force_sigma: float = 0.67,
    torque_sigma: float = 0.0134,
) -> WrenchContact:
    """Contact point and normal from a wrist wrench on a spherical tip.

    Frames: ``force`` (N) and ``torque`` (N m, about the sensor origin) are the wrench the
    environment exerts on the tool, in the **sensor frame**; ``tip_centre`` is the sphere's
    centre in the **sensor frame** (e.g. (0, 0, 0.2) for a tip 0.2 m along the sensor's +z),
    not in the table frame; ``sensor_position`` and ``sensor_rotation`` (3 x 3, sensor to
    table) are the sensor's pose in the **table frame** (identity if None); ``travel`` (2 or
    3 values) is the tip's direction of motion in the **table frame**. The result is in the
    table frame.

    ``model="frictionless"`` (default): the normal is the force's direction. ``model="line"``:
    the contact is where the force's line of action meets the sphere, which undoes the
    friction tilt (up to atan mu) of a sliding tip: use it for guarded sweeps. With ``travel``,
    ``opposes_travel`` flags a force of the wrong sign and ``plausible()`` includes it.
    ``model="cone"`` (needs ``travel``): the line of action's normal kept where Coulomb
    friction can put it (in the plane of force and travel, within atan ``friction_bound`` of
    the force), the posterior mean given the reading's errors per axis ``force_sigma`` (N)
    and ``torque_sigma`` (N m); the defaults are the simulated arm's. Use it for 3-D
    normals: the raw line of action tilts them by up to 20 degrees along the tool."""

def judge_stop_profile(
    forces: _ArrayLike,
    threshold: float,
    fraction: float = 0.5,
    samples: int = 10,
) -> str:
    """Judges a guarded stop from its force profile: ``forces`` (N, 3), the force readings
    after the one that fired the stop, oldest first (any frame: only |F| counts), and the
    stop's ``threshold`` (N). ``"sustained"`` (a contact) when at least half of the first
    ``samples`` keep |F| >= ``fraction`` * threshold, ``"transient"`` (a spike, a burst)
    otherwise, ``"unjudged"`` when ``forces`` is empty. Bad settings or non-finite forces
    raise DdafsError naming them."""

def run_episode(
    task: TaskSpec,
    scenario: Scenario,
    seed: _Seed,
    record: Optional[Union[str, os.PathLike[str]]] = None,
    profile: str = "foxglove",
) -> Episode:
    """One episode, reproducible from ``seed``; with ``record`` also written as an MCAP file.
    A 6-DOF scenario (a Mesh) is recorded as a 6-DOF log (profile "foxglove" only; "ros2"
    raises DdafsError)."""
def read_episode(path: Union[str, os.PathLike[str]], lenient: bool = False) -> dict[str, Any]:
    """A recorded episode as a dict of numpy arrays (see the module docs). ``dofs`` is 3 or
    6; a 6-DOF log's arrays are 3-D (``estimates`` (M, 6), ``covariances`` (M, 6, 6),
    ``particles`` (K, 7)) and it has ``mesh`` and ``truth``."""
def replay_log(
    path: Union[str, os.PathLike[str]],
    task: Optional[TaskSpec] = None,
    shape: Optional[ConvexPolygon] = None,
    table: Optional[_Bounds] = None,
    seed: Optional[_Seed] = None,
    lenient: bool = False,
    contacts_from_wrenches: bool = False,
    arm: Optional[dict[str, float]] = None,
    bag: Optional[dict[str, Union[str, float]]] = None,
) -> dict[str, Any]:
    """Re-runs the estimator on a log's /ddafs/observation messages (contacts from its
    /wrench stream with contacts_from_wrenches), or on the guarded moves of a rosbag2 bag
    (an MCAP file of CDR messages or a bag directory; contacts from its WrenchStamped
    stream, `bag` options as in docs/ros2.md). A 6-DOF log replays through a Localizer3
    built from its setup (``dofs`` 6, a six-number ``estimate``, ``covariance`` (6, 6) or
    None, ``finish_reason``; with table subtasks ``table_pose`` (x, y, yaw), ``table_top``
    (z, roll, pitch) or None and ``table_matches_recording``)."""
def plot_episode(
    path: Union[str, os.PathLike[str]], out_dir: Union[str, os.PathLike[str]]
) -> list[str]:
    """Writes grid.png and particles.png of a recorded episode; returns their paths."""

# Pickling and campaigns (used by ddafs/__init__ and ddafs/campaign.py).
def _restore(kind: str, state: bytes) -> Any: ...
def _campaign_plan(
    preset: str,
    episodes: int = 100,
    runs: int = 3,
    seed: int = 1,
    policy: Optional[str] = None,
    task: Optional[TaskSpec] = None,
    particles: list[int] = ...,
    mode: Optional[str] = None,
    sensor: Optional[str] = None,
    arm: list[str] = ...,
    faults: list[str] = ...,
) -> dict[str, Any]: ...
def _cell_episodes(
    scenario: Scenario, seed: int, start: int, stop: int
) -> list[tuple[int, float, float, float, int]]: ...
def _episode_seed(seed: int, k: int) -> int: ...
def _run_batch(
    task: TaskSpec,
    scenarios: Sequence[Scenario],
    episodes: Sequence[tuple[int, float, float, float, int]],
    threads: Optional[int] = None,
) -> list[Episode]: ...
def _summarise_cell(
    task: TaskSpec,
    scenario: Scenario,
    table_m: float,
    particles: int,
    mode: str,
    policy: str,
    episodes: Sequence[Episode],
    label: Optional[str] = None,
    sensor: Optional[str] = None,
) -> str: ...
def _task_labels(task: TaskSpec) -> tuple[int, str]: ...
def _decoupling_rows() -> list[tuple[str, TaskSpec]]: ...
def _run_decoupling(
    rows: Sequence[tuple[str, TaskSpec]],
    episodes: int = 100,
    seed: int = 1,
    sensor: Optional[str] = None,
    arm: list[str] = ...,
    faults: list[str] = ...,
    threads: Optional[int] = None,
) -> str: ...
