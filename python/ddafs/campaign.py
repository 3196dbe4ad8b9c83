"""Campaigns from Python: many episodes, in batches, on any executor.

:func:`campaign` runs either one of the CLI's presets (``ddafs campaign --preset ...``:
``paper-fig8``, ``paper-fig9``, ``ablation``, ``paper-robot``, ``paper-robot-random``,
``robot-heldout``) or arbitrary :class:`CampaignCell` s (a task and a scenario, a list of scenarios
or a scenario generator, with a number of episodes and a seed). The episodes go out in
batches:

* ``executor=None``: in this process, each batch on the Rust thread pool (rayon);
* any :class:`concurrent.futures.Executor` (``ProcessPoolExecutor``, a Ray- or
  MPI-backed executor, ...);
* a ``dask.distributed.Client``;
* ``executor="ray"``: Ray tasks (``ray.init()`` is called if Ray is not running).

Every episode's pose and seed are fixed by the plan before anything runs: they depend on
the base seed, the cell and the episode's index only (as in ``ddafs campaign``), so the
results are the same, bit for bit, whichever executor and however many workers run them.
Only the wall-clock fields (``compute_time_s`` per episode, ``sweep_compute_ms`` and
``s1_sweep_compute_ms`` per cell) measure the machine; :meth:`CampaignResult.without_timings`
leaves them out.

A batch that raises, or whose worker dies, is submitted again up to ``retries`` times;
after that it is named in the :class:`CampaignError` (or, with ``errors="report"``, in
:attr:`CampaignResult.failures`). No episode is dropped silently: a batch that comes back
with the wrong number of episodes is a failure too.

pandas, Dask, Ray and tqdm are optional and imported only when used.
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import os
import sys
import time
from dataclasses import dataclass
from typing import Any, Callable, Dict, Iterable, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import _ddafs
from ._ddafs import Episode, Scenario, TaskSpec

__all__ = [
    "CampaignCell",
    "CampaignError",
    "CampaignResult",
    "campaign",
    "run_batch",
    "PRESETS",
]

#: The presets of ``ddafs campaign``.
PRESETS = (
    "paper-fig8",
    "paper-fig9",
    "ablation",
    "paper-robot",
    "paper-robot-random",
    "robot-heldout",
)

#: Per-cell summary fields that are wall-clock times (they differ run to run).
TIMING_FIELDS = ("sweep_compute_ms", "s1_sweep_compute_ms")

SpecTuple = Tuple[int, float, float, float, int]


class CampaignError(RuntimeError):
    """Batches failed after their retries; ``failures`` names each with its error."""

    def __init__(self, failures: List[str]) -> None:
        self.failures = list(failures)
        super().__init__(
            f"{len(failures)} batch(es) failed: " + "; ".join(self.failures)
        )


@dataclass(frozen=True)
class CampaignCell:
    """A custom campaign cell: ``task`` on ``scenario`` for ``episodes`` episodes.

    ``scenario`` is a :class:`~ddafs.Scenario` (its pose is replaced, per episode, by a
    random one with the whole object on the table, drawn from ``seed`` and the episode
    index as the simulation presets draw theirs), a sequence of Scenarios (episode ``k``
    runs ``scenario[k % len]`` at its own pose; ``episodes`` defaults to the length), or
    a callable ``f(k) -> Scenario`` (called here, in the driver, for each ``k``; it must
    be deterministic). Episode ``k``'s seed is ``seed + 1 000 003 k``. ``label`` names the
    cell in the summary (its ``mode`` field) and in errors.
    """

    task: TaskSpec
    scenario: Union[Scenario, Sequence[Scenario], Callable[[int], Scenario]]
    episodes: Optional[int] = None
    seed: int = 1
    label: Optional[str] = None


@dataclass
class _Planned:
    task: TaskSpec
    scenarios: List[Scenario]  # one, or one per episode
    episodes: List[SpecTuple]
    table_m: float
    particles: int
    mode: str
    policy: str
    label: Optional[str]
    sensor: Optional[str]
    name: str

    def scenarios_for(self, a: int, b: int) -> List[Scenario]:
        return self.scenarios if len(self.scenarios) == 1 else self.scenarios[a:b]


def run_batch(
    task: TaskSpec,
    scenarios: List[Scenario],
    episodes: List[SpecTuple],
    threads: Optional[int] = None,
) -> List[Episode]:
    """Runs one batch (in Rust, with the GIL released): ``task`` on each episode
    ``(index, x, y, yaw, seed)`` with its scenario (one for all, or one per episode).
    This is the function the executors' workers call."""
    return _ddafs._run_batch(task, scenarios, episodes, threads)


def _plan_preset(preset: str, **kw: Any) -> Tuple[Dict[str, Any], List[_Planned]]:
    plan = _ddafs._campaign_plan(preset, **kw)
    cells = []
    for i, c in enumerate(plan["cells"]):
        what = c["label"] or f"{c['table_m']} m, {c['particles']} particles, {c['mode']}"
        if c["sensor"]:
            what += f", {c['sensor']}"
        cells.append(
            _Planned(
                task=c["task"],
                scenarios=[c["scenario"]],
                episodes=list(c["episodes"]),
                table_m=c["table_m"],
                particles=c["particles"],
                mode=c["mode"],
                policy=c["policy"],
                label=c["label"],
                sensor=c["sensor"],
                name=f"cell {i} ({what})",
            )
        )
    return plan, cells


def _plan_cell(i: int, cell: CampaignCell) -> _Planned:
    if not isinstance(cell, CampaignCell):
        raise _ddafs.DdafsError(
            f"cells[{i}] must be a ddafs.CampaignCell, got {type(cell).__name__}"
        )
    if not isinstance(cell.task, TaskSpec):
        raise _ddafs.DdafsError(
            f"cells[{i}].task must be a TaskSpec, got {type(cell.task).__name__}"
        )
    seed = int(cell.seed)
    if seed < 0 or seed >= 2**64:
        raise _ddafs.DdafsError(f"cells[{i}].seed must be in [0, 2**64), got {seed}")
    sc = cell.scenario
    if isinstance(sc, Scenario):
        n = 100 if cell.episodes is None else int(cell.episodes)
        if n < 0:
            raise _ddafs.DdafsError(f"cells[{i}].episodes must be >= 0, got {n}")
        scenarios = [sc]
        episodes = list(_ddafs._cell_episodes(sc, seed, 0, n))
    elif callable(sc):
        if cell.episodes is None:
            raise _ddafs.DdafsError(
                f"cells[{i}]: a scenario generator needs episodes=N"
            )
        n = int(cell.episodes)
        scenarios = []
        for k in range(n):
            s = sc(k)
            if not isinstance(s, Scenario):
                raise _ddafs.DdafsError(
                    f"cells[{i}].scenario({k}) returned {type(s).__name__}, not a Scenario"
                )
            scenarios.append(s)
        episodes = [
            (k, *s.pose, _ddafs._episode_seed(seed, k)) for k, s in enumerate(scenarios)
        ]
    else:
        given = list(sc)
        if not given or not all(isinstance(s, Scenario) for s in given):
            raise _ddafs.DdafsError(
                f"cells[{i}].scenario must be a Scenario, a non-empty sequence of "
                "Scenarios or a callable returning one"
            )
        n = len(given) if cell.episodes is None else int(cell.episodes)
        if n < 0:
            raise _ddafs.DdafsError(f"cells[{i}].episodes must be >= 0, got {n}")
        scenarios = [given[k % len(given)] for k in range(n)]
        episodes = [
            (k, *s.pose, _ddafs._episode_seed(seed, k)) for k, s in enumerate(scenarios)
        ]
    first = scenarios[0] if scenarios else sc  # type: ignore[assignment]
    table = first.table if isinstance(first, Scenario) else (0.0, 0.0, 1.0, 1.0)
    particles, policy = _ddafs._task_labels(cell.task)
    label = cell.label if cell.label is not None else cell.task.name
    return _Planned(
        task=cell.task,
        scenarios=scenarios if scenarios else [],
        episodes=episodes,
        table_m=table[2] - table[0],
        particles=particles,
        mode=label,
        policy=policy,
        label=None,
        sensor=None,
        name=f"cell {i} ({label})",
    )


# --- executors -------------------------------------------------------------------------


class _Backend:
    def submit(self, fn: Callable[..., Any], args: Tuple[Any, ...]) -> Any:
        raise NotImplementedError

    def wait_first(self, handles: List[Any]) -> List[Any]:
        raise NotImplementedError

    def result(self, handle: Any) -> Any:
        raise NotImplementedError

    workers: int = 1


class _InProcess(_Backend):
    """Runs each batch when it is submitted; the handle is its outcome."""

    def submit(self, fn: Callable[..., Any], args: Tuple[Any, ...]) -> Any:
        try:
            return ("ok", fn(*args))
        except Exception as e:  # noqa: BLE001 - reported by name
            return ("error", e)

    def wait_first(self, handles: List[Any]) -> List[Any]:
        return handles[:1]

    def result(self, handle: Any) -> Any:
        kind, v = handle
        if kind == "error":
            raise v
        return v


class _Futures(_Backend):
    def __init__(self, ex: concurrent.futures.Executor) -> None:
        self.ex = ex
        self.workers = getattr(ex, "_max_workers", None) or os.cpu_count() or 1

    def submit(self, fn: Callable[..., Any], args: Tuple[Any, ...]) -> Any:
        try:
            return self.ex.submit(fn, *args)
        except Exception as e:  # noqa: BLE001 - e.g. a broken pool
            f: concurrent.futures.Future[Any] = concurrent.futures.Future()
            f.set_exception(e)
            return f

    def wait_first(self, handles: List[Any]) -> List[Any]:
        done, _ = concurrent.futures.wait(
            handles, return_when=concurrent.futures.FIRST_COMPLETED
        )
        return list(done)

    def result(self, handle: Any) -> Any:
        return handle.result()


class _Dask(_Backend):
    def __init__(self, client: Any) -> None:
        import distributed  # noqa: F401 - checked by the caller

        self.client = client
        try:
            self.workers = max(1, len(client.scheduler_info().get("workers", {})))
        except Exception:  # noqa: BLE001
            self.workers = 1

    def submit(self, fn: Callable[..., Any], args: Tuple[Any, ...]) -> Any:
        return self.client.submit(fn, *args, pure=False)

    def wait_first(self, handles: List[Any]) -> List[Any]:
        import distributed

        done, _ = distributed.wait(handles, return_when="FIRST_COMPLETED")
        return list(done)

    def result(self, handle: Any) -> Any:
        return handle.result()


class _Ray(_Backend):
    def __init__(self) -> None:
        try:
            import ray
        except ImportError as e:  # pragma: no cover - ray is installed by the test command
            raise ImportError(
                'executor="ray" needs Ray: pip install ray'
            ) from e
        if not ray.is_initialized():
            ray.init(include_dashboard=False, log_to_driver=False)
        self.ray = ray
        self.workers = max(1, int(ray.cluster_resources().get("CPU", 1)))
        self._remote: Dict[Any, Any] = {}

    def submit(self, fn: Callable[..., Any], args: Tuple[Any, ...]) -> Any:
        r = self._remote.get(fn)
        if r is None:
            r = self._remote[fn] = self.ray.remote(fn)
        return r.remote(*args)

    def wait_first(self, handles: List[Any]) -> List[Any]:
        done, _ = self.ray.wait(handles, num_returns=1)
        return list(done)

    def result(self, handle: Any) -> Any:
        return self.ray.get(handle)


def _backend(executor: Any) -> _Backend:
    if executor is None:
        return _InProcess()
    if isinstance(executor, str):
        if executor == "ray":
            return _Ray()
        raise _ddafs.DdafsError(
            f'unknown executor {executor!r}; expected None, "ray", a '
            "concurrent.futures.Executor or a dask.distributed.Client"
        )
    mod = type(executor).__module__ or ""
    if mod.split(".")[0] == "distributed" and hasattr(executor, "submit"):
        return _Dask(executor)
    if isinstance(executor, concurrent.futures.Executor):
        return _Futures(executor)
    raise _ddafs.DdafsError(
        f"executor must be None, \"ray\", a concurrent.futures.Executor or a "
        f"dask.distributed.Client, got {type(executor).__name__}"
    )


# --- progress --------------------------------------------------------------------------


class _Progress:
    def __init__(self, total: int, progress: Any) -> None:
        self.total = total
        self.done = 0
        self.callback = progress if callable(progress) else None
        self.bar: Any = None
        self.plain = False
        self.t0 = time.monotonic()
        if progress is True and sys.stderr.isatty():
            try:
                from tqdm.auto import tqdm  # type: ignore[import-untyped,unused-ignore]

                self.bar = tqdm(total=total, unit="episode", desc="ddafs campaign")
            except ImportError:
                self.plain = True

    def update(self, n: int) -> None:
        self.done += n
        if self.bar is not None:
            self.bar.update(n)
        elif self.plain:
            width = 30
            full = int(width * self.done / max(self.total, 1))
            rate = self.done / max(time.monotonic() - self.t0, 1e-9)
            sys.stderr.write(
                f"\rddafs campaign [{'#' * full}{'.' * (width - full)}] "
                f"{self.done}/{self.total} episodes ({rate:.1f}/s)"
            )
            sys.stderr.flush()
        if self.callback is not None:
            self.callback(self.done, self.total)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
        elif self.plain:
            sys.stderr.write("\n")


# --- the result ------------------------------------------------------------------------

_COLUMNS: Dict[str, Any] = {
    "cell": np.int64,
    "episode": np.int64,
    "seed": np.uint64,
    "truth_x": np.float64,
    "truth_y": np.float64,
    "truth_yaw": np.float64,
    "estimate_x": np.float64,
    "estimate_y": np.float64,
    "estimate_yaw": np.float64,
    "error_translation": np.float64,
    "error_yaw": np.float64,
    "success": np.bool_,
    "found": np.bool_,
    "consistent": np.bool_,
    "sweeps": np.int64,
    "collapses": np.int64,
    "path_length": np.float64,
    "compute_time_s": np.float64,
    "finish_reason": object,
}


def _rows(cell: int, episodes: List[Episode]) -> Dict[str, List[Any]]:
    out: Dict[str, List[Any]] = {k: [] for k in _COLUMNS}
    for k, e in enumerate(episodes):
        t, q = e.truth, e.estimate
        for name, v in (
            ("cell", cell),
            ("episode", k),
            ("seed", e.seed),
            ("truth_x", t[0]),
            ("truth_y", t[1]),
            ("truth_yaw", t[2]),
            ("estimate_x", q[0]),
            ("estimate_y", q[1]),
            ("estimate_yaw", q[2]),
            ("error_translation", e.error_translation),
            ("error_yaw", e.error_yaw),
            ("success", e.success),
            ("found", e.found),
            ("consistent", e.consistent),
            ("sweeps", e.sweeps),
            ("collapses", e.collapses),
            ("path_length", e.path_length),
            ("compute_time_s", e.compute_time_s),
            ("finish_reason", e.finish_reason),
        ):
            out[name].append(v)
    return out


def _columns(rows: Dict[str, List[Any]]) -> Dict[str, np.ndarray]:
    cols = {}
    for k, dt in _COLUMNS.items():
        if dt is object:
            a = np.empty(len(rows[k]), dtype=object)
            a[:] = rows[k]
        else:
            a = np.asarray(rows[k], dtype=dt)
        cols[k] = a
    return cols


class CampaignResult:
    """What :func:`campaign` returns.

    * :attr:`summary`: the same document as ``ddafs campaign --json`` (``preset`` and
      ``cells``, plus ``poses_deg`` for the robot-trial presets); custom cells have preset
      ``"custom"``.
    * :attr:`cells`: ``summary["cells"]``, one dict per cell.
    * :attr:`episodes`: per-episode records as numpy columns (``cell``, ``episode``,
      ``seed``, ``truth_x`` ... ``finish_reason``), in cell then episode order.
    * :attr:`failures`: the batches that failed after their retries (with
      ``errors="report"``), by name.
    """

    def __init__(
        self,
        summary: Dict[str, Any],
        episodes: Dict[str, np.ndarray],
        failures: Optional[List[str]] = None,
        seconds: float = float("nan"),
        batches: int = 0,
    ) -> None:
        self.summary = summary
        self.episodes = episodes
        self.failures = list(failures or [])
        #: Wall-clock seconds the campaign took (NaN when read from JSON).
        self.seconds = seconds
        #: Batches it ran.
        self.batches = batches

    @property
    def cells(self) -> List[Dict[str, Any]]:
        """One summary dict per cell."""
        return list(self.summary.get("cells", []))

    def __len__(self) -> int:
        return int(len(self.episodes["cell"]))

    def __repr__(self) -> str:
        return (
            f"CampaignResult(preset={self.summary.get('preset')!r}, "
            f"cells={len(self.cells)}, episodes={len(self)}, failures={len(self.failures)})"
        )

    def without_timings(self) -> Dict[str, Any]:
        """The summary and the episode columns without the wall-clock fields: what is
        identical whichever executor ran the campaign."""
        s = json.loads(json.dumps(self.summary))
        for c in s.get("cells", []):
            for k in TIMING_FIELDS:
                c.pop(k, None)
        eps = {
            k: v.tolist() for k, v in self.episodes.items() if k != "compute_time_s"
        }
        return {"summary": s, "episodes": eps, "failures": list(self.failures)}

    def to_pandas(self) -> Any:
        """The per-episode records as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd  # type: ignore[import-untyped,unused-ignore]
        except ImportError as e:
            raise ImportError(
                "CampaignResult.to_pandas needs pandas: pip install pandas"
            ) from e
        return pd.DataFrame({k: v for k, v in self.episodes.items()})

    def to_json(self, path: Optional[Union[str, "os.PathLike[str]"]] = None) -> str:
        """The result as JSON text (and written to ``path`` if given); floats are written
        exactly (``from_json`` reads back equal arrays)."""
        doc = {
            "format": "ddafs-campaign",
            "version": 1,
            "summary": self.summary,
            "episodes": {k: v.tolist() for k, v in self.episodes.items()},
            "failures": self.failures,
        }
        text = json.dumps(doc)
        if path is not None:
            with open(path, "w", encoding="utf-8") as f:
                f.write(text)
        return text

    @classmethod
    def from_json(cls, text_or_path: Union[str, "os.PathLike[str]"]) -> "CampaignResult":
        """A result written by :meth:`to_json`, from its text or a path."""
        text = str(text_or_path)
        if not text.lstrip().startswith("{"):
            with open(text_or_path, encoding="utf-8") as f:
                text = f.read()
        doc = json.loads(text)
        if doc.get("format") != "ddafs-campaign":
            raise _ddafs.DdafsError("not a ddafs campaign result (format field)")
        if doc.get("version") != 1:
            raise _ddafs.DdafsError(
                f"campaign result version {doc.get('version')!r}; this ddafs reads version 1"
            )
        rows = doc["episodes"]
        missing = [k for k in _COLUMNS if k not in rows]
        if missing:
            raise _ddafs.DdafsError(f"campaign result: missing episode columns {missing}")
        return cls(doc["summary"], _columns(rows), doc.get("failures", []))


# --- the driver ------------------------------------------------------------------------


def campaign(
    preset: Optional[str] = None,
    *,
    cells: Optional[Sequence[CampaignCell]] = None,
    episodes: int = 100,
    runs: int = 3,
    seed: int = 1,
    policy: Optional[str] = None,
    task: Optional[TaskSpec] = None,
    particles: Iterable[int] = (),
    mode: Optional[str] = None,
    sensor: Optional[str] = None,
    arm: Iterable[str] = (),
    faults: Iterable[str] = (),
    executor: Any = None,
    batch_size: Optional[int] = None,
    threads: Optional[int] = None,
    retries: int = 2,
    errors: str = "raise",
    progress: Union[bool, Callable[[int, int], Any]] = True,
    batch_function: Optional[Callable[..., List[Episode]]] = None,
) -> CampaignResult:
    """Runs a campaign: a preset of ``ddafs campaign`` or custom ``cells``.

    With ``preset``, the other arguments are the CLI's (``episodes`` per cell, ``runs``
    per pose for ``paper-robot``, ``seed``, ``policy``, ``task`` replacing the preset's,
    ``particles`` and ``mode`` filters, ``sensor``, ``arm`` and ``faults`` settings).
    With ``cells``, a list of :class:`CampaignCell`.

    ``executor``: None (in-process), a ``concurrent.futures.Executor``, a
    ``dask.distributed.Client`` or ``"ray"``. ``batch_size``: episodes per batch
    (default 32 in-process, else enough for about four batches per worker and cell,
    at most 32). ``threads``: Rust threads per batch (default: every core in-process,
    1 on an executor, whose workers supply the parallelism). ``retries``: resubmissions
    of a failed batch. ``errors``: ``"raise"`` (a :class:`CampaignError` naming the failed
    batches) or ``"report"`` (the result lists them in ``failures``; cells missing
    episodes are summarised over those that ran). ``progress``: True for a bar on a
    terminal (tqdm if installed), False for none, or a callable ``f(done, total)``.
    ``batch_function``: what the workers run instead of :func:`run_batch` (same
    signature), e.g. to instrument it.
    """
    if (preset is None) == (cells is None):
        raise _ddafs.DdafsError("give either preset=NAME or cells=[...], not both")
    if errors not in ("raise", "report"):
        raise _ddafs.DdafsError(f'errors must be "raise" or "report", got {errors!r}')
    if retries < 0:
        raise _ddafs.DdafsError(f"retries must be >= 0, got {retries}")
    if batch_size is not None and batch_size < 1:
        raise _ddafs.DdafsError(f"batch_size must be >= 1, got {batch_size}")
    if preset is not None:
        plan, planned = _plan_preset(
            preset,
            episodes=episodes,
            runs=runs,
            seed=seed,
            policy=policy,
            task=task,
            particles=list(particles),
            mode=mode,
            sensor=sensor,
            arm=list(arm),
            faults=list(faults),
        )
        head: Dict[str, Any] = {"preset": plan["preset"]}
        if plan["trials"]:
            head["poses_deg"] = [list(p) for p in plan["poses_deg"]]
    else:
        assert cells is not None
        planned = [_plan_cell(i, c) for i, c in enumerate(cells)]
        head = {"preset": "custom"}

    backend = _backend(executor)
    in_process = isinstance(backend, _InProcess)
    per_batch_threads = threads if (threads is not None or in_process) else 1
    fn = batch_function or run_batch

    # Batches: (cell, first, last) with the arguments for the worker.
    batches: List[Tuple[int, int, int]] = []
    for ci, c in enumerate(planned):
        n = len(c.episodes)
        if batch_size is not None:
            size = batch_size
        elif in_process:
            size = 32
        else:
            size = max(1, min(32, math.ceil(n / (4 * max(backend.workers, 1)))))
        for a in range(0, n, size):
            batches.append((ci, a, min(n, a + size)))

    def args_of(b: Tuple[int, int, int]) -> Tuple[Any, ...]:
        ci, a, z = b
        c = planned[ci]
        return (c.task, c.scenarios_for(a, z), c.episodes[a:z], per_batch_threads)

    def name_of(b: Tuple[int, int, int]) -> str:
        ci, a, z = b
        return f"{planned[ci].name} episodes {a}-{z - 1}"

    total = sum(len(c.episodes) for c in planned)
    bar = _Progress(total, progress)
    results: Dict[Tuple[int, int, int], List[Episode]] = {}
    failures: List[str] = []
    attempts: Dict[Tuple[int, int, int], int] = {}
    t0 = time.perf_counter()
    try:
        pending: Dict[Any, Tuple[Tuple[int, int, int], Any]] = {}
        queue = list(batches)
        # In-process: one batch at a time; elsewhere everything goes out at once.
        while queue or pending:
            while queue and (not in_process or not pending):
                b = queue.pop(0)
                attempts[b] = attempts.get(b, 0) + 1
                h = backend.submit(fn, args_of(b))
                pending[_key(h)] = (b, h)
            handles = [v[1] for v in pending.values()]
            for h in backend.wait_first(handles):
                b, _ = pending.pop(_key(h))
                try:
                    eps = backend.result(h)
                    want = b[2] - b[1]
                    if not isinstance(eps, list) or len(eps) != want:
                        got = len(eps) if isinstance(eps, list) else type(eps).__name__
                        raise RuntimeError(f"returned {got} episodes, expected {want}")
                except Exception as e:  # noqa: BLE001 - retried, then named
                    if attempts[b] <= retries:
                        queue.append(b)
                    else:
                        failures.append(
                            f"{name_of(b)} (after {attempts[b]} attempts): "
                            f"{type(e).__name__}: {e}"
                        )
                    continue
                results[b] = eps
                bar.update(len(eps))
    finally:
        bar.close()
    seconds = time.perf_counter() - t0
    if failures and errors == "raise":
        raise CampaignError(failures)

    summaries = []
    rows: Dict[str, List[Any]] = {k: [] for k in _COLUMNS}
    for ci, c in enumerate(planned):
        done: List[Episode] = []
        for b in batches:
            if b[0] == ci and b in results:
                done.extend(results[b])
        text = _ddafs._summarise_cell(
            c.task,
            c.scenarios[0] if c.scenarios else _placeholder_scenario(),
            c.table_m,
            c.particles,
            c.mode,
            c.policy,
            done,
            c.label,
            c.sensor,
        )
        summaries.append(json.loads(text))
        r = _rows(ci, done)
        # Episode numbers as planned (a failed batch leaves a gap).
        r["episode"] = [
            e[0]
            for b in batches
            if b[0] == ci and b in results
            for e in c.episodes[b[1] : b[2]]
        ]
        for k in rows:
            rows[k].extend(r[k])
    head["cells"] = summaries
    return CampaignResult(head, _columns(rows), failures, seconds, len(batches))


def _key(h: Any) -> Any:
    """A dict key for a handle (in-process handles are tuples; others hash)."""
    return id(h) if isinstance(h, tuple) else h


def _placeholder_scenario() -> Scenario:
    """A scenario for summarising a cell with no episodes (its fields are not read)."""
    from ._ddafs import Rectangle

    return Scenario(Rectangle(0.25, 0.15), (0.5, 0.5, 0.0), table=(0.0, 0.0, 1.0, 1.0))
