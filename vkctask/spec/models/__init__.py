"""The spec language: pydantic v2 models of a ``version: 1`` YAML spec, one module per section.

Every model forbids unknown keys, every field has a description with its unit, and every
default lives in these modules (nowhere else). Kinds are discriminated unions on ``type``.
Structural rules local to one mapping are validated here; rules spanning sections and the URDF
cross-checks are in :mod:`vkctask.spec.checks` and run only once the structure is valid.

Sections: :mod:`.robot`, :mod:`.vkc`, :mod:`.controller` (with :mod:`.objectives`,
:mod:`.constraints` and :mod:`.targets`), :mod:`.simulation`, :mod:`.expect`, :mod:`.robot_io`
(``vkc serve``'s ROS 2 topics), :mod:`.root`.
"""

from vkctask.constraints.admittance import AdmittanceConstraint
from vkctask.constraints.closed_loop import ClosedLoopConstraint
from vkctask.constraints.coordination import CoordinationConstraint
from vkctask.constraints.height import HeightConstraint
from vkctask.constraints.joint_limits import JointLimitsConstraint
from vkctask.constraints.obstacle import ObstacleConstraint
from vkctask.constraints.registry import on_change
from vkctask.constraints.velocity_limits import VelocityLimitsConstraint
from vkctask.conventions import PLANAR_BASE_JOINTS, WORLD_LINK
from vkctask.schema.base import (
    Axis3,
    NonNeg6,
    Pos6,
    Vec2,
    Vec3,
    Vec6,
)
from vkctask.schema.constraint import ConstraintBase, InequalityBase
from vkctask.schema.targets import (
    ConstantTarget,
    PiecewiseLinearTarget,
    RampTarget,
    SineTarget,
    TargetSpec,
)
from vkctask.spec.models.controller import (
    ConstraintSpec,
    ControllerSpec,
    SolverSpec,
    StageSpec,
)
from vkctask.spec.models.expect import (
    BaselineSpec,
    ExpectSpec,
    MetricTolerance,
)
from vkctask.spec.models.mujoco import MujocoObjectSpec, MujocoSpec
from vkctask.spec.models.objectives import (
    ManipulabilityObjective,
    ObjectiveSpec,
    VelocityNormObjective,
)
from vkctask.spec.models.robot import (
    ArmSpec,
    PlanarBaseSpec,
    RobotSpec,
)
from vkctask.spec.models.robot_io import (
    CommandGroup,
    InputTopic,
    RobotIoSpec,
    WrenchInput,
)
from vkctask.spec.models.root import (
    OutputSpec,
    PhaseSpec,
    Spec,
)
from vkctask.spec.models.simulation import (
    WRENCH_AXES,
    ConstantWrench,
    CsvWrench,
    CylinderObstacle,
    NoiseWrench,
    ObstacleSpec,
    PointObstacle,
    RampWrench,
    SimulationSpec,
    SineWrench,
    StepWrench,
    SumWrench,
    WrenchSpec,
    ZeroWrench,
)
from vkctask.spec.models.vkc import (
    PoseSpec,
    PrismaticJointSpec,
    RevoluteJointSpec,
    SphericalJointSpec,
    VirtualJointSpec,
    VkcSpec,
)


def rebuild_models() -> None:
    """Rebuild the models that hold constraint entries after the kind registry changed."""
    for model in (StageSpec, ControllerSpec, Spec):
        model.model_rebuild(force=True)


on_change(rebuild_models)

__all__ = [
    "PLANAR_BASE_JOINTS",
    "WORLD_LINK",
    "WRENCH_AXES",
    "AdmittanceConstraint",
    "ArmSpec",
    "Axis3",
    "BaselineSpec",
    "ClosedLoopConstraint",
    "CommandGroup",
    "ConstantTarget",
    "ConstantWrench",
    "ConstraintBase",
    "ConstraintSpec",
    "ControllerSpec",
    "CoordinationConstraint",
    "CsvWrench",
    "CylinderObstacle",
    "ExpectSpec",
    "HeightConstraint",
    "InequalityBase",
    "InputTopic",
    "JointLimitsConstraint",
    "ManipulabilityObjective",
    "MetricTolerance",
    "MujocoObjectSpec",
    "MujocoSpec",
    "NoiseWrench",
    "NonNeg6",
    "ObjectiveSpec",
    "ObstacleConstraint",
    "ObstacleSpec",
    "OutputSpec",
    "PhaseSpec",
    "PiecewiseLinearTarget",
    "PlanarBaseSpec",
    "PointObstacle",
    "Pos6",
    "PoseSpec",
    "PrismaticJointSpec",
    "RampTarget",
    "RampWrench",
    "RevoluteJointSpec",
    "RobotIoSpec",
    "RobotSpec",
    "SimulationSpec",
    "SineTarget",
    "SineWrench",
    "SolverSpec",
    "Spec",
    "SphericalJointSpec",
    "StageSpec",
    "StepWrench",
    "SumWrench",
    "TargetSpec",
    "Vec2",
    "Vec3",
    "Vec6",
    "VelocityLimitsConstraint",
    "VelocityNormObjective",
    "VirtualJointSpec",
    "VkcSpec",
    "WrenchInput",
    "WrenchSpec",
    "ZeroWrench",
    "rebuild_models",
]
