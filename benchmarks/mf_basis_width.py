"""M_f at rho = 0.98 on the real letters for several basis widths (docs/results.md, letters).

    .venv/bin/python benchmarks/mf_basis_width.py
"""

import numpy as np

from drgmm_core.experiments.datasets import load_letters
from drgmm_core.model.promp import ProMP
from drgmm_core.model.reduction import n_latent_for_variance

letters = load_letters()
Y = np.stack(letters.trajectories)
print(f"{'width / spacing':>16s} {'M_f (uncentred)':>16s} {'M_f (centred)':>14s} {'LS fit RMSE':>12s}")
for wf in (0.3, 0.5, 0.7, 1.0, 1.5):
    pm = ProMP(10, width_factor=wf).fit(letters.trajectories)
    W = pm.weights_
    rmse = float(np.sqrt(np.mean((pm.trajectory(W, Y.shape[1]) - Y) ** 2)))
    print(f"{wf:16.1f} {n_latent_for_variance(np.linalg.svd(W, compute_uv=False), 0.98):16d} "
          f"{n_latent_for_variance(np.linalg.svd(W - W.mean(0), compute_uv=False), 0.98):14d} {rmse:12.3f}")
