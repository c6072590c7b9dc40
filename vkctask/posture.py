"""The initial posture: how good it is (``vkc validate``) and a better one (``vkc posture``).

Choosing ``robot.initial`` is the hardest step for a new robot: a poor posture quietly drives
an arm towards a singularity or into a limit. :func:`assess` measures a posture: each arm's
γ_m (Eq. (9)) and the smallest singular value of its Jacobian ``J^t_te``, the dual-arm measure
γ_dm (Eq. (12)), each limited joint's room to its limits and the tools' separation, with
warnings. :func:`improve` finds the arm joint positions that maximise γ_dm subject to

* the **grasp**: the tools' relative pose ``g_e1e2`` of the spec's posture (the closed-loop
  reference of Eqs. (2)-(3)), its translation rescaled to a requested **separation**;
* the **joint limits**, less a margin.

Only the arms' joints move (the common chain does not change ``J^t_te``); other entries of
``robot.initial`` are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from vkctask.compiler.build import build_model, initial_q
from vkctask.errors import VkcError
from vkctask.metrics import dual_arm_manipulability, manipulability
from vkctask.model import RobotModel
from vkctask.model.lie import inv_se3, log_so3
from vkctask.spec.models import JointLimitsConstraint, Spec
from vkctask.types import FloatArray

#: An arm whose Jacobian's smallest singular value is below this is reported near-singular.
#: The singular values of ``J^t_te`` mix m/s and rad/s per rad/s of joint velocity: a
#: well-conditioned human-sized arm has σ_min ≈ 0.1–0.5; 0.05 means some twist direction
#: needs 20 rad/s of joint motion per m/s (or rad/s).
SINGULAR_SIGMA = 0.05
#: A joint closer to a limit than ``max(margin, LIMIT_FRACTION · range)`` is reported.
LIMIT_FRACTION = 0.05
#: The margin kept from the limits when no ``joint_limits`` constraint gives one (rad or m).
DEFAULT_MARGIN = 0.05


@dataclass(frozen=True)
class ArmPosture:
    """One arm at a posture: ``γ_m`` (Eq. (9)) and the singular values of ``J^t_te``."""

    name: str
    tip: str
    gamma: float
    sigma_min: float
    sigma_max: float


@dataclass(frozen=True)
class JointRoom:
    """A limited joint's position and limits (rad or m)."""

    name: str
    position: float
    lower: float
    upper: float

    @property
    def to_lower(self) -> float:
        """Distance from the position down to the lower limit."""
        return self.position - self.lower

    @property
    def to_upper(self) -> float:
        """Distance from the position up to the upper limit."""
        return self.upper - self.position

    @property
    def room(self) -> float:
        """Distance to the nearer limit."""
        return min(self.to_lower, self.to_upper)


@dataclass(frozen=True)
class PostureReport:
    """What :func:`assess` found at one posture."""

    arms: tuple[ArmPosture, ArmPosture]
    dual: float  # γ_dm, Eq. (12)
    separation: float  # distance between the tool frames (m)
    joints: list[JointRoom]
    margin: float  # the joint-limit margin warnings are measured against
    warnings: list[str] = field(default_factory=list)


@dataclass(frozen=True)
class Arms:
    """The two arms of a spec on its model: tips, joint indices, Jacobian handles."""

    model: RobotModel
    torso: str
    names: tuple[str, str]
    tips: tuple[str, str]
    index: tuple[np.ndarray, np.ndarray]

    @property
    def controlled(self) -> list[int]:
        """Indices in ``q`` of the joints the controller moves: the common chain (root to
        torso) and both arms, in ``q`` order. Joints on neither path (a head, gripper
        fingers) stay at their initial value, so their room to a limit does not matter.
        """
        common = self.model.indices(self.model.path_joints(self.model.root, self.torso))
        return sorted({int(i) for i in (*common, *self.index[0], *self.index[1])})

    @classmethod
    def of(cls, spec: Spec, model: RobotModel | None = None) -> Arms:
        """The two arms of ``spec`` (torso to tool), on ``model`` or a model built from it."""
        model = build_model(spec) if model is None else model
        torso = spec.robot.torso
        a1, a2 = spec.robot.arms
        idx = tuple(model.indices(model.path_joints(torso, a.tip)) for a in (a1, a2))
        return cls(model, torso, (a1.name, a2.name), (a1.tip, a2.tip), (idx[0], idx[1]))

    def poses_and_jacobians(
        self, q: FloatArray
    ) -> tuple[tuple[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]:
        """``g_{t,e_i}`` and ``J^t_te_i`` (spatial, in the torso frame) of both arms at ``q``."""
        kin = self.model.forward(q)
        poses, jacs = [], []
        for tip, idx in zip(self.tips, self.index, strict=True):
            poses.append(kin.relative_pose(tip, self.torso))
            joints = [self.model.joint_names[i] for i in idx]
            jacs.append(kin.jacobian(tip, kind="spatial", joints=joints, ref=self.torso))
        return (poses[0], poses[1]), (jacs[0], jacs[1])


def _near_limit(lower: float, upper: float, margin: float) -> float:
    """How close to a limit is reported: ``max(margin, LIMIT_FRACTION · range)``."""
    span = upper - lower
    return max(margin, LIMIT_FRACTION * span) if np.isfinite(span) else margin


def joint_limit_margin(spec: Spec) -> float:
    """The largest ``margin`` of the spec's ``joint_limits`` constraints (else the default)."""
    margins = [
        c.margin
        for s in spec.controller.stages
        for c in s.constraints
        if isinstance(c, JointLimitsConstraint)
    ]
    return max(margins) if margins else DEFAULT_MARGIN


def assess(spec: Spec, q: FloatArray | None = None, arms: Arms | None = None) -> PostureReport:
    """Measure the posture ``q`` (default: the spec's ``robot.initial``)."""
    arms = Arms.of(spec) if arms is None else arms
    model = arms.model
    q = initial_q(spec, model) if q is None else np.asarray(q, dtype=float)
    (g1, g2), (j1, j2) = arms.poses_and_jacobians(q)
    reports = []
    warnings = []
    for name, tip, jac in zip(arms.names, arms.tips, (j1, j2), strict=True):
        s = np.linalg.svd(jac, compute_uv=False)  # min(6, n) values: an arm's own directions
        sigma_min = float(s[-1])
        reports.append(ArmPosture(name, tip, manipulability(jac), sigma_min, float(s[0])))
        if sigma_min < SINGULAR_SIGMA:
            warnings.append(
                f"arm `{name}` is near a singularity: smallest singular value of its Jacobian "
                f"{sigma_min:.3g} < {SINGULAR_SIGMA:g} (try `vkc posture`)"
            )
    margin = joint_limit_margin(spec)
    joints = []
    for i in arms.controlled:
        name = model.joint_names[i]
        lo, hi = float(model.lower[i]), float(model.upper[i])
        if not (np.isfinite(lo) or np.isfinite(hi)):
            continue
        room = JointRoom(name, float(q[i]), lo, hi)
        joints.append(room)
        near = _near_limit(lo, hi, margin)
        if room.room < near - 1e-9:
            which, limit = ("lower", lo) if room.to_lower <= room.to_upper else ("upper", hi)
            warnings.append(
                f"joint `{name}` is {room.room:.3g} from its {which} limit {limit:g} "
                f"(closer than {near:.3g})"
            )
    separation = float(np.linalg.norm(g2[:3, 3] - g1[:3, 3]))
    return PostureReport(
        arms=(reports[0], reports[1]),
        dual=dual_arm_manipulability(j1, j2),
        separation=separation,
        joints=joints,
        margin=margin,
        warnings=warnings,
    )


@dataclass(frozen=True)
class ImprovedPosture:
    """What :func:`improve` found: the new ``robot.initial`` and the measures before/after."""

    initial: dict[str, float]
    q: FloatArray
    before: PostureReport
    after: PostureReport
    grasp_error: tuple[float, float]  # (m, rad) from the requested grasp


def _grasp_residual(g1: FloatArray, g2: FloatArray, ref: FloatArray) -> FloatArray:
    """The closed-loop error of Eqs. (2)-(3) as a 6-vector: ``t_e1e2 − t*`` and
    ``log(R*ᵀ R_e1e2)`` (zero exactly at the grasp).
    """
    rel = inv_se3(g1) @ g2
    return np.concatenate([rel[:3, 3] - ref[:3, 3], log_so3(ref[:3, :3].T @ rel[:3, :3])])


def improve(
    spec: Spec,
    *,
    separation: float | None = None,
    margin: float | None = None,
    max_iterations: int = 300,
) -> ImprovedPosture:
    """Arm joint positions maximising γ_dm (Eq. (12)) at the spec's grasp (see the module).

    ``separation`` is the distance between the tool frames in m (default: the spec's);
    Each joint keeps ``max(margin, 5 % of its range)`` from its limits (``margin`` default:
    the spec's joint_limits margin), the room below which :func:`assess` warns.
    Raises :class:`VkcError` when no posture satisfies the grasp within the limits.
    """
    from scipy.optimize import minimize

    arms = Arms.of(spec)
    model = arms.model
    q0 = initial_q(spec, model)
    (g1, g2), _ = arms.poses_and_jacobians(q0)
    ref = inv_se3(g1) @ g2  # the grasp: g_e1e2 at the spec's posture
    if separation is not None:
        if not separation > 0:
            raise VkcError(f"the tool separation must be > 0 m (got {separation:g})")
        d = float(np.linalg.norm(ref[:3, 3]))
        if d < 1e-9:
            raise VkcError("the tools coincide in robot.initial: no direction to separate them")
        ref[:3, 3] *= separation / d
    margin = joint_limit_margin(spec) if margin is None else float(margin)
    cols = np.concatenate(arms.index)
    if min(len(i) for i in arms.index) < 6:
        n = min(len(i) for i in arms.index)
        raise VkcError(
            f"an arm has {n} joints, fewer than the 6 of a twist: its γ_m (9), and so γ_dm (12), "
            "is 0 at every posture, so there is nothing to maximise"
        )
    keep = np.array(
        [_near_limit(model.lower[c], model.upper[c], margin) for c in cols], dtype=float
    )  # the room `assess` asks for, so the result draws no warning
    lo = model.lower[cols] + keep
    hi = model.upper[cols] - keep
    if np.any(lo > hi):
        bad = [model.joint_names[c] for c, a, b in zip(cols, lo, hi, strict=True) if a > b]
        raise VkcError(f"margin {margin:g} leaves no room within the limits of {', '.join(bad)}")
    bounds = [
        (a if np.isfinite(a) else None, b if np.isfinite(b) else None)
        for a, b in zip(lo, hi, strict=True)
    ]
    x0 = np.clip(q0[cols], lo, hi)

    def q_of(x: FloatArray) -> FloatArray:
        q = q0.copy()
        q[cols] = x
        return q

    def cost(x: FloatArray) -> float:
        _, (j1, j2) = arms.poses_and_jacobians(q_of(x))
        return -float(np.log(max(dual_arm_manipulability(j1, j2), 1e-12)))

    def grasp(x: FloatArray) -> FloatArray:
        (a, b), _ = arms.poses_and_jacobians(q_of(x))
        return _grasp_residual(a, b, ref)

    res = minimize(
        cost,
        x0,
        method="SLSQP",
        bounds=bounds,
        constraints=[{"type": "eq", "fun": grasp}],
        options={"maxiter": max_iterations, "ftol": 1e-9},
    )
    x = np.clip(res.x, lo, hi)
    q = q_of(x)
    r = grasp(x)
    err = (float(np.linalg.norm(r[:3])), float(np.linalg.norm(r[3:])))
    if err[0] > 1e-5 or err[1] > 1e-5:
        raise VkcError(
            "no posture found that holds the grasp within the joint limits "
            f"(closest: {err[0]:.3g} m, {err[1]:.3g} rad off; {res.message}); "
            "try another separation, a smaller margin, or a different robot.initial"
        )
    initial = dict(spec.robot.initial)
    for c in cols:
        initial[model.joint_names[c]] = float(q[c])
    return ImprovedPosture(
        initial=initial,
        q=q,
        before=assess(spec, q0, arms),
        after=assess(spec, q, arms),
        grasp_error=err,
    )
