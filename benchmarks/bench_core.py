"""Benchmark of the drgmm_core numerical core against peers measured in the same run.

Run:  make bench            (= .venv/bin/python benchmarks/bench_core.py)
      .venv/bin/python benchmarks/bench_core.py --quick     (fewer repetitions)

What is compared (every figure is the median of repeated runs, after warm-up; A and B of a ratio are measured
in interleaved rounds so that machine noise hits both alike, and the ratio is the median of the per-round
ratios):

1. GMR conditioning of a K=12 GMM in 34-D on its first 7 dims: ``drgmm_core.GMM.condition`` (cached per index
   set, and the first, uncached call) vs ``gmr.GMM.condition``; and ``GMRPolicy.condition`` on 1000 contexts.
2. One DR-EM iteration (``DRProMP._e_step`` + ``_m_step`` on precomputed statistics, as ``fit`` drives them) vs
   the naive E-step of the paper's Appendix that builds and inverts Gamma ((N_t d) x (N_t d)) for every demo.
   Also our iteration with 1 vs 2 BLAS threads.
3. ``DrGmmModel(n_basis=15, n_latent=27).fit`` of a 40-demo, 7-D-context set (and with M_f chosen by rho).

Targets are printed as PASS/FAIL lines; the script always exits 0.
"""

from __future__ import annotations

import os

import argparse  # noqa: E402
import platform  # noqa: E402
import statistics  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from typing import Callable  # noqa: E402

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

import drgmm_core  # noqa: E402
from drgmm_core import DemoSet, DrGmmModel, GMM  # noqa: E402
from drgmm_core.model.promp import BasisSettings, phase, segment_statistics  # noqa: E402
from drgmm_core.model.reduction import DRProMP, _Groups  # noqa: E402
from drgmm_core.model.regression import GMRPolicy  # noqa: E402
from drgmm_core.threads import blas_report, configure_blas  # noqa: E402

try:
    import gmr  # the peer of target 1
except ImportError:  # pragma: no cover - gmr is in the venv
    gmr = None

ROWS: list[tuple[str, str, str]] = []  # (quantity, value, note) for the final table
VERDICTS: list[tuple[str, bool, str]] = []


# ----------------------------------------------------------------------------------------------- timing helpers
def _per_call(fn: Callable[[], object], number: int) -> float:
    t0 = time.perf_counter()
    for _ in range(number):
        fn()
    return (time.perf_counter() - t0) / number


def _autonumber(fn: Callable[[], object], budget: float = 0.005) -> int:
    """Calls per timed sample so that one sample lasts about ``budget`` seconds (at least 1)."""
    t = min(_per_call(fn, 1) for _ in range(3))
    return max(1, min(100_000, int(budget / max(t, 1e-9))))


def median_time(fn: Callable[[], object], repeat: int, number: int | None = None, warmup: int = 3) -> float:
    """Median over ``repeat`` samples of the mean time of ``number`` calls (seconds per call)."""
    for _ in range(warmup):
        fn()
    number = _autonumber(fn) if number is None else number
    return statistics.median(_per_call(fn, number) for _ in range(repeat))


def median_pair(fa: Callable[[], object], fb: Callable[[], object], repeat: int, warmup: int = 3,
                na: int | None = None, nb: int | None = None, rewarm_a: bool = False,
                samples: dict[str, list[float]] | None = None) -> tuple[float, float, float]:
    """A and B measured in interleaved rounds (A, B, A, B, ...): median of A, median of B, and the median
    over the rounds of the per-round ratio B/A (a burst of load from other processes slows the A and B of
    one round alike, so the paired ratio is steadier than the ratio of the medians).

    rewarm_a: three untimed calls of A before each of its samples, so that a heavy B evicting the caches does
    not count against A. samples: if given, receives the raw per-call times under "a" and "b".
    """
    for _ in range(warmup):
        fa()
        fb()
    na = _autonumber(fa) if na is None else na
    nb = _autonumber(fb) if nb is None else nb
    ta, tb = [], []
    for _ in range(repeat):
        if rewarm_a:
            for _ in range(3):
                fa()
        ta.append(_per_call(fa, na))
        tb.append(_per_call(fb, nb))
    if samples is not None:
        samples["a"], samples["b"] = ta, tb
    return statistics.median(ta), statistics.median(tb), statistics.median(b / a for a, b in zip(ta, tb))


def fmt_t(t: float) -> str:
    if t < 1e-3:
        return f"{t * 1e6:.1f} us"
    if t < 1.0:
        return f"{t * 1e3:.3f} ms"
    return f"{t:.3f} s"


def verdict(name: str, ok: bool, detail: str) -> None:
    VERDICTS.append((name, ok, detail))
    print(f"{'PASS' if ok else 'FAIL'}: {name} -- {detail}")


def row(quantity: str, value: str, note: str = "") -> None:
    ROWS.append((quantity, value, note))


# ------------------------------------------------------------------------------------------------- test data
def random_gmm_params(rng: np.random.Generator, k: int = 12, dim: int = 34) -> tuple[np.ndarray, ...]:
    weights = rng.random(k) + 0.2
    weights /= weights.sum()
    means = rng.normal(0.0, 1.0, (k, dim))
    A = rng.normal(0.0, 1.0, (k, dim, dim))
    covs = A @ np.swapaxes(A, 1, 2) / dim + 0.1 * np.eye(dim)
    return weights, means, covs


def make_demo_set(rng: np.random.Generator, n_per_group: int = 20, n_steps: int = 100, n_dofs: int = 6
                  ) -> DemoSet:
    """Two groups of smooth 6-DoF reaching motions; context = 6 random goal coordinates + the choice (1 or 2).

    Group 1 goes straight to the goal (minimum-jerk profile); group 2 makes a detour (a bump of its own shape).
    Every demo has a random amplitude jitter and smooth (spline-like) noise.
    """
    z = np.linspace(0.0, 1.0, n_steps)
    minjerk = 10 * z ** 3 - 15 * z ** 4 + 6 * z ** 5
    bump_shape = {1: np.sin(np.pi * z), 2: np.sin(2 * np.pi * z) + 0.5 * np.sin(np.pi * z)}
    bump_amp = {1: rng.normal(0.0, 0.1, n_dofs), 2: rng.normal(0.0, 1.0, n_dofs)}
    trajs, ctx, labels = [], [], []
    for g in (1, 2):
        for _ in range(n_per_group):
            goal = rng.uniform(-1.0, 1.0, n_dofs)
            amp = bump_amp[g] * (1.0 + 0.1 * rng.normal(size=n_dofs))
            knots = rng.normal(0.0, 0.02, (8, n_dofs))
            noise = np.stack([np.interp(z, np.linspace(0, 1, 8), knots[:, a]) for a in range(n_dofs)], axis=1)
            y = minjerk[:, None] * goal[None] + bump_shape[g][:, None] * amp[None] + noise
            trajs.append(y)
            ctx.append(np.concatenate([goal, [g]]))
            labels.append(g - 1)
    return DemoSet(trajs, np.array(ctx), [f"q{a}" for a in range(n_dofs)],
                   [f"goal{a}" for a in range(n_dofs)] + ["choice"], np.array(labels))


# ------------------------------------------------------------------------------------ 1. GMR conditioning
def bench_gmr(rng: np.random.Generator, rep: int) -> None:
    print("\n=== 1. GMR conditioning: K=12 GMM in 34-D, context = dims 0..6 ===")
    weights, means, covs = random_gmm_params(rng)
    idx = np.arange(7)
    s = means[3, :7] + 0.3 * rng.normal(size=7)
    ours = GMM(weights, means, covs)
    theirs = gmr.GMM(n_components=12, priors=weights, means=means, covariances=covs)

    a = ours.condition(idx, s)
    b = theirs.condition(idx, s)
    err = max(np.max(np.abs(a.weights - b.priors)), np.max(np.abs(a.means - b.means)),
              np.max(np.abs(a.covariances - b.covariances)))
    print(f"agreement with gmr (weights, means, covariances): max abs difference {err:.2e}")

    t_ours, t_gmr, ratio = median_pair(lambda: ours.condition(idx, s), lambda: theirs.condition(idx, s),
                                       3 * rep)

    # first (uncached) call: a fresh model per call, built outside the timed region
    n_fresh = 20 * rep
    fresh = [GMM(weights, means, covs) for _ in range(n_fresh + 5)]
    for g in fresh[:5]:  # warm-up
        g.condition(idx, s)
    first = []
    for g in fresh[5:]:
        t0 = time.perf_counter()
        g.condition(idx, s)
        first.append(time.perf_counter() - t0)
    t_first = statistics.median(first)

    # batched policy conditioning, 1000 contexts
    policy = GMRPolicy(ours, 7)
    S = means[rng.integers(0, 12, 1000), :7] + 0.5 * rng.normal(size=(1000, 7))
    t_batch = median_time(lambda: policy.condition(S), rep)
    t_gmr_batch = t_gmr * 1000  # gmr has no batched conditioning: 1000 calls

    print(f"ours, cached (same index set, per call): {fmt_t(t_ours)}")
    print(f"ours, first call (builds the conditioner): {fmt_t(t_first)}  ({t_gmr / t_first:.1f}x faster than gmr)")
    print(f"gmr.GMM.condition (per call):            {fmt_t(t_gmr)}")
    print(f"ratio gmr / ours (cached):               {ratio:.1f}x  (median of the per-round ratios)")
    print(f"GMRPolicy.condition, 1000 contexts:      {fmt_t(t_batch)}  "
          f"(= {fmt_t(t_batch / 1000)} per context; 1000 gmr calls ~ {fmt_t(t_gmr_batch)})")
    row("GMM.condition, cached, per call", fmt_t(t_ours), "K=12, 34-D, 7 context dims")
    row("GMM.condition, first (uncached) call", fmt_t(t_first), f"{t_gmr / t_first:.1f}x vs gmr")
    row("gmr.GMM.condition, per call", fmt_t(t_gmr), "peer")
    row("ratio gmr / ours (cached)", f"{ratio:.1f}x", "target >= 50x")
    row("GMRPolicy.condition, 1000 contexts", fmt_t(t_batch), "target <= 2 ms")
    verdict("GMR conditioning >= 50x faster than gmr per call (cached)", ratio >= 50, f"{ratio:.1f}x")
    verdict("GMRPolicy.condition of 1000 contexts <= 2 ms", t_batch <= 2e-3, fmt_t(t_batch))


# ---------------------------------------------------------------------------------------- 2. DR-EM iteration
def naive_e_step(dr: DRProMP, trajectories: list[np.ndarray], H_by_len: dict[int, np.ndarray]
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The paper's E-step (Appendix, after eq. 35) literally: per demo, Gamma = I (x) Sigma_y + H Om S Om^T H^T,
    its inverse by np.linalg.inv, then mu_j and Sigma_j. Returns (N_d, M_f) and (N_d, M_f, M_f)."""
    om, mu_nu, S_nu, S_y = dr.omega_, dr.mu_nu_, dr.sigma_nu_, dr.sigma_y_
    mus, covs = [], []
    for Y in trajectories:
        n_t = len(Y)
        HO = H_by_len[n_t] @ om  # (N_t d, M_f)
        gamma = np.kron(np.eye(n_t), S_y) + HO @ S_nu @ HO.T  # (N_t d, N_t d)
        gamma_inv = np.linalg.inv(gamma)
        SOH = S_nu @ HO.T  # Sigma_nu Omega^T H^T
        K = SOH @ gamma_inv
        mus.append(mu_nu + K @ (Y.reshape(-1) - HO @ mu_nu))
        covs.append(S_nu - K @ SOH.T)
    return np.array(mus), np.array(covs)


def design_matrix(basis: BasisSettings, n_steps: int, d: int) -> np.ndarray:
    """H = stacked Psi_t^T, rows ordered (t, DoF), columns DoF-major (DoF, basis): (N_t d, d N_f)."""
    Phi = basis(phase(n_steps))
    H = np.zeros((n_steps, d, d, basis.n_basis))
    for a in range(d):
        H[:, a, a, :] = Phi
    return H.reshape(n_steps * d, d * basis.n_basis)


def bench_em(demos: DemoSet, rep: int) -> None:
    print("\n=== 2. DR-EM iteration: 40 demos x 100 steps x 6 DoF, N_f = 15, M_f = 27 ===")
    basis = BasisSettings(15)
    stats = segment_statistics(basis, demos.trajectories)
    groups = _Groups(stats)
    d_j = np.ones(demos.n_demos)
    dr = DRProMP(basis, n_latent=27, max_iter=3)
    dr.fit(demos.trajectories, stats=stats)  # PCA + a few EM iterations: a typical mid-fit state

    # correctness first: same posteriors as the paper's formulas
    H_by_len = {int(n): design_matrix(basis, int(n), demos.n_dofs) for n in np.unique(stats["n_steps"])}
    post = dr._e_step(stats, groups)
    mu_naive, cov_naive = naive_e_step(dr, demos.trajectories, H_by_len)
    ours_covs = np.stack([post["covs"][g] for g, idx in enumerate(groups.index) for _ in idx])
    order = np.concatenate(groups.index)
    cov_naive = cov_naive[order]
    d_mu = np.max(np.abs(post["mu"] - mu_naive))
    d_cov = np.max(np.abs(ours_covs - cov_naive))
    print(f"naive vs ours: max abs difference mu_j {d_mu:.2e} (|mu_j| max {np.max(np.abs(mu_naive)):.2e}), "
          f"Sigma_j {d_cov:.2e} (|Sigma_j| max {np.max(np.abs(cov_naive)):.2e})")
    verdict("naive Gamma E-step equals ours", bool(d_mu < 1e-6 * max(1.0, np.max(np.abs(mu_naive)))
                                                   and d_cov < 1e-6 * max(1.0, np.max(np.abs(cov_naive)))),
            f"mu {d_mu:.1e}, Sigma {d_cov:.1e}")

    def ours_iter() -> None:
        p = dr._e_step(stats, groups)
        dr._m_step(stats, groups, p, d_j)

    def naive() -> None:
        naive_e_step(dr, demos.trajectories, H_by_len)

    naive_rep = max(3, rep // 4)
    # ours is re-warmed after every naive call (which flushes the caches: 40 inversions of 600x600)
    t_ours, t_naive, ratio = median_pair(ours_iter, naive, naive_rep, warmup=1, nb=1, rewarm_a=True)
    t_e = median_time(lambda: dr._e_step(stats, groups), rep)

    # 1 vs 2 BLAS threads, same run, interleaved rounds; the limit is switched outside the timed loop
    number = _autonumber(ours_iter)
    times: dict[int, list[float]] = {1: [], 2: []}
    threads_seen: dict[int, list[int]] = {}
    for _ in range(2 * rep):
        for n in (1, 2):
            with threadpool_limits(limits=n, user_api="blas"):
                if n not in threads_seen:  # threadpool_info is slow: look once
                    threads_seen[n] = sorted({p["num_threads"] for p in blas_report()})
                ours_iter()  # warm the thread pool
                times[n].append(_per_call(ours_iter, number))
    t1, t2 = statistics.median(times[1]), statistics.median(times[2])
    r21 = statistics.median(b / a for a, b in zip(times[1], times[2]))  # paired per round
    print(f"ours, one EM iteration (E + M):      {fmt_t(t_ours)}   (E-step alone {fmt_t(t_e)})")
    print(f"naive Gamma E-step (40 demos):       {fmt_t(t_naive)}  ({fmt_t(t_naive / demos.n_demos)} per demo, "
          f"Gamma {H_by_len[100].shape[0]}x{H_by_len[100].shape[0]})")
    print(f"ratio naive E-step / our iteration:  {ratio:.0f}x")
    print(f"our iteration, 1 BLAS thread:        {fmt_t(t1)}")
    print(f"our iteration, 2 BLAS threads:       {fmt_t(t2)}   (threadpoolctl: num_threads "
          f"{threads_seen[1]} inside threadpool_limits(1), {threads_seen[2]} inside threadpool_limits(2))")
    print(f"ratio 2 threads / 1 thread:          {r21:.2f}  (> 1 means two threads are slower)")
    row("DR-EM iteration (E + M), 1 thread", fmt_t(t_ours), "40 x 100 x 6, N_f=15, M_f=27")
    row("DR-EM E-step alone", fmt_t(t_e), "")
    row("naive Gamma E-step", fmt_t(t_naive), "peer, 40 inversions of 600x600")
    row("ratio naive / ours", f"{ratio:.0f}x", "target >= 400x")
    row("DR-EM iteration, 1 BLAS thread", fmt_t(t1), "interleaved with the next line")
    row("DR-EM iteration, 2 BLAS threads", fmt_t(t2), f"ratio 2/1 = {r21:.2f}")
    verdict("DR-EM iteration >= 400x faster than the naive Gamma E-step", ratio >= 400, f"{ratio:.0f}x")


# ------------------------------------------------------------------------------------------- 3. whole fit
def bench_fit(demos: DemoSet, rep: int) -> None:
    print("\n=== 3. DrGmmModel.fit: 40 demos x 100 steps x 6 DoF, 7-D context, N_f = 15 ===")
    fit_rep = max(3, rep // 2)
    info = {}

    def fit_fixed() -> None:
        info["fixed"] = DrGmmModel(n_basis=15, n_latent=27).fit(demos)

    def fit_rho() -> None:
        info["rho"] = DrGmmModel(n_basis=15).fit(demos)

    raw: dict[str, list[float]] = {}
    t_fixed, t_rho, _ = median_pair(fit_fixed, fit_rho, fit_rep, warmup=1, na=1, nb=1, samples=raw)
    mf, mr = info["fixed"], info["rho"]
    for name, m, t, key in (("n_latent=27", mf, t_fixed, "a"),
                            (f"rho={mr.rho} -> M_f={mr.n_latent_}", mr, t_rho, "b")):
        print(f"fit ({name}): median {fmt_t(t)} (min {fmt_t(min(raw[key]))}, max {fmt_t(max(raw[key]))}, "
              f"{len(raw[key])} runs); DR-EM iterations {m.dr_.n_iter_}, K = {m.gmm_.n_components} "
              f"({m.component_rule_}), GMM EM iterations {m.gmm_.n_iter_}, "
              f"explained variance {m.dr_.explained_variance_:.4f}")
    basis = BasisSettings(15)
    stats = segment_statistics(basis, demos.trajectories)
    t_dr, _, share = median_pair(lambda: DRProMP(basis, n_latent=27).fit(demos.trajectories, stats=stats),
                                 fit_fixed, fit_rep, warmup=1, na=1, nb=1)
    print(f"of which DR-ProMP fit (PCA + {mf.dr_.n_iter_} EM iterations, n_latent=27): {fmt_t(t_dr)} "
          f"({100 / share:.0f} % of the whole fit; interleaved with it, median of the per-round shares)")
    row("DrGmmModel.fit, n_latent=27", fmt_t(t_fixed), f"K={mf.gmm_.n_components}, {mf.dr_.n_iter_} DR-EM iter.; "
        "target < 0.2 s")
    row(f"DrGmmModel.fit, rho={mr.rho}", fmt_t(t_rho), f"M_f={mr.n_latent_}, K={mr.gmm_.n_components}, "
        f"{mr.dr_.n_iter_} DR-EM iter.")
    verdict("DrGmmModel(n_basis=15, n_latent=27).fit < 0.2 s", t_fixed < 0.2, fmt_t(t_fixed))


# ------------------------------------------------------------------------------------------------------ main
def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer repetitions (noisier)")
    args = ap.parse_args(argv)
    rep = 5 if args.quick else 21
    configure_blas(1)  # the entry point's choice (environment variables and threadpoolctl, drgmm_core.threads)

    print(f"drgmm_core {drgmm_core.__version__} ({os.path.dirname(drgmm_core.__file__)}), numpy {np.__version__}, python {platform.python_version()}, "
          f"{os.cpu_count()} CPUs, mode {'quick' if args.quick else 'full'} ({rep} repetitions)")
    print("environment: " + ", ".join(f"{v}={os.environ.get(v)}" for v in
                                       ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")))
    print(f"BLAS after configure_blas(1): {blas_report()}")
    rng = np.random.default_rng(12345)
    demos = make_demo_set(np.random.default_rng(7))
    with threadpool_limits(limits=1, user_api="blas"):
        print(f"BLAS pinned to one thread (threadpoolctl.threadpool_limits(1, 'blas')): {blas_report()}")
        if gmr is None:
            print("gmr is not installed: target 1 skipped")
            verdict("GMR conditioning >= 50x faster than gmr per call (cached)", False, "gmr missing")
        else:
            bench_gmr(rng, rep)
        bench_em(demos, rep)
        bench_fit(demos, rep)

    print("\n=== Summary (medians; ratios measured side by side in this run) ===")
    w = max(len(q) for q, _, _ in ROWS)
    for q, v, n in ROWS:
        print(f"{q:<{w}}  {v:>12}  {n}")
    print()
    for name, ok, detail in VERDICTS:
        print(f"{'PASS' if ok else 'FAIL'}: {name} ({detail})")
    n_fail = sum(not ok for _, ok, _ in VERDICTS)
    print(f"{len(VERDICTS) - n_fail}/{len(VERDICTS)} targets met")
    return 0


if __name__ == "__main__":
    sys.exit(main())
