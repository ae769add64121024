"""Next-view planners: one module each (``pca``, ``fixed``, ``random_view``, ``info_gain``,
``heuristic3d``, ``grasp_driven``, ``pca_across``; ``chained``: one planner's views, then
another's), one Protocol (``base.Planner``), one
registry (``registry``).
"""

from .base import ExplorationState as ExplorationState
from .base import Planner as Planner
from .base import PlannerDecision as PlannerDecision
from .base import ViewSphere as ViewSphere
from .chained import ChainedPlanner as ChainedPlanner
from .fixed import FixedPlanner as FixedPlanner
from .grasp_driven import GraspDrivenPlanner as GraspDrivenPlanner
from .heuristic3d import Heuristic3DPlanner as Heuristic3DPlanner
from .info_gain import InfoGainPlanner as InfoGainPlanner
from .pca import PcaPlanner as PcaPlanner
from .pca_across import PcaAcrossPlanner as PcaAcrossPlanner
from .random_view import RandomPlanner as RandomPlanner
from .registry import PLANNERS as PLANNERS
from .registry import make_planner as make_planner
