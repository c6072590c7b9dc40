"""The mujoco engine against the real MuJoCo: the model matches the kinematics, the held object
at rest costs its weight and no internal force, a deliberate disagreement between the hands
does, the sensors report the push, the two engines agree on a quiet scenario, runs repeat
exactly, and a URDF physics cannot use is refused naming the link.

These tests start MuJoCo (extra ``vkctask[mujoco]``, part of ``dev``). They skip only where the
extra is absent, and never under CI.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

if os.environ.get("CI") == "true":
    import mujoco  # CI installs the extra: a missing MuJoCo is a failure there
else:
    mujoco = pytest.importorskip("mujoco")

from vkctask.controller import Command, Controller, State
from vkctask.errors import EngineError
from vkctask.log import LogReader
from vkctask.model.lie import quat_to_matrix
from vkctask.sim import run_spec
from vkctask.sim.engines.mujoco import MujocoEngine
from vkctask.sim.physics_log import physics_row, physics_width
from vkctask.spec import load_spec

SPECS = Path(__file__).resolve().parents[2] / "specs"
ROBOTS = Path(__file__).resolve().parents[2] / "robots"
G = 9.81
QUIET = "pr2_fig4_vkc.yaml"


def engine_for(name: str, *overrides: str) -> tuple[Controller, MujocoEngine]:
    spec = load_spec(SPECS / name, overrides=["simulation.engine=mujoco", *overrides])
    c = Controller.from_spec(spec)
    return c, MujocoEngine(c, spec)


def hold(c: Controller, e: MujocoEngine, ticks: int, qdot: np.ndarray | None = None) -> State:
    """Run the world under a fixed joint velocity command (default: hold still)."""
    state = e.initial_state()
    cmd = c._safe(state, [], "held", 0.0)
    if qdot is not None:
        cmd = Command(cmd.joint_names, qdot, cmd.vkc_names, cmd.chi_dot, [], [], tick_time=0.0)
    for _ in range(ticks):
        e.sense(np.zeros(6))
        state = e.advance(state, cmd, np.zeros(6))
    e.sense(np.zeros(6))
    return state


@pytest.fixture(scope="module")
def pr2() -> tuple[Controller, MujocoEngine]:
    return engine_for("pr2_fig5.yaml")


@pytest.mark.parametrize("name", ["pr2_fig5.yaml", "twoarm_vkc.yaml"])
def test_model_places_every_link_as_the_kinematics_do(name: str) -> None:
    """Planar base, locked torso, mimic fingers, axes and origins: at random joint values the
    MuJoCo bodies sit where forward kinematics puts the links."""
    c, e = engine_for(name, "simulation.mujoco.settle_time=0")
    m, d, mm = e.model, e.data, e.mm
    rng = np.random.default_rng(3)
    lo = np.where(np.isfinite(c.model.lower), c.model.lower, -np.pi)
    hi = np.where(np.isfinite(c.model.upper), c.model.upper, np.pi)
    for _ in range(5):
        q = rng.uniform(lo, hi)
        d.qpos[:] = mm.qpos0
        d.qpos[mm.qpos_index] = q
        for k in range(m.neq):  # mimic joints: q = offset + multiplier · q_master
            if m.eq_type[k] == mujoco.mjtEq.mjEQ_JOINT:
                j1, j2 = m.eq_obj1id[k], m.eq_obj2id[k]
                off, mult = m.eq_data[k, :2]
                d.qpos[m.jnt_qposadr[j1]] = off + mult * d.qpos[m.jnt_qposadr[j2]]
        mujoco.mj_kinematics(m, d)
        kin = c.model.forward(q)
        for link in c.model.links:
            b = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link)
            if b < 0:  # the planar base's intermediate links are joints of the root body
                continue
            g = kin.pose(link)
            np.testing.assert_allclose(d.xpos[b], g[:3, 3], atol=1e-9, err_msg=link)
            np.testing.assert_allclose(d.xmat[b].reshape(3, 3), g[:3, :3], atol=1e-9)


def test_object_starts_welded_at_the_vkc_frame(pr2: tuple[Controller, MujocoEngine]) -> None:
    c, e = engine_for("pr2_fig5.yaml", "simulation.mujoco.settle_time=0")
    mm, d = e.mm, e.data
    ctx = c.context(c.initial_state(), np.zeros(6), 0.0)
    g_wv = ctx.vkc_world_pose()
    oq = mm.object_qpos
    np.testing.assert_allclose(d.qpos[oq : oq + 3], g_wv[:3, 3], atol=1e-12)
    w, x, y, z = d.qpos[oq + 3 : oq + 7]
    np.testing.assert_allclose(quat_to_matrix([x, y, z, w]), g_wv[:3, :3], atol=1e-12)
    eq = d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert np.abs(d.efc_pos[eq]).max() < 1e-12  # both welds satisfied at the start


def test_object_at_rest_costs_its_weight_and_no_internal_force(
    pr2: tuple[Controller, MujocoEngine],
) -> None:
    c, e = engine_for("pr2_fig5.yaml", "simulation.mujoco.object.mass=2.0")
    hold(c, e, 200)  # 1 s held still
    s = e.sample()
    assert s is not None
    total = s.hand_wrenches[:6] + s.hand_wrenches[6:]
    r_wv = e.data.xmat[e.mm.object_body].reshape(3, 3)
    np.testing.assert_allclose(r_wv @ total[:3], [0.0, 0.0, 2.0 * G], atol=0.02)  # the weight
    np.testing.assert_allclose(total[3:], 0.0, atol=0.01)
    weight = 2.0 * G
    # What the settling leaves locked in between two stiff hands: under 5 % of the weight,
    # and a torque under the weight's at a 1 cm lever arm.
    assert np.linalg.norm(s.internal_force) < 0.05 * weight
    assert np.linalg.norm(s.internal_torque) < 0.01 * weight
    np.testing.assert_allclose(s.sensed, 0.0, atol=0.02 * weight)  # weight compensated
    # and the PI servos hold the load (stiffness k / T_i = 1000 N·m/rad per joint): the
    # object sank by less than a centimetre, then stopped
    sank = e.mm.qpos0[e.mm.object_qpos + 2] - s.object_pose[2]
    assert 0.0 < sank < 1e-2
    assert np.abs(e.data.qvel).max() < 1e-3


def test_a_disagreement_between_the_hands_is_an_internal_force(
    pr2: tuple[Controller, MujocoEngine],
) -> None:
    """Arm 1 commanded at 1 cm/s along the line between the hands, arm 2 still: the object's
    total load stays its weight, the squeeze grows far above the rest value."""
    c, e = engine_for("pr2_fig5.yaml")
    hold(c, e, 1)
    rest = float(np.linalg.norm(e.sample().internal_force))  # type: ignore[union-attr]
    ctx = c.context(e.initial_state(), np.zeros(6), 0.0)
    arm = c.robot.arms[0]
    jac = ctx.jacobian(arm.tip, "spatial", arm.joints, c.model.root)  # world twist of tool 1
    p1 = ctx.relative_pose(arm.tip)[:3, 3]
    p2 = ctx.relative_pose(c.robot.arms[1].tip)[:3, 3]
    u = (p1 - p2) / np.linalg.norm(p1 - p2)
    twist = np.zeros(6)
    twist[:3] = 0.01 * u  # spatial twist of a pure translation of the tool's origin:
    twist[:3] -= np.cross(twist[3:], p1)  # v_s = v_origin − ω × p (ω = 0 here)
    qdot = np.zeros(c.model.nq)
    qdot[arm.index] = np.linalg.pinv(jac) @ twist
    e2 = engine_for("pr2_fig5.yaml")[1]
    hold(c, e2, 200, qdot)  # 1 s, 1 cm of disagreement
    s = e2.sample()
    assert s is not None
    f = float(np.linalg.norm(s.internal_force))
    assert f > 1.0 and f > 20 * max(rest, 0.01), (rest, f)
    total = s.hand_wrenches[:3] + s.hand_wrenches[6:9]
    assert abs(np.linalg.norm(total) - G) < 0.05 * G  # the squeeze is not a net load


def test_sensed_wrench_is_the_push_on_a_held_object() -> None:
    c, e = engine_for("twoarm_vkc.yaml")
    h = np.array([1.0, -2.0, 3.0, 0.3, -0.2, 0.1])
    state = e.initial_state()
    cmd = c._safe(state, [], "held", 0.0)
    for _ in range(400):  # 2 s: the 1 Hz sensor filter has settled
        sensed = e.sense(h)
        state = e.advance(state, cmd, h)
    # within 2 % of the push: the grasp's compliance tilts the tool frames against the object
    np.testing.assert_allclose(sensed, h, atol=0.02 * np.linalg.norm(h[:3]))
    s = e.sample()
    assert s is not None
    np.testing.assert_array_equal(s.applied, h)


def test_a_tick_is_measured_into_the_logs_row() -> None:
    """The engine measures a tick into one array in the log's row layout, which the log keeps as
    it is; its slices are the sample's fields, each what it names."""
    c, e = engine_for("pr2_fig5.yaml", "simulation.mujoco.settle_time=0")
    h = np.array([0.5, -1.0, 2.0, 0.1, 0.0, -0.2])
    state = e.initial_state()
    cmd = c._safe(state, [], "held", 0.0)
    for _ in range(3):
        e.sense(h)
        state = e.advance(state, cmd, h)
    sensed = e.sense(h)
    s = e.sample()
    assert s is not None and s.row is not None
    row = physics_row(s)
    assert row is s.row and len(row) == physics_width(len(c.joint_names))
    fields = [s.internal_force, s.internal_torque, s.applied, s.sensed, s.velocity, s.object_pose]
    np.testing.assert_array_equal(row, np.concatenate(fields))
    assert all(np.shares_memory(f, row) for f in fields)
    mm, d = e.mm, e.data
    np.testing.assert_array_equal(s.applied, h)
    np.testing.assert_array_equal(s.sensed, sensed)
    np.testing.assert_array_equal(s.velocity, d.qvel[mm.dof_index])
    oq = mm.object_qpos
    np.testing.assert_array_equal(s.object_pose[:3], d.qpos[oq : oq + 3])
    np.testing.assert_array_equal(s.object_pose[3:], d.qpos[[oq + 4, oq + 5, oq + 6, oq + 3]])
    hands = s.hand_wrenches
    np.testing.assert_array_equal(s.internal_force, 0.5 * (hands[:3] - hands[6:9]))
    np.testing.assert_array_equal(s.internal_torque, 0.5 * (hands[3:6] - hands[9:12]))


def test_engines_agree_on_a_quiet_scenario(tmp_path: Path) -> None:
    """A slow push (0.2 Hz, 1 N) for 2 s on the PR2 holding a light object (0.2 kg, so the
    sensor filter may be 2 Hz: m / (D τ) = 0.13): the mujoco run follows the kinematic one.

    Stated tolerance: each tool frame within 15 % of its motion (and 1.5 cm) of the kinematic
    run, every joint within 0.02 rad. Measured: 9.7 mm on 12.4 cm. The differences are the
    filter's lag (τ = 0.08 s: the admittance answers the push that much later), the servos'
    tracking and the grasp's compliance. (twoarm is no quiet case: its 4-DOF arms keep the
    closed loop (2)-(3) only through slack, which the kinematic run lets grow and the weld
    does not.)"""
    overrides = [
        "simulation.duration=2.0",
        "simulation.mujoco.object.mass=0.2",
        "simulation.mujoco.sensor_cutoff_hz=2",
        "simulation.wrench={type: sine, amplitude: [1, 1, 1, 0, 0, 0.1], "
        "frequency: [0.2, 0.2, 0.2, 0, 0, 0.2]}",
    ]
    runs = {}
    for engine in ("kinematic", "mujoco"):
        spec = load_spec(SPECS / QUIET, overrides=[*overrides, f"simulation.engine={engine}"])
        result = run_spec(spec, log_path=tmp_path / f"{engine}.mcap")
        assert result.summary.fallbacks == 0
        log = LogReader(result.log_path)
        runs[engine] = np.array([m["position"] for _, m in log.messages("/joint_states")])
    qk, qm = runs["kinematic"], runs["mujoco"]
    assert qk.shape == qm.shape
    assert np.abs(qk - qm).max() < 0.02
    c = Controller.from_spec(load_spec(SPECS / QUIET))
    for arm in c.robot.arms:
        pk = np.array([c.model.forward(q).pose(arm.tip)[:3, 3] for q in qk])
        pm = np.array([c.model.forward(q).pose(arm.tip)[:3, 3] for q in qm])
        motion = np.linalg.norm(pk - pk[0], axis=1).max()
        assert motion > 0.03  # the push does move the tool frames
        diff = np.linalg.norm(pk - pm, axis=1).max()
        assert diff < min(0.15 * motion, 0.015), (diff, motion)


def test_same_spec_same_physics(tmp_path: Path) -> None:
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=["simulation.engine=mujoco", "simulation.duration=0.5"],
    )
    logs = []
    for k in range(2):
        result = run_spec(spec, log_path=tmp_path / f"run{k}.mcap")
        log = LogReader(result.log_path)
        logs.append(
            {
                topic: log.messages(topic)
                for topic in ("/joint_states", "/physics", "/wrench", "/command")
            }
        )
        metrics = result.summary.metrics
        assert metrics["internal_force.max"] >= metrics["internal_force.min"] >= 0.0
    assert logs[0] == logs[1]
    assert len(logs[0]["/physics"]) == 100


def _twoarm_without_inertial(tmp_path: Path, link: str, move_to: str | None = None) -> Path:
    """twoarm with ``link``'s inertial removed (or moved to the empty link ``move_to``)."""
    text = (ROBOTS / "twoarm" / "twoarm.urdf").read_text()
    start = text.index(f'<link name="{link}">')
    i0 = text.index("<inertial>", start)
    i1 = text.index("</inertial>", i0) + len("</inertial>")
    inertial = text[i0:i1]
    text = text[:i0] + text[i1:]
    if move_to is not None:
        empty = f'<link name="{move_to}"/>'
        assert empty in text
        text = text.replace(empty, f'<link name="{move_to}">{inertial}</link>')
    urdf = tmp_path / "twoarm.urdf"
    urdf.write_text(text)
    return urdf


def test_a_moving_link_without_mass_is_refused_by_name(tmp_path: Path) -> None:
    urdf = _twoarm_without_inertial(tmp_path, "right_finger")
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=["simulation.engine=mujoco", f"robot.urdf={urdf}"],
    )
    c = Controller.from_spec(spec)  # kinematics do not need inertia
    with pytest.raises(EngineError, match=r"'right_finger'.*'right_finger_joint'") as err:
        MujocoEngine(c, spec)
    assert "<inertial>" in str(err.value) and str(urdf) in str(err.value)
    with pytest.raises(EngineError, match="right_finger"):
        run_spec(spec, log_path=tmp_path / "x.mcap")


def test_mass_must_be_on_the_moving_link_or_a_link_fixed_to_it(tmp_path: Path) -> None:
    """The wrist roll link without inertial: the finger below it moves on its own joint, so
    its mass does not count; the tool frame fixed to the wrist does."""
    urdf = _twoarm_without_inertial(tmp_path, "right_wrist_roll_link")
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=["simulation.engine=mujoco", f"robot.urdf={urdf}"],
    )
    with pytest.raises(EngineError, match=r"'right_wrist_roll_link'.*'right_wrist_roll_joint'"):
        MujocoEngine(Controller.from_spec(spec), spec)
    urdf = _twoarm_without_inertial(tmp_path, "right_wrist_roll_link", move_to="right_tool")
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=["simulation.engine=mujoco", f"robot.urdf={urdf}"],
    )
    MujocoEngine(Controller.from_spec(spec), spec)


def test_physics_rate_must_be_a_multiple_of_the_control_rate() -> None:
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=["simulation.engine=mujoco", "simulation.mujoco.physics_rate_hz=1100"],
    )
    with pytest.raises(EngineError, match=r"whole multiple of controller\.rate_hz 200"):
        MujocoEngine(Controller.from_spec(spec), spec)


def test_unknown_joint_in_gains_is_named() -> None:
    spec = load_spec(
        SPECS / "twoarm_vkc.yaml",
        overrides=["simulation.engine=mujoco", "simulation.mujoco.gains={torso_yaw: 50}"],
    )
    with pytest.raises(EngineError, match="torso_yaw"):
        MujocoEngine(Controller.from_spec(spec), spec)


def test_a_diverging_simulation_is_an_error_naming_when_never_a_silent_reset(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """MuJoCo answers a diverging simulation by resetting its state to the model's qpos0 and
    printing a warning; the engine turns that into an error, while settling and in a tick."""
    monkeypatch.chdir(tmp_path)  # MuJoCo appends its warnings to ./MUJOCO_LOG.TXT
    # A 10¹² kg object: the settling before t = 0 diverges (no run starts from the reset).
    with pytest.raises(EngineError, match=r"diverged while settling, before t = 0"):
        engine_for("twoarm_vkc.yaml", "simulation.mujoco.object.mass=1e12")
    # A 10¹² N push in the first tick.
    c, e = engine_for("twoarm_vkc.yaml")
    state = e.initial_state()
    cmd = c._safe(state, [], "held", 0.0)
    push = np.array([1e12, 0.0, 0.0, 0.0, 0.0, 0.0])
    e.sense(push)
    with pytest.raises(EngineError, match=r"diverged before t = 0\.005 s"):
        e.advance(state, cmd, push)


def test_mujoco_is_imported_without_its_gl_set_up_unless_the_user_chose_one() -> None:
    """The engine never renders: with MUJOCO_GL unset, MuJoCo is imported with
    MUJOCO_GL=disable (no glfw library search), and the variable is gone again afterwards;
    a MUJOCO_GL the user set is left alone."""
    probe = (
        "import os, sys; from vkctask.sim.engines.mujoco_model import import_mujoco; "
        "m = import_mujoco(); "
        "print('glfw' in sys.modules, os.environ.get('MUJOCO_GL'), hasattr(m, 'MjModel'))"
    )
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    for chosen, want in ((None, "False None True"), ("glfw", "True glfw True")):
        run_env = env if chosen is None else {**env, "MUJOCO_GL": chosen}
        out = subprocess.run(
            [sys.executable, "-c", probe], env=run_env, capture_output=True, text=True, check=True
        )
        assert out.stdout.strip() == want, (chosen, out.stdout, out.stderr)
