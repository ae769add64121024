"""viewgrasp: viewpoint optimization for grasping unknown objects with an eye-in-hand camera.

The flat public API. ``Explorer`` is the loop on any depth frames (a real camera's or the
simulator's); ``run_episode`` is one simulated episode, the simulator feeding an ``Explorer``.
"""

from __future__ import annotations

from ._errors import ConfigError as ConfigError
from ._errors import DepthUnitError as DepthUnitError
from ._errors import FrameError as FrameError
from ._errors import MeshError as MeshError
from ._errors import PerceptionError as PerceptionError
from ._errors import UnknownObjectError as UnknownObjectError
from ._errors import ViewgraspError as ViewgraspError
from ._version import __version__ as __version__
from .episode import EpisodeConfig as EpisodeConfig
from .episode import EpisodeResult as EpisodeResult
from .episode import ViewRecord as ViewRecord
from .episode import read_episode as read_episode
from .explorer import Explorer as Explorer
from .explorer import ExplorerStep as ExplorerStep
from .geometry import SPAWN_QUATS_WXYZ as SPAWN_QUATS_WXYZ
from .geometry import look_at as look_at
from .geometry import quat_wxyz_to_matrix as quat_wxyz_to_matrix
from .grasp.antipodal import AntipodalDetector as AntipodalDetector
from .grasp.antipodal import AntipodalDetectorConfig as AntipodalDetectorConfig
from .grasp.base import Grasp as Grasp
from .grasp.base import GraspDetector as GraspDetector
from .grasp.gripper import GripperSpec as GripperSpec
from .grasp.registry import DEFAULT_DETECTOR as DEFAULT_DETECTOR
from .grasp.registry import DETECTORS as DETECTORS
from .grasp.registry import make_detector as make_detector
from .grasp.report import ReportDetector as ReportDetector
from .perception.fusion import FusedCloud as FusedCloud
from .perception.segmentation import SegmentationConfig as SegmentationConfig
from .perception.segmentation import segment as segment
from .perception.self_filter import SelfFilterConfig as SelfFilterConfig
from .perception.self_filter import filter_robot_pixels as filter_robot_pixels
from .perception.self_filter import robot_pixel_mask as robot_pixel_mask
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
from .sensor import CameraIntrinsics as CameraIntrinsics
from .sensor import DepthFrame as DepthFrame
from .sensor import DepthNoise as DepthNoise
from .sim.depth_camera import DepthCamera as DepthCamera
from .sim.depth_camera import RenderLayers as RenderLayers
from .sim.objects import ALIASES as ALIASES
from .sim.objects import REPORT_OBJECTS as REPORT_OBJECTS
from .sim.objects import catalogue as catalogue
from .sim.objects import place_object as place_object
from .sim.objects import resolve_object as resolve_object
from .sim.occlusion import OcclusionStats as OcclusionStats
from .sim.occlusion import occlusion_stats as occlusion_stats
from .sim.physics import PhysicsConfig as PhysicsConfig
from .sim.raycast import RenderScene as RenderScene
from .sim.settle import SettleResult as SettleResult
from .sim.settle import settle as settle
from .state_machine import run_episode as _run_episode
from .truth.geometric import GeometricCheck as GeometricCheck
from .truth.geometric import GeometricCheckConfig as GeometricCheckConfig
from .truth.geometric import TrueObject as TrueObject
from .truth.geometric import check_grasp as check_grasp
from .truth.lift import LiftConfig as LiftConfig
from .truth.lift import LiftResult as LiftResult
from .truth.lift import lift_test as lift_test
from .truth.verify import verify_episode as verify_episode


def run_episode(
    *,
    object: str,
    pose: int,
    planner: str = "pca",
    max_views: int = 10,
    seed: int = 0,
    noise: bool = True,
    scale: float = 1.0,
    detector: str = DEFAULT_DETECTOR,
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
