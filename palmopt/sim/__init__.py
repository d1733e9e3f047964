"""palmopt.sim: the independent physics judge. Plans are executed in a pymunk (Chipmunk2D)
rigid-body simulation that knows the part, the device and the plan file, and nothing of palmopt's
mechanics, regions or planner (a test enforces the imports).

>>> from palmopt.sim import execute, verify, classify_pose, one_waypoint_plan
"""

from .classify import Classification, classify_pose
from .execute import DROP, ExecutionResult, Pose, WaypointRecord, execute
from .plan import PLAN_FORMAT, PlanView, StartState, one_waypoint_plan, read_plan
from .verify import TrialRecord, TrialSpec, VerifyReport, run_trial, trial_specs, verify
from .world import SimSettings, World

__all__ = [
    "Classification", "DROP", "ExecutionResult", "PLAN_FORMAT", "PlanView", "Pose", "SimSettings", "StartState",
    "TrialRecord", "TrialSpec", "VerifyReport", "WaypointRecord", "World", "classify_pose", "execute",
    "one_waypoint_plan", "read_plan", "run_trial", "trial_specs", "verify",
]
