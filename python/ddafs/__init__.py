"""ddafs: touch-based object localisation with D-DAFS.

A robot arm with a wrist force-torque sensor and a spherical tip makes guarded sweeps over a
table. Every sweep is evidence about the object's planar pose (x, y, yaw): a sweep that ends
in a contact says where a face is, a sweep without contact says where the object is not.
D-DAFS splits the estimate by degrees of freedom:

* S1, :class:`GridBelief`: a grid over (x, y) with the object as its bounding circle and the
  penetration-depth model (paper Eq. 5-9);
* S2, :class:`ParticleBelief`: particles over (x, y, yaw) with the object as a convex polygon,
  the swept-area no-contact model (Eq. 10-13) and the contact model (Eq. 14-15).

The loop itself: a :class:`TaskSpec` (the paper's task, :meth:`TaskSpec.paper_rectangle`, or
one loaded with :meth:`TaskSpec.from_toml`) drives a :class:`Localizer`, which plans
:class:`GuardedSweep` actions and takes their outcomes from any robot, real or scripted. In
simulation, :func:`run_episode` runs a task against a :class:`Scenario` (object, true pose,
table, sensor: ``"ideal"`` or ``"arm"``, a 1 kHz guarded-motion arm with a wrist FT
sensor) and returns an :class:`Episode` with one :class:`SweepRecord` per sweep.

A real controller turns its FT reading into a :class:`Contact` with
:func:`contact_from_wrench` (a point contact on the spherical tip, with a torque check and,
given the direction of travel, a sign check in :class:`WrenchContact`; ``model="line"`` for a
sliding tip). :meth:`Localizer.observe` checks each outcome against the planned sweep, and
:meth:`Localizer.consistency` says whether the evidence still explains the estimate (see
``docs/controller.md``).

``run_episode(..., record="ep.mcap")`` also writes the episode as an MCAP file (Foxglove's
schemas; ``profile="ros2"``: a rosbag2 file of standard ROS 2 types); :func:`read_episode`
reads one back as numpy arrays, :func:`replay_log` re-runs the estimator on a log's
observations or on a rosbag2 bag's guarded moves (``docs/ros2.md``), and
:func:`plot_episode` draws the belief as PNGs.

The measurement-model kernels (:func:`penetration_depth`, :func:`depth_alpha`,
:func:`intersected_area`, :func:`max_sweepable_area`, :func:`no_contact_likelihood`,
:func:`contact_likelihood`) are exposed as vectorised functions over float64 numpy arrays.

Where to sense next: :func:`expected_information_gain` (Eq. 2) of a sweep for either belief,
:func:`reward_terms` (Eq. 1: information gain against motion and computation cost) over
candidate sweeps from :func:`face_candidates` (Fig. 7), and :func:`motion_cost`. The
information-driven S2 policy is ``TaskSpec.paper_rectangle(policy="info")``.

Every value type pickles and copies exactly (a :class:`Localizer` through
:meth:`Localizer.checkpoint`, so a controller can resume mid-task bit-identically), and
:func:`campaign` runs the CLI's presets or custom :class:`CampaignCell` s in batches,
in-process or on a ``concurrent.futures`` executor, Dask or Ray (see
``docs/python-at-scale.md``); :func:`decoupling` runs the decoupling study (the chain
against one 6-DOF particle stage, ``ddafs campaign --preset decoupling``).

For the 6-DOF stage, :class:`Mesh` is a closed triangle mesh (from vertices and triangles,
:meth:`Mesh.from_file` for STL and OBJ, or :meth:`Mesh.box` and :meth:`Mesh.extrude`), with
its volume, footprint and bounding radius. A 6-DOF task (``TaskSpec.builtin("plate-6dof")``)
runs S1 and S2 on the mesh's footprint and then S3 over (x, y, z, roll, pitch, yaw): a
:class:`Localizer` built with a :class:`Mesh` plans :class:`GuardedSweep3` actions and takes
:class:`Sweep3` and :class:`Contact3` outcomes, and a :class:`Scenario` built with a
:class:`Mesh` and a six-number pose runs it in simulation (the 3-D ideal sensor, the object
on a raised and tilted support plate).

Units are SI (metres, radians); yaw is counter-clockwise. Invalid input raises
:class:`DdafsError`, a subclass of :class:`ValueError`.
"""

from ._ddafs import (
    Contact,
    Contact3,
    ConvexPolygon,
    DdafsError,
    Episode,
    GridBelief,
    GuardedSweep,
    GuardedSweep3,
    Localizer,
    Mesh,
    ParticleBelief,
    Rectangle,
    Scenario,
    Sweep,
    Sweep3,
    SweepRecord,
    TaskSpec,
    WrenchContact,
    __version__,
    contact_from_wrench,
    judge_stop_profile,
    contact_likelihood,
    depth_alpha,
    expected_information_gain,
    face_candidates,
    intersected_area,
    max_sweepable_area,
    motion_cost,
    no_contact_likelihood,
    penetration_depth,
    reward_terms,
    plot_episode,
    read_episode,
    replay_log,
    run_episode,
)
from .campaign import CampaignCell, CampaignError, CampaignResult, campaign
from .decoupling import decoupling, decoupling_rows
from ._ddafs import (
    DEFAULT_LINE_DISTANCE_NOISE,
    DEFAULT_LINE_DISTANCE_RATIO,
    MAX_NORMAL_ALONG_TRAVEL,
)

__all__ = [
    "DdafsError",
    "Rectangle",
    "ConvexPolygon",
    "Mesh",
    "Sweep",
    "Sweep3",
    "Contact3",
    "GuardedSweep3",
    "Contact",
    "penetration_depth",
    "intersected_area",
    "max_sweepable_area",
    "no_contact_likelihood",
    "contact_likelihood",
    "depth_alpha",
    "GridBelief",
    "ParticleBelief",
    "TaskSpec",
    "GuardedSweep",
    "Localizer",
    "Scenario",
    "Episode",
    "SweepRecord",
    "run_episode",
    "expected_information_gain",
    "reward_terms",
    "face_candidates",
    "motion_cost",
    "WrenchContact",
    "contact_from_wrench",
    "judge_stop_profile",
    "read_episode",
    "replay_log",
    "plot_episode",
    "campaign",
    "CampaignCell",
    "CampaignResult",
    "CampaignError",
    "decoupling",
    "decoupling_rows",
    "DEFAULT_LINE_DISTANCE_NOISE",
    "DEFAULT_LINE_DISTANCE_RATIO",
    "MAX_NORMAL_ALONG_TRAVEL",
    "__version__",
]
