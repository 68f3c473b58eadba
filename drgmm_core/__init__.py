"""drgmm_core: the ROS-free DR-GMM model of Colomé & Torras (RA-L 2018).

Subpackages: :mod:`drgmm_core.model` (the paper's math and the model file), :mod:`drgmm_core.robot` (kinematics,
IK, policy, learner, vision), :mod:`drgmm_core.tasks` (the feeding world, the peg task),
:mod:`drgmm_core.experiments` (the paper's experiments and the shipped models).

Importing the package changes nothing global (environment, BLAS threads): the entry points (``drgmm``, the
nodes, the ``make`` targets) choose the BLAS threads, see :mod:`drgmm_core.threads`.
"""

__version__ = "0.1.0"

from .errors import DrgmmError, DrgmmInputError, ModelFormatError  # noqa: E402
from .model import (GMM, BasisSettings, DemoSet, DRProMP, DrGmmModel, GMRPolicy, HomologyResult,  # noqa: E402
                    PersistentHomologyCounter, ProMP, reps_weights, rwr_gmm_update)
from .threads import single_blas_thread  # noqa: E402

__all__ = ["GMM", "ProMP", "BasisSettings", "DRProMP", "PersistentHomologyCounter", "HomologyResult",
           "GMRPolicy", "reps_weights", "rwr_gmm_update", "DemoSet", "DrGmmModel", "DrgmmError",
           "DrgmmInputError", "ModelFormatError", "single_blas_thread", "__version__"]
