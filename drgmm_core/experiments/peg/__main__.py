"""``python -m drgmm_core.experiments.peg``: run the peg experiment."""

from __future__ import annotations

import argparse
import json
import sys

from .runner import run


def main(argv: list[str] | None = None) -> int:
    """Command line: run the peg experiment.

    Parameters
    ----------
    argv : list of str, optional
        Arguments (default sys.argv).

    Returns
    -------
    int
        Exit status.
    """
    ap = argparse.ArgumentParser(description="peg-insertion experiment (paper Sec. V-C, Figs. 6-7)")
    ap.add_argument("--out", default="build/peg")
    ap.add_argument("--quick", action="store_true", help="2 trials x 15 updates x 50 samples")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args(argv)
    res = run(args.out, quick=args.quick, seed=args.seed, n_workers=args.workers)
    print(json.dumps({k: v for k, v in res.items() if k != "methods"}))
    for m, v in res["methods"].items():
        print(f"{m:11s} final {v['final_mean']:.3f} ± {v['final_ci']:.3f}  updates_to_90 {v['updates_to_90']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
