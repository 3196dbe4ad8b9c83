"""The decoupling study from Python: ``ddafs campaign --preset decoupling``.

:func:`decoupling` runs the paper's central comparison on the human experiment's scenes:
the D-DAFS chain (the table's edges and top, then S1, S2 and S3) against one 6-DOF particle
stage over the whole uncertainty from the first sweep, with the chain's particle budget,
with ten times it, and with annealed updates. Every row runs the same scenes with the same episode seeds, so the rows
differ only in the task. A study may pass its own rows: ``(name, TaskSpec)`` pairs of 6-DOF
tasks (a mesh subtask last), or names of the preset's rows (:func:`decoupling_rows`).

The result is the CLI's ``--json`` document as a dict: ``preset``, ``episodes``, ``seed``
and ``rows``, each row a dict with ``row``, ``task``, ``particles`` (the largest particle
count of its subtasks), ``subtasks``, ``wall_s``, ``peak_heap_bytes`` (the most heap bytes
the row held live at once above what the process held when it began, counted by the
extension's heap meter) and ``summary`` (``episodes``, ``successes`` within 5 mm and 5°,
``converged``, ``converged_wrong``, errors, ``mean_sweeps``, ``mean_path_m``,
``mean_compute_s``, ``mean_compute_per_sweep_s`` and every episode's ``records``).
``wall_s``, ``peak_heap_bytes`` and the compute times measure the machine; the rest is
reproducible from the seed, bit for bit, whatever ``threads`` is.
"""

from __future__ import annotations

import json
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple, Union

from . import _ddafs
from ._ddafs import TaskSpec

__all__ = ["decoupling", "decoupling_rows", "MACHINE_FIELDS"]

#: Row fields that measure the machine (they differ run to run).
MACHINE_FIELDS = ("wall_s", "peak_heap_bytes")

Row = Union[str, Tuple[str, TaskSpec]]


def decoupling_rows() -> List[Tuple[str, TaskSpec]]:
    """The preset's rows, in order: ``("chain", ...)``, ``("single-6dof", ...)``,
    ``("single-6dof-10x", ...)`` and ``("single-6dof-annealed", ...)`` with their built-in
    tasks."""
    return list(_ddafs._decoupling_rows())


def _resolve(rows: Optional[Sequence[Row]]) -> List[Tuple[str, TaskSpec]]:
    preset = decoupling_rows()
    if rows is None:
        return preset
    by_name = dict(preset)
    out: List[Tuple[str, TaskSpec]] = []
    for i, r in enumerate(rows):
        if isinstance(r, str):
            if r not in by_name:
                raise _ddafs.DdafsError(
                    f"rows[{i}]: {r!r} is not a row of the decoupling preset; its rows: "
                    f"{[n for n, _ in preset]}"
                )
            out.append((r, by_name[r]))
        elif (
            isinstance(r, tuple)
            and len(r) == 2
            and isinstance(r[0], str)
            and isinstance(r[1], TaskSpec)
        ):
            out.append((r[0], r[1]))
        else:
            raise _ddafs.DdafsError(
                f"rows[{i}]: expected a row name or a (name, TaskSpec) pair, got {r!r}"
            )
    names = [n for n, _ in out]
    if len(set(names)) != len(names):
        raise _ddafs.DdafsError(f"rows: the names must differ, got {names}")
    return out


def decoupling(
    rows: Optional[Sequence[Row]] = None,
    *,
    episodes: int = 100,
    seed: int = 1,
    sensor: Optional[str] = None,
    arm: Iterable[str] = (),
    faults: Iterable[str] = (),
    threads: Optional[int] = None,
) -> Dict[str, Any]:
    """Runs the decoupling study (``ddafs campaign --preset decoupling``): ``rows`` (the
    preset's three if None) on ``episodes`` scenes of the human experiment drawn from
    ``seed``, with ``sensor`` (``"arm"`` by default, ``"ideal"`` or ``"ideal-exact"``), the
    arm's ``arm`` settings and ``faults``, each row's episodes on ``threads`` Rust threads
    (None: one per core). Returns the summary (see the module's documentation); invalid
    arguments raise :class:`DdafsError` naming them."""
    resolved = _resolve(rows)
    text = _ddafs._run_decoupling(
        resolved,
        episodes=episodes,
        seed=seed,
        sensor=sensor,
        arm=list(arm),
        faults=list(faults),
        threads=threads,
    )
    result: Dict[str, Any] = json.loads(text)
    return result
