"""How the eye-in-hand camera moves: a free-flying camera, or a Franka Panda arm that solves IK,
plans collision-free joint paths and can fail to reach a view.

``base`` holds the ``CameraMotion`` Protocol every motion implements; ``free`` the free camera;
``panda_model`` the arm's kinematics and collision checks (PyBullet); ``motion_planning`` the
joint-space planner (OMPL); ``panda`` the arm as a ``CameraMotion`` with its fallbacks;
``registry`` the motions by name.
"""

from .base import HOME_POSITION_WORLD as HOME_POSITION_WORLD
from .base import CameraMotion as CameraMotion
from .base import MotionResult as MotionResult
from .free import FreeCamera as FreeCamera
from .registry import ROBOTS as ROBOTS
from .registry import make_motion as make_motion
