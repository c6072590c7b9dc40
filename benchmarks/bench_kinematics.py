"""Time one control tick's kinematics for the PR2 with a planar base (Algorithm 1's inputs).

Per tick: the base Jacobian ``J_bt`` (spatial, world, over the base joints), both arms' spatial
Jacobians in the torso frame ``J^t_te_i``, the VKC Jacobian ``J^t_tv`` and both arms'
manipulability gradients (Eq. (9) via Appendix II, Lemma 1) — with vkctask, and with pinocchio
computing the same robot quantities in the same run as the reference (``computeJointJacobians``
+ ``getFrameJacobian``; the Jacobian derivatives from ``computeJointKinematicHessians``; the
Eq. (9) algebra in numpy; the VKC Jacobian is not a pinocchio model, so both sides use
``VirtualChain.jacobian``).

The vkctask tick runs twice, on the pinocchio engine (the run-time default) and on the numpy
reference engine (``RobotModel(engine="numpy")``); both compute Eq. (9) the controller's way,
Lemma 1 folded into the gradient (:func:`vkctask.model.chain.serial_manipulability`).

Run: ``python benchmarks/bench_kinematics.py [--reps N]``. Prints median and p90 in µs.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from vkctask.model import (
    RobotModel,
    VirtualChain,
    manipulability_and_gradient,
    prismatic,
    serial_jacobian_derivative,
    spherical,
)
from vkctask.model.chain import serial_manipulability

ROOT = Path(__file__).resolve().parents[1]
PR2 = ROOT / "robots" / "pr2" / "pr2.urdf"
TORSO = "torso_lift_link"
TOOLS = ("r_gripper_tool_frame", "l_gripper_tool_frame")
BASE = ["base_x", "base_y", "base_theta"]
TORSO_Q = 0.1


def timeit(fn: Callable[[], object], reps: int, warmup: int = 300) -> np.ndarray:
    for _ in range(warmup):
        fn()
    out = np.empty(reps)
    clock = time.perf_counter_ns
    for i in range(reps):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out / 1e3


def vkctask_tick(model: RobotModel, chain: VirtualChain):
    h_bt = model.jacobian_handle(TORSO, BASE)
    arms = [model.path_joints(TORSO, t) for t in TOOLS]
    h_e = [model.jacobian_handle(t, a, TORSO) for t, a in zip(TOOLS, arms, strict=True)]
    state = chain.zero_state()

    def tick(q: np.ndarray) -> tuple:
        kin = model.forward(q)
        j_bt = kin.jacobian(h_bt)
        j1 = kin.jacobian(h_e[0])
        j2 = kin.jacobian(h_e[1])
        j_tv = chain.jacobian(state)
        gamma, grad = serial_manipulability(np.stack([j1, j2]))  # both arms in one call
        return j_bt, j1, j2, j_tv, (gamma[0], grad[0]), (gamma[1], grad[1])

    return tick


def pinocchio_tick(model: RobotModel, chain: VirtualChain):
    import pinocchio as pin

    text = PR2.read_text()
    head = text.index(">", text.index("<robot")) + 1
    planar = (
        '<link name="world"/><link name="base_x_link"/><link name="base_y_link"/>'
        '<joint name="base_x" type="prismatic"><parent link="world"/><child link="base_x_link"/>'
        '<axis xyz="1 0 0"/><limit lower="-100" upper="100" effort="1" velocity="1"/></joint>'
        '<joint name="base_y" type="prismatic"><parent link="base_x_link"/>'
        '<child link="base_y_link"/><axis xyz="0 1 0"/>'
        '<limit lower="-100" upper="100" effort="1" velocity="1"/></joint>'
        '<joint name="base_theta" type="continuous"><parent link="base_y_link"/>'
        '<child link="base_footprint"/><axis xyz="0 0 1"/><limit effort="1" velocity="1"/></joint>'
    )
    pm = pin.buildModelFromXML(text[:head] + planar + text[head:])
    pd = pm.createData()
    world = pin.ReferenceFrame.WORLD
    f_t = pm.getFrameId(TORSO)
    f_e = [pm.getFrameId(t) for t in TOOLS]
    j_e = [pm.frames[f].parentJoint for f in f_e]  # the wrist roll joints (tool frames are fixed)
    cols_base = np.array([pm.joints[pm.getJointId(n)].idx_v for n in BASE])
    cols_arm = [
        np.array([pm.joints[pm.getJointId(n)].idx_v for n in model.path_joints(TORSO, t)])
        for t in TOOLS
    ]
    state = chain.zero_state()

    def to_pin(q: np.ndarray) -> np.ndarray:
        qp = pin.neutral(pm)
        for i, name in enumerate(model.joint_names):
            jm = pm.joints[pm.getJointId(name)]
            if jm.nq == 2:
                qp[jm.idx_q], qp[jm.idx_q + 1] = np.cos(q[i]), np.sin(q[i])
            else:
                qp[jm.idx_q] = q[i]
        qp[pm.joints[pm.getJointId("torso_lift_joint")].idx_q] = TORSO_Q
        return qp

    def tick(qp: np.ndarray) -> tuple:
        pin.computeJointJacobians(pm, pd, qp)
        pin.updateFramePlacements(pm, pd)
        pin.computeJointKinematicHessians(pm, pd)
        j_bt = pin.getFrameJacobian(pm, pd, f_t, world)[:, cols_base]
        ad_tw = pd.oMf[f_t].actionInverse
        out = []
        for f, jid, cols in zip(f_e, j_e, cols_arm, strict=True):
            jac = ad_tw @ pin.getFrameJacobian(pm, pd, f, world)[:, cols]
            hess = np.asarray(pin.getJointKinematicHessian(pm, pd, jid, world))
            # pinocchio 3/4's Python binding hands the (6, nv, nv) Eigen tensor over with its
            # column-major data read row-major; re-read it, then H[:, i, k] = ∂J_i/∂q_k (checked
            # against vkctask's FD-tested Lemma-1 derivative before timing, below).
            hess = hess.reshape(-1).reshape(hess.shape, order="F")
            sub = hess[:, cols][:, :, cols]
            # ∂J^t/∂q_k in the torso frame (Ad_{g_wt}⁻¹ does not depend on arm joints)
            dj = np.einsum("ab,bik->kai", ad_tw, sub)
            out.append((jac, manipulability_and_gradient(jac, dj)))
        j_tv = chain.jacobian(state)
        return j_bt, out[0][0], out[1][0], j_tv, out[0][1], out[1][1]

    return tick, to_pin


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5000)
    args = ap.parse_args()
    reps = max(args.reps, 2000)

    model = RobotModel.from_urdf(PR2, planar_base=True, locked={"torso_lift_joint": TORSO_Q})
    rng = np.random.default_rng(0)
    qs = [rng.uniform(-1.0, 1.0, model.nq) * 0.8 for _ in range(64)]
    for q in qs:  # keep the arms inside their limits (elbow, wrist flex ≤ 0)
        for side in "rl":
            for j in (f"{side}_elbow_flex_joint", f"{side}_wrist_flex_joint"):
                q[model.index(j)] = -abs(q[model.index(j)]) - 0.2
    kin0 = model.forward(qs[0])
    chain = VirtualChain.from_midpoint(
        [
            prismatic("x", [1, 0, 0]),
            prismatic("y", [0, 1, 0]),
            prismatic("z", [0, 0, 1]),
            spherical("ball"),
        ],
        kin0.relative_pose(TOOLS[0], TORSO),
        kin0.relative_pose(TOOLS[1], TORSO),
    )

    ours = vkctask_tick(model, chain)
    reference = RobotModel.from_urdf(
        PR2, planar_base=True, locked={"torso_lift_joint": TORSO_Q}, engine="numpy"
    )
    ours_numpy = vkctask_tick(reference, chain)
    # same answers (sanity check before timing)
    try:
        ref_tick, to_pin = pinocchio_tick(model, chain)
    except ImportError:
        ref_tick, to_pin = None, None
    if ref_tick is not None and to_pin is not None:
        a, b = ours(qs[1]), ref_tick(to_pin(qs[1]))
        for x, y in zip(a[:4], b[:4], strict=True):
            assert np.allclose(x, y, atol=1e-9), "vkctask and pinocchio disagree"
        for x, y in zip(a[4:], b[4:], strict=True):
            assert np.isclose(x[0], y[0], rtol=1e-9) and np.allclose(x[1], y[1], atol=1e-9)

    it = iter(range(10**9))
    n = len(qs)

    def run_ours() -> None:
        ours(qs[next(it) % n])

    pieces = {}
    kin = model.forward(qs[0])
    h1 = model.jacobian_handle(TOOLS[0], model.path_joints(TORSO, TOOLS[0]), TORSO)
    pieces["forward(q), pinocchio engine"] = timeit(lambda: model.forward(qs[0]), reps)
    pieces["forward(q), numpy reference"] = timeit(lambda: reference.forward(qs[0]), reps)
    pieces["one arm J^t_te"] = timeit(lambda: kin.jacobian(h1), reps)
    pieces["one arm dJ (Lemma 1)"] = timeit(lambda: kin.jacobian_derivative(h1), reps)
    j1, dj1 = kin.jacobian(h1), kin.jacobian_derivative(h1)
    pieces["one arm γ, ∇γ (Eq. 9 on dJ)"] = timeit(
        lambda: manipulability_and_gradient(j1, dj1), reps
    )
    pieces["one arm γ, ∇γ (Lemma 1 folded)"] = timeit(lambda: serial_manipulability(j1), reps)
    pieces["  (dJ by Lemma 1 + Eq. 9 on it)"] = timeit(
        lambda: manipulability_and_gradient(j1, serial_jacobian_derivative(j1)), reps
    )
    st0 = chain.zero_state()
    pieces["VKC J^t_tv"] = timeit(lambda: chain.jacobian(st0), reps)
    total = timeit(run_ours, reps)
    it3 = iter(range(10**9))
    total_np = timeit(lambda: ours_numpy(qs[next(it3) % n]), reps)

    print(f"PR2 + planar base, {model.nq} DOF (torso locked at {TORSO_Q}); {reps} reps")
    print(f"{'':36s} {'median µs':>10s} {'p90 µs':>8s}")
    for name, t in pieces.items():
        print(f"  {name:34s} {np.median(t):10.1f} {np.percentile(t, 90):8.1f}")
    med = float(np.median(total))
    print(f"{'vkctask tick (pinocchio engine)':36s} {med:10.1f} {np.percentile(total, 90):8.1f}")
    nmed = float(np.median(total_np))
    print(f"{'vkctask tick (numpy reference)':36s} {nmed:10.1f} {np.percentile(total_np, 90):8.1f}")
    if ref_tick is not None and to_pin is not None:
        qps = [to_pin(q) for q in qs]
        it2 = iter(range(10**9))
        ref = timeit(lambda: ref_tick(qps[next(it2) % n]), reps)
        pmed = float(np.median(ref))
        print(
            f"{'pinocchio tick (same quantities)':36s} {pmed:10.1f} {np.percentile(ref, 90):8.1f}"
        )
        print(f"ratio vkctask / pinocchio-only tick: {med / pmed:.2f}")
    print(f"ratio pinocchio engine / numpy reference: {med / nmed:.2f}")
    print(f"goal ≤ 60 µs median: {'met' if med <= 60.0 else 'missed'}")


if __name__ == "__main__":
    main()
