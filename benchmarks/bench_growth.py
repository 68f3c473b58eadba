"""Growth curves of the learner's costs as its data sets grow (issue 12): fit, policy update, journal replay, GMR.

Run:  make bench            (bench_core.py, then this script)
      .venv/bin/python benchmarks/bench_growth.py --quick     (smaller end sizes, fewer repetitions)

What is measured (one BLAS thread; each figure is the median of repeated runs, the largest sizes run fewer times):

1. ``DrGmmModel(n_basis=15, n_latent=27).fit`` on the synthetic reaching set of bench_core.py (6 DoF, 100 steps,
   7-D context, M_f = 27) for N = 40 ... 10 000 demos, and ``DrGmmModel(n_basis=10, rho=0.98).fit`` (the letters'
   settings) on 12-class 2-D letter-like sets (``make_shapes``, 200 steps). The peer is the path this replaced:
   the same fit with gudhi's Rips persistence as the H0 merges (``--peer-max`` bounds the sizes it runs at),
   interleaved with ours at the same sizes; K of both must agree.
2. ``DrGmmModel.update`` (REPS + iterative RWR-GMM) from N = 100 ... 100 000 rollouts on the reaching model
   (K = 2) and on a 12-class letter-like model (K = 12).
3. ``Learner`` start (the journal replay) after a run of N acknowledged rewards (N = 1 000 ... 100 000; batches
   of 10, so N / 10 update records), every reward checked present after the replay, and the peak Python memory
   of the replay (tracemalloc) in a fresh process.
4. ``DrGmmModel.condition_batch`` on B = 1 ... 100 000 contexts.

The growth exponent of a curve is its log-log slope between its end sizes. Targets are printed as PASS/FAIL
lines; the script always exits 0.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator

import numpy as np
from threadpoolctl import threadpool_limits

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_core import make_demo_set  # noqa: E402  (the reaching set of the core benchmark)

from drgmm_core import DrGmmModel  # noqa: E402
from drgmm_core.experiments.datasets import make_shapes  # noqa: E402
from drgmm_core.model import homology  # noqa: E402
from drgmm_core.threads import configure_blas  # noqa: E402

VERDICTS: list[tuple[str, bool, str]] = []
TABLE: list[tuple[str, str, str, str]] = []  # (curve, sizes -> times, exponent, command)
CMD = ".venv/bin/python benchmarks/bench_growth.py"


def verdict(name: str, ok: bool, detail: str) -> None:
    VERDICTS.append((name, ok, detail))
    print(f"{'PASS' if ok else 'FAIL'}: {name} -- {detail}")


def fmt_t(t: float) -> str:
    if t < 1e-3:
        return f"{t * 1e6:.0f} us"
    return f"{t * 1e3:.1f} ms" if t < 1.0 else f"{t:.2f} s"


def exponent(sizes: list[int], times: list[float]) -> float:
    """Log-log slope between the end sizes."""
    return math.log(times[-1] / times[0]) / math.log(sizes[-1] / sizes[0])


def timed(fn: Callable[[], object], repeat: int) -> tuple[float, object]:
    """Median wall time of ``repeat`` calls and the last result."""
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def reps_for(n: int, quick: bool) -> int:
    if quick:
        return 1 if n >= 1000 else 3
    return 1 if n > 5000 else (3 if n >= 1000 else 5)


# ---------------------------------------------------------------------------------------------- the gudhi peer
def gudhi_merges(z: np.ndarray, max_edge_length: float) -> np.ndarray:
    """H0 merges (i, j, length) by gudhi's Rips persistence: the path the minimum spanning tree replaced."""
    import gudhi

    rips = gudhi.RipsComplex(points=np.array(z, dtype=float), max_edge_length=float(max_edge_length))
    st = rips.create_simplex_tree(max_dimension=1)
    st.compute_persistence(min_persistence=-1.0, persistence_dim_max=False)
    edges = [(*d, st.filtration(d)) for b, d in st.persistence_pairs() if len(b) == 1 and len(d) == 2]
    return np.array(sorted(edges, key=lambda e: e[2]), dtype=float).reshape(-1, 3)


@contextmanager
def gudhi_path() -> Iterator[None]:
    """Within: the component count runs one gudhi Rips filtration per context weight (today's main before
    issue 12), everything else unchanged."""
    def scan(self, x, n_context, weights, m):
        out = []
        for w in weights:
            z = homology.scale_blocks(x, n_context, w)
            out.append(self._analyse(z, w, m, gudhi_merges(z, self.bound(z))))
        return out

    saved = homology.PersistentHomologyCounter._scan
    homology.PersistentHomologyCounter._scan = scan
    try:
        yield
    finally:
        homology.PersistentHomologyCounter._scan = saved


# ------------------------------------------------------------------------------------------------- 1. the fit
def letters_like(n: int, seed: int = 0):
    """About n 2-D letter-like demos: 12 classes (s = class index 1..12), 200 steps."""
    return make_shapes(n_classes=12, demos_per_class=max(2, n // 12), n_steps=200, seed=seed)


def bench_fit(quick: bool, peer_max: int) -> None:
    print("\n=== 1. fit as the demonstrations grow ===")
    curves = {
        "reaching": (lambda n: make_demo_set(np.random.default_rng(7), n_per_group=n // 2),
                     lambda: DrGmmModel(n_basis=15, n_latent=27),
                     [40, 200, 500, 1000, 2000, 5000] + ([] if quick else [10000])),
        "letters": (letters_like, lambda: DrGmmModel(n_basis=10, rho=0.98),
                    [48, 480, 1200, 4800] + ([] if quick else [9600])),
    }
    for name, (make, model, sizes) in curves.items():
        ours, theirs, ks = [], {}, {}
        print(f"-- {name}: N, ours (median), K, DR-EM iterations; the gudhi path where run")
        for n in sizes:
            demos = make(n)
            r = reps_for(n, quick)
            t, m = timed(lambda: model().fit(demos), r)
            ours.append(t)
            ks[n] = m.gmm_.n_components
            counter = homology.PersistentHomologyCounter(m.min_cluster_size, m.context_weight)
            t_ph, _ = timed(lambda: counter.fit(m.training_x_, m.n_context_), r)
            line = (f"   N = {demos.n_demos:6d}: {fmt_t(t):>9}  K = {ks[n]}, DR-EM {m.dr_.n_iter_} it., "
                    f"of which the component count {fmt_t(t_ph)}")
            if n <= peer_max:
                with gudhi_path():
                    tg, mg = timed(lambda: model().fit(demos), 1 if n >= 1000 else r)
                theirs[n] = (tg, mg.gmm_.n_components)
                line += f";  gudhi path {fmt_t(tg)} (x{tg / t:.1f}), K = {mg.gmm_.n_components}"
            print(line, flush=True)
        e = exponent(sizes, ours)
        TABLE.append((f"fit, {name} (N = {sizes[0]} ... {sizes[-1]})",
                      ", ".join(f"{n}: {fmt_t(t)}" for n, t in zip(sizes, ours)), f"{e:.2f}",
                      f"{CMD}{' --quick' if quick else ''}"))
        same_k = all(ks[n] == kg for n, (_, kg) in theirs.items())
        verdict(f"fit, {name}: the same K as the gudhi path at every size it ran", same_k,
                ", ".join(f"N={n}: {ks[n]} vs {kg}" for n, (_, kg) in theirs.items()))
        if name == "reaching":
            t5 = ours[sizes.index(5000)]
            verdict("fit of 5000 demos x 100 steps x 6 DoF (M_f = 27) < 4 s", t5 < 4.0,
                    fmt_t(t5) + (f"; gudhi path {fmt_t(theirs[5000][0])} (x{theirs[5000][0] / t5:.1f})"
                                 if 5000 in theirs else ""))
            i, j = sizes.index(500), sizes.index(5000)
            e2 = exponent(sizes[i:j + 1], ours[i:j + 1])
            verdict("growth exponent of the whole fit, 500 -> 5000 demos <= 1.2", e2 <= 1.2,
                    f"{e2:.2f} ({fmt_t(ours[i])} -> {fmt_t(ours[j])})")
        else:
            t5 = ours[sizes.index(4800)]
            verdict("fit of ~5000 2-D letter-like demos (4800, 200 steps) < 2 s", t5 < 2.0,
                    fmt_t(t5) + (f"; gudhi path {fmt_t(theirs[4800][0])} (x{theirs[4800][0] / t5:.1f})"
                                 if 4800 in theirs else ""))


# ---------------------------------------------------------------------------------------------- 2. the update
def rollouts_of(model: DrGmmModel, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """n rollouts near the model's training points (contexts, latents) and a reward that prefers small latents."""
    rng = np.random.default_rng(seed)
    x = model.training_x_[rng.integers(0, len(model.training_x_), n)]
    x = x + 0.05 * x.std(axis=0) * rng.normal(size=x.shape)
    s, v = x[:, :model.n_context_], x[:, model.n_context_:]
    return s, v, -np.sum((v - v.mean(axis=0)) ** 2, axis=1)


def bench_update(quick: bool) -> None:
    print("\n=== 2. policy update (REPS + iterative RWR-GMM) as the rollouts grow ===")
    models = {
        "reaching K=2": DrGmmModel(n_basis=15, n_latent=27).fit(make_demo_set(np.random.default_rng(7))),
        "letters-like K=12": DrGmmModel(n_basis=10, rho=0.98).fit(letters_like(120)),
    }
    sizes = [100, 1000, 10000, 100000]
    for name, m in models.items():
        times = []
        for n in sizes:
            s, v, r = rollouts_of(m, n, seed=n)
            t, new = timed(lambda: m.update(s, v, r), 1 if n >= 100000 else (3 if quick else 5))
            times.append(t)
            print(f"   {name}, N = {n:6d}: {fmt_t(t):>9}  ({new.last_update_['n_iter']} RWR iterations)", flush=True)
        TABLE.append((f"update, {name} (N = 100 ... 100 000)",
                      ", ".join(f"{n}: {fmt_t(t)}" for n, t in zip(sizes, times)), f"{exponent(sizes, times):.2f}",
                      f"{CMD}{' --quick' if quick else ''}"))
        verdict(f"update from 10 000 rollouts ({name}) < 0.5 s", times[2] < 0.5, fmt_t(times[2]))


# --------------------------------------------------------------------------------------------- 3. the journal
def write_run(out_dir: Path, model_path: Path, n_rewards: int, batch_size: int = 10, seed: int = 0) -> list[str]:
    """The journal a learner leaves after a run of ``n_rewards`` acknowledged rewards, written directly (the
    records the Learner appends, in its order and format, without an fsync per record): every rollout then its
    reward, an update record after every ``batch_size`` of them (the model files of the updates are not written,
    except the last version's, which the replay loads), and a last incomplete batch pending. Returns every
    rollout id.

    Parameters
    ----------
    out_dir : Path
        The learner's ``out_dir`` (created).
    model_path : Path
        The start model; its copy with version = the number of updates becomes the current model.
    n_rewards : int
    batch_size : int
    seed : int
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    m = DrGmmModel.load(model_path)
    rng = np.random.default_rng(seed)
    s, v, r = rollouts_of(m, n_rewards, seed)
    n_updates = n_rewards // batch_size - (1 if n_rewards % batch_size == 0 else 0)  # leave a batch pending
    last = (out_dir / f"model_v{n_updates}.npz").resolve()
    ids, batch = [], []
    comp = rng.integers(0, m.gmm_.n_components, n_rewards)
    with open(out_dir / "journal.jsonl", "w", encoding="utf-8") as fh:
        version = 0
        for j in range(n_rewards):
            rid = f"run-{j}"
            ids.append(rid)
            rec = {"type": "rollout", "id": rid, "context": s[j].tolist(), "latent": v[j].tolist(),
                   "component": int(comp[j]), "model_version": version}
            fh.write(json.dumps(rec, allow_nan=False, separators=(",", ":")) + "\n")
            fh.write(json.dumps({"type": "reward", "rollout_id": rid, "reward": float(r[j])},
                                separators=(",", ":")) + "\n")
            batch.append(rid)
            if len(batch) == batch_size and version < n_updates:
                version += 1
                path = last if version == n_updates else (out_dir / f"model_v{version}.npz").resolve()
                fh.write(json.dumps({"type": "update", "version": version, "path": str(path), "consumed": batch},
                                    separators=(",", ":")) + "\n")
                batch = []
    m.version_ = n_updates
    m.save(last)
    return ids


REPLAY_CHILD = """
import sys, time, tracemalloc
from drgmm_core.robot.learner import Learner
model, out, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
tracemalloc.start()
t0 = time.perf_counter()
lr = Learner(model, out, batch_size=10)
dt = time.perf_counter() - t0
peak = tracemalloc.get_traced_memory()[1]
tracemalloc.stop()
t1 = time.perf_counter()
lr.close()
lr = Learner(model, out, batch_size=10)
dt_plain = time.perf_counter() - t1
ids = {f"run-{j}" for j in range(n)}
known = lr.consumed | (set(lr.rollouts) & set(lr.rewards))
c = lr.counts()
print(dt_plain, dt, peak, int(ids <= known), c["rewards"], c["consumed"], c["pending"], lr.version)
"""


def bench_replay(quick: bool) -> None:
    print("\n=== 3. learner start: journal replay after a run of N acknowledged rewards (batches of 10) ===")
    sizes = [1000, 10000, 100000] if not quick else [1000, 10000, 30000]
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        start = Path(tmp) / "start.npz"
        DrGmmModel(n_basis=15, n_latent=27).fit(make_demo_set(np.random.default_rng(7))).save(start)
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
        for n in sizes:
            out = Path(tmp) / f"run{n}"
            write_run(out, start, n)
            size_mb = (out / "journal.jsonl").stat().st_size / 1e6
            res = subprocess.run([sys.executable, "-c", REPLAY_CHILD, str(start), str(out), str(n)], env=env,
                                 capture_output=True, text=True, check=True)
            dt, dt_traced, peak, all_there, n_rew, n_cons, pending, version = res.stdout.split()
            dt, peak = float(dt), int(peak)
            times.append(dt)
            print(f"   N = {n:6d} ({size_mb:.1f} MB journal): replay {fmt_t(dt)} (under tracemalloc "
                  f"{fmt_t(float(dt_traced))}), peak traced memory {peak / 1e6:.1f} MB, rewards {n_rew}, consumed "
                  f"{n_cons}, pending {pending}, model v{version}; every reward kept: {all_there == '1'}",
                  flush=True)
            if n == sizes[-1]:
                verdict(f"journal replay after {n} acknowledged rewards: none lost", all_there == "1" and
                        int(n_rew) == n, f"{n_rew} rewards, {n_cons} consumed + {pending} pending")
                if n == 100000:
                    verdict("journal replay after 100 000 acknowledged rewards < 5 s", dt < 5.0, fmt_t(dt))
                verdict("replay memory: peak per acknowledged reward below 300 B (ids of consumed rollouts only; "
                        "the data of the pending ones)", peak / n < 300, f"{peak / n:.0f} B per reward")
    TABLE.append((f"journal replay (N = {sizes[0]} ... {sizes[-1]} rewards)",
                  ", ".join(f"{n}: {fmt_t(t)}" for n, t in zip(sizes, times)), f"{exponent(sizes, times):.2f}",
                  f"{CMD}{' --quick' if quick else ''}"))


# --------------------------------------------------------------------------------------------------- 4. GMR
def bench_gmr(quick: bool) -> None:
    print("\n=== 4. GMR batch (condition_batch) as the contexts grow ===")
    m = DrGmmModel(n_basis=10, rho=0.98).fit(letters_like(120))
    sizes = [1, 10, 100, 1000, 10000, 100000]
    rng = np.random.default_rng(3)
    times = []
    for b in sizes:
        s = rng.uniform(0.5, 12.5, (b, 1))
        t, _ = timed(lambda: m.condition_batch(s), 3 if b >= 100000 else (5 if quick else 21))
        times.append(t)
        print(f"   B = {b:6d}: {fmt_t(t):>9}  ({t / b * 1e6:.2f} us per context)", flush=True)
    TABLE.append(("GMR batch, K=12 (B = 1 ... 100 000 contexts)",
                  ", ".join(f"{n}: {fmt_t(t)}" for n, t in zip(sizes, times)), f"{exponent(sizes, times):.2f}",
                  f"{CMD}{' --quick' if quick else ''}"))
    print(f"   exponent 1 000 -> 100 000 contexts: {exponent(sizes[3:], times[3:]):.2f} (no target: the issue asks "
          "for the curve)")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller end sizes, fewer repetitions")
    ap.add_argument("--peer-max", type=int, default=None,
                    help="largest N at which the gudhi path runs too (default: 5000, --quick 1200)")
    ap.add_argument("--only", choices=["fit", "update", "replay", "gmr"], action="append",
                    help="run only these parts (repeatable)")
    args = ap.parse_args(argv)
    configure_blas(1)
    peer_max = args.peer_max if args.peer_max is not None else (1200 if args.quick else 5000)
    parts = args.only or ["fit", "update", "replay", "gmr"]
    print(f"bench_growth: {'quick' if args.quick else 'full'} mode, {os.cpu_count()} CPUs, one BLAS thread, "
          f"gudhi peer up to N = {peer_max}")
    t0 = time.perf_counter()
    with threadpool_limits(limits=1, user_api="blas"):
        if "fit" in parts:
            bench_fit(args.quick, peer_max)
        if "update" in parts:
            bench_update(args.quick)
        if "replay" in parts:
            bench_replay(args.quick)
        if "gmr" in parts:
            bench_gmr(args.quick)
    print("\n=== Growth table (median wall times; exponent = log-log slope between the end sizes) ===")
    for curve, values, e, cmd in TABLE:
        print(f"{curve}\n    {values}\n    exponent {e}   ({cmd})")
    print()
    for name, ok, detail in VERDICTS:
        print(f"{'PASS' if ok else 'FAIL'}: {name} ({detail})")
    n_fail = sum(not ok for _, ok, _ in VERDICTS)
    print(f"{len(VERDICTS) - n_fail}/{len(VERDICTS)} growth targets met ({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
