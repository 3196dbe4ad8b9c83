"""The pf-update benches' work called from Python, against the Rust bench (criterion).

    python benches/python_vs_rust.py [--particles N] [--reps R] [--copy clone|pickle]
                                     [--criterion DIR] [--json OUT]

Builds the scene of ``benches/benches/pf_update.rs``: N particles (default 16 000) spread
uniformly over the disc of radius rho + r around (0.5, 0.5) with uniform yaw (every one
within reach), the raster-like no-contact sweep from (0, 0.45) to (1, 0.45), and the 10 cm
approach sweep ending in a contact on the +x face of the object at (0.5, 0.5). Each
repetition updates a fresh copy made right before it by ``ParticleBelief.copy()`` (the Rust
clone, outside the timed region), as criterion's ``iter_batched_ref`` does; the script
prints the median of R repetitions (default 200)
of ``ParticleBelief.update`` per case, and, when criterion's results are found under
``--criterion`` (default ``target/criterion``, written by
``cargo bench -p ddafs-benches --bench pf_update``), the Rust median of the same bench and
the ratio. The particles are drawn by numpy, not by the Rust fixture's ChaCha stream: the
same distribution and reach, not the same numbers. Not a test: nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import pickle
import platform
import time

import numpy as np

import ddafs

TIP = 0.0125


def scene(n: int, seed: int = 1):
    rect = ddafs.Rectangle(0.25, 0.15)
    rho = float(np.hypot(0.125, 0.075))
    rng = np.random.default_rng(seed)
    r = (rho + TIP) * np.sqrt(rng.random(n))
    a = rng.random(n) * 2.0 * np.pi
    poses = np.column_stack([0.5 + r * np.cos(a), 0.5 + r * np.sin(a), rng.random(n) * 2.0 * np.pi])
    belief = ddafs.ParticleBelief(rect, poses, TIP)
    free = ddafs.Sweep((0.0, 0.45), (1.0, 0.45), TIP)
    face = 0.5 + 0.125
    end = (face + TIP, 0.5)
    approach = ddafs.Sweep((end[0] + 0.1, 0.5), end, TIP)
    contact = ddafs.Contact((face, 0.5), (1.0, 0.0))
    return belief, free, approach, contact


def median_update(belief, sweep, contact, reps: int, how: str = "clone") -> float:
    # ``--copy pickle`` makes each copy by a pickle round trip instead: its decoder writes
    # the copy element by element, and the update on it runs 0.3-0.8 ms slower than on the
    # clone (a memcpy) that criterion updates (docs/speed.md).
    blob = pickle.dumps(belief) if how == "pickle" else None
    times = []
    for _ in range(reps):
        b = belief.copy() if blob is None else pickle.loads(blob)
        t0 = time.perf_counter()
        b.update(sweep, contact)
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def criterion_median(root: pathlib.Path, case: str, n: int):
    p = root / "pf-update" / case / str(n) / "new" / "estimates.json"
    if not p.exists():
        return None
    return json.loads(p.read_text())["median"]["point_estimate"] * 1e-9


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--particles", type=int, default=16000)
    ap.add_argument("--reps", type=int, default=200)
    ap.add_argument("--copy", choices=["clone", "pickle"], default="clone")
    ap.add_argument("--criterion", default="target/criterion")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    belief, free, approach, contact = scene(a.particles)
    # Warm-up: the thread pool and the pages of the library.
    median_update(belief, free, None, 5)
    rows = []
    for case, sweep, c in [("no-contact", free, None), ("contact", approach, contact)]:
        py = median_update(belief, sweep, c, a.reps, a.copy)
        rust = criterion_median(pathlib.Path(a.criterion), case, a.particles)
        rows.append({"case": case, "particles": a.particles, "python_s": py, "rust_s": rust})
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"pf-update from Python, {a.particles} particles, copies by {a.copy}, median of {a.reps} ({platform.processor() or platform.machine()}, load {load:.1f})")
    print("| case | Python | Rust (criterion) | Python / Rust |")
    print("|---|---|---|---|")
    for r in rows:
        rust = "—" if r["rust_s"] is None else f"{r['rust_s'] * 1e3:.3f} ms"
        ratio = "—" if r["rust_s"] is None else f"{r['python_s'] / r['rust_s']:.2f}"
        print(f"| {r['case']} | {r['python_s'] * 1e3:.3f} ms | {rust} | {ratio} |")
    if a.json:
        pathlib.Path(a.json).write_text(json.dumps({"load": load, "rows": rows}, indent=2))


if __name__ == "__main__":
    main()
