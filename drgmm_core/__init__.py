"""drgmm_core: the ROS-free DR-GMM model of Colomé & Torras (RA-L 2018).

Importing the package pins BLAS to one thread unless the environment already chose: the matrices here are small,
and a second OpenBLAS thread never made the EM faster on these 2-core machines (equal when idle, 1.2-1.8x slower
when the other core is busy; docs/performance.md).
"""

import os as _os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

__version__ = "0.1.0"

from .errors import DrgmmError, DrgmmInputError, ModelFormatError  # noqa: E402
from .mixture import GMM  # noqa: E402
from .promp import BasisSettings, ProMP  # noqa: E402
from .reduction import DRProMP  # noqa: E402
from .homology import PersistentHomologyCounter, HomologyResult  # noqa: E402
from .regression import GMRPolicy  # noqa: E402
from .policy_search import reps_weights, rwr_gmm_update  # noqa: E402
from .demos import DemoSet  # noqa: E402
from .model import DrGmmModel  # noqa: E402
from .threads import single_blas_thread  # noqa: E402

__all__ = ["GMM", "ProMP", "BasisSettings", "DRProMP", "PersistentHomologyCounter", "HomologyResult",
           "GMRPolicy", "reps_weights", "rwr_gmm_update", "DemoSet", "DrGmmModel", "DrgmmError",
           "DrgmmInputError", "ModelFormatError", "single_blas_thread", "__version__"]
