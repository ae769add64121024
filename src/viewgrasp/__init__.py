"""viewgrasp: viewpoint optimization for grasping unknown objects with an eye-in-hand camera."""

from __future__ import annotations

__version__ = "0.1.0"

from ._errors import ConfigError as ConfigError
from ._errors import MeshError as MeshError
from ._errors import PerceptionError as PerceptionError
from ._errors import UnknownObjectError as UnknownObjectError
from ._errors import ViewgraspError as ViewgraspError
from .antipodal import AntipodalDetector as AntipodalDetector
from .antipodal import AntipodalDetectorConfig as AntipodalDetectorConfig
from .camera import CameraIntrinsics as CameraIntrinsics
from .camera import DepthCamera as DepthCamera
from .camera import DepthFrame as DepthFrame
from .camera import DepthNoise as DepthNoise
from .camera import RenderLayers as RenderLayers
from .camera import RenderScene as RenderScene
from .detectors import DETECTORS as DETECTORS
from .detectors import make_detector as make_detector
from .episode import EpisodeConfig as EpisodeConfig
from .episode import EpisodeResult as EpisodeResult
from .episode import ViewRecord as ViewRecord
from .episode import read_episode as read_episode
from .fusion import FusedCloud as FusedCloud
from .geometry import SPAWN_QUATS_WXYZ as SPAWN_QUATS_WXYZ
from .geometry import look_at as look_at
from .geometry import quat_wxyz_to_matrix as quat_wxyz_to_matrix
from .grasping import Grasp as Grasp
from .grasping import GraspDetector as GraspDetector
from .grasping import GripperSpec as GripperSpec
from .grasping import ReportDetector as ReportDetector
from .objects import ALIASES as ALIASES
from .objects import REPORT_OBJECTS as REPORT_OBJECTS
from .objects import catalogue as catalogue
from .objects import place_object as place_object
from .objects import resolve_object as resolve_object
from .perception import SegmentationConfig as SegmentationConfig
from .perception import segment as segment
from .physics import LiftConfig as LiftConfig
from .physics import LiftResult as LiftResult
from .physics import PhysicsConfig as PhysicsConfig
from .physics import SettleResult as SettleResult
from .physics import lift_test as lift_test
from .physics import settle as settle
from .planners import PLANNERS as PLANNERS
from .planners import FixedPlanner as FixedPlanner
from .planners import PcaPlanner as PcaPlanner
from .planners import Planner as Planner
from .planners import ViewSphere as ViewSphere
from .planners import make_planner as make_planner
from .robot import ROBOTS as ROBOTS
from .robot import CameraMotion as CameraMotion
from .robot import FreeCamera as FreeCamera
from .robot import MotionResult as MotionResult
from .robot import make_motion as make_motion
from .robot.motion_planning import JointPlanner as JointPlanner
from .robot.motion_planning import MotionPlanningConfig as MotionPlanningConfig
from .robot.motion_planning import PlanResult as PlanResult
from .robot.panda import PandaCamera as PandaCamera
from .robot.panda import PandaConfig as PandaConfig
from .robot.panda_model import IKConfig as IKConfig
from .robot.panda_model import IKResult as IKResult
from .robot.panda_model import PandaModel as PandaModel
from .self_filter import OcclusionStats as OcclusionStats
from .self_filter import SelfFilterConfig as SelfFilterConfig
from .self_filter import filter_robot_pixels as filter_robot_pixels
from .self_filter import occlusion_stats as occlusion_stats
from .state_machine import run_episode as _run_episode
from .truth import verify_episode as verify_episode
from .verification import GeometricCheck as GeometricCheck
from .verification import GeometricCheckConfig as GeometricCheckConfig
from .verification import TrueObject as TrueObject
from .verification import check_grasp as check_grasp


def run_episode(
    *,
    object: str,
    pose: int,
    planner: str = "pca",
    max_views: int = 10,
    seed: int = 0,
    noise: bool = True,
    scale: float = 1.0,
    detector: str = "report",
    settle: bool = True,
    robot: str = "panda",
    verify: bool = False,
) -> EpisodeResult:
    """Run one episode: ``viewgrasp.run_episode(object="pitcher", pose=4, planner="pca")``.

    With ``verify=True`` the grasp is then checked on the true mesh and lifted in physics
    (``grasp_verified``, ``grasp_lifted``); the explorer itself never sees the true mesh.
    """
    result = _run_episode(
        EpisodeConfig(
            object=object,
            pose=pose,
            planner=planner,
            max_views=max_views,
            seed=seed,
            noise=noise,
            scale=scale,
            detector=detector,
            settle=settle,
            robot=robot,
        )
    )
    if verify:
        result = verify_episode(result)
    return result
