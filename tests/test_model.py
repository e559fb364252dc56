"""The MJCF: names, qpos order, sign convention, Table I values, rails, and the committed XML."""

import mujoco
import numpy as np
import pytest

from pdip_mj import Params, build_model, model_path
from pdip_mj.model import to_xml


@pytest.fixture(scope="module")
def model():
    return build_model()


def _id(model, kind, name):
    return mujoco.mj_name2id(model, kind, name)


def test_qpos_order_and_joint_types(model):
    names = [model.joint(i).name for i in range(model.njnt)]
    assert names == ["x1", "theta1", "x2", "theta2"]
    assert list(model.jnt_qposadr) == [0, 1, 2, 3]
    assert list(model.jnt_type) == [mujoco.mjtJoint.mjJNT_SLIDE, mujoco.mjtJoint.mjJNT_HINGE] * 2
    np.testing.assert_array_equal(model.joint("x1").axis, [1, 0, 0])
    np.testing.assert_array_equal(model.joint("theta2").axis, [0, -1, 0])


def test_sign_convention_centre_of_mass(model):
    """Pendulum j's centre of mass sits at (x_j − l sin θ_j, l cos θ_j) from the rail centre (ERRATA 1)."""
    data = mujoco.MjData(model)
    q = np.array([0.3, 0.4, -0.2, -0.7])
    data.qpos[:] = q
    mujoco.mj_forward(model, data)
    for j, (x, theta) in enumerate([(q[0], q[1]), (q[2], q[3])], start=1):
        pivot = data.body(f"cart{j}").xpos
        com = data.body(f"pole{j}").xipos
        np.testing.assert_allclose(com[[0, 2]] - [0, pivot[2]], [x - 0.25 * np.sin(theta), 0.25 * np.cos(theta)],
                                   atol=1e-14)


def test_table_one_values(model):
    p = Params()
    np.testing.assert_allclose(model.body("cart1").mass, p.M1)
    np.testing.assert_allclose(model.body("pole2").mass, p.m2)
    np.testing.assert_allclose(model.body("pole1").inertia[1], 4 / 3 * p.m1 * p.l1**2)  # about the hinge (y)
    np.testing.assert_allclose(model.body("pole1").ipos, [0, 0, p.l1])
    np.testing.assert_allclose(model.site("A").pos, [0, 0, p.h])
    np.testing.assert_allclose(model.site("B").pos, [0, 0, p.h])
    np.testing.assert_allclose(model.body("cart2").pos[1] - model.body("cart1").pos[1], p.d)
    spring = _id(model, mujoco.mjtObj.mjOBJ_TENDON, "spring")
    np.testing.assert_allclose(model.tendon_stiffness[spring], p.ks)
    np.testing.assert_allclose(model.tendon_lengthspring[spring], [p.lo, p.lo])
    np.testing.assert_allclose(model.joint("x1").damping, p.mu1)
    np.testing.assert_allclose(model.joint("theta2").damping, p.v2)
    np.testing.assert_allclose([model.joint(n).frictionloss for n in ("x1", "theta1", "x2", "theta2")], 0)
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -p.g])
    assert np.all(model.dof_armature == 0)


def test_actuators_are_unit_force_motors_on_the_carts(model):
    for j in (1, 2):
        act = model.actuator(f"u{j}")
        assert act.trntype == mujoco.mjtTrn.mjTRN_JOINT
        assert act.trnid[0] == _id(model, mujoco.mjtObj.mjOBJ_JOINT, f"x{j}")
        np.testing.assert_array_equal(act.gear[:1], [1])
        np.testing.assert_array_equal(act.ctrlrange, [-5, 5])
        assert act.ctrllimited
    data = mujoco.MjData(model)
    data.ctrl[:] = [3.0, -2.0]
    mujoco.mj_forward(model, data)
    np.testing.assert_allclose(data.qfrc_actuator, [3.0, 0, -2.0, 0])


def test_parameters_reach_the_model():
    p = Params(M1=2.0, ks=50.0, lo=0.15, Fc2=0.3, Tc1=0.01, mu1=0.01, h=0.35, x_max=0.8, u_max=4.0)
    model = build_model(p)
    assert model.body("cart1").mass[0] == 2.0
    spring = _id(model, mujoco.mjtObj.mjOBJ_TENDON, "spring")
    assert model.tendon_stiffness[spring] == 50.0
    np.testing.assert_array_equal(model.tendon_lengthspring[spring], [0.15, 0.15])
    assert model.joint("x2").frictionloss[0] == 0.3
    assert model.joint("theta1").frictionloss[0] == 0.01
    assert model.joint("x1").damping[0] == 0.01
    np.testing.assert_allclose(model.site("A").pos, [0, 0, 0.35])
    np.testing.assert_allclose(model.joint("x2").range, [-0.8, 0.8])
    np.testing.assert_allclose(model.actuator("u1").ctrlrange, [-4, 4])


def test_rail_end_stops_act_only_outside_the_range(model):
    data = mujoco.MjData(model)
    for x, active in ((0.0, 0), (0.999, 0), (-0.999, 0), (1.001, 1), (-1.001, 1)):
        data.qpos[:] = [x, 0, 0, 0]
        mujoco.mj_forward(model, data)
        assert data.nefc == active, x


def test_every_element_is_named(model):
    kinds = {"body": model.nbody - 1, "geom": model.ngeom, "joint": model.njnt, "site": model.nsite,
             "camera": model.ncam, "light": model.nlight, "tendon": model.ntendon, "actuator": model.nu}
    for kind, n in kinds.items():
        for i in range(n):
            index = i + 1 if kind == "body" else i
            assert getattr(model, kind)(index).name, f"{kind} {index} has no name"
    assert {"fixed", "track"} <= {model.camera(i).name for i in range(model.ncam)}


def test_committed_xml_is_the_generated_one():
    assert model_path().read_text() == to_xml(), "models/pdip.xml is stale: run `pdip-mj export-model`"


def test_xml_loads_the_same_model_as_build_model(model):
    """Every number of the model loaded from models/pdip.xml equals build_model()'s, so q̈ does too (<= 1e-12)."""
    loaded = mujoco.MjModel.from_xml_path(str(model_path()))
    arrays = [name for name in dir(model) if not name.startswith("_")
              and isinstance(getattr(model, name), np.ndarray) and getattr(model, name).dtype.kind in "fiu"]
    assert len(arrays) > 100
    differing = [name for name in arrays if not np.array_equal(getattr(loaded, name), getattr(model, name))]
    assert differing == []
    data = {m: mujoco.MjData(m) for m in (model, loaded)}
    rng, worst = np.random.default_rng(0), 0.0
    for _ in range(50):
        q, qdot, u = rng.uniform(-0.5, 0.5, 4), rng.uniform(-2, 2, 4), rng.uniform(-5, 5, 2)
        qacc = []
        for m, d in data.items():
            d.qpos[:], d.qvel[:], d.ctrl[:] = q, qdot, u
            mujoco.mj_forward(m, d)
            qacc.append(d.qacc.copy())
        worst = max(worst, np.linalg.norm(qacc[1] - qacc[0]) / np.linalg.norm(qacc[0]))
    assert worst <= 1e-12  # measured: 0 (bit-equal); MuJoCo's own 6-digit XML is 2.2e-7 off


def test_pendulum_inertia_stays_valid_for_a_tiny_mass():
    """The rod's own-axis inertia is capped at J, so MuJoCo's triangle inequality holds even for m = 1e-9 kg."""
    tiny = build_model(Params(m1=1e-9))
    assert tiny.body("pole1").inertia[2] <= tiny.body("pole1").inertia[0]


def test_pendulums_turn_a_full_circle_clear_of_every_solid_part():
    """No joint limit on the hinges, and no geom in the way of a rod turning through 2π (the swing-up passes
    it through the horizontal and below the rails): the rod's least distance to every part of the rig but its
    own pivot pin stays positive at every angle, with the cart anywhere on its rail."""
    model = build_model()
    data = mujoco.MjData(model)
    hinges = [model.joint(name) for name in ("theta1", "theta2")]
    assert not any(model.jnt_limited[h.id] for h in hinges)
    rods = {j: model.geom(f"pole{j}").id for j in (1, 2)}
    others = [g for g in range(model.ngeom) if g not in rods.values()]
    closest = np.inf
    for x in (-0.95, 0.0, 0.95):
        for theta in np.linspace(0, 2 * np.pi, 73):
            data.qpos[:] = [x, theta, -x, -theta]
            mujoco.mj_forward(model, data)
            for j, rod in rods.items():
                for g in others:
                    if model.geom(g).name == f"axle{j}":
                        continue  # the pin the rod turns on
                    distance = mujoco.mj_geomDistance(model, data, rod, g, 1.0, None)
                    assert distance > 0, (x, theta, model.geom(g).name)
                    closest = min(closest, distance)
    assert closest > 0.005, closest  # measured: 0.013 m (the rod beside its cart box)
