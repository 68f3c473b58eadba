"""The paper's model (ROS-free, no robot): ProMPs, the DR-ProMP reduction, the weighted GMM, the component count
by persistent homology, multimodal GMR, policy search (REPS, iterative RWR-GMM), the DrGmmModel of Algorithms 1
and 2, demonstration sets, their time alignment and the safe ``.npz`` file format."""

from .alignment import TimeAlignment, align_demos
from .demos import DemoSet
from .drgmm import FORMAT_VERSION, MODEL_KIND, ConditionResult, DrGmmModel, Sample
from .homology import HomologyResult, PersistentHomologyCounter
from .mixture import GMM
from .policy_search import reps_weights, rwr_gmm_update
from .promp import BasisSettings, ProMP
from .reduction import DRProMP
from .regression import GMRPolicy

__all__ = ["DemoSet", "DrGmmModel", "ConditionResult", "Sample", "FORMAT_VERSION", "MODEL_KIND", "HomologyResult",
           "PersistentHomologyCounter", "GMM", "reps_weights", "rwr_gmm_update", "BasisSettings", "ProMP",
           "DRProMP", "GMRPolicy", "TimeAlignment", "align_demos"]
