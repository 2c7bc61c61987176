"""The realistic contact model (quadcal.model.contact): ground friction, foot pad, self-collision.

References the implementation does not share: the friction and pad values of models/a1.xml, MuJoCo's documented
constraint formulas (b = 2/(d_w τ), k = 1/(d_w² τ²) at dampratio 1) and bitmask rule, a sliding block's
displacement (F − μN) t² / (2m), and the foot geometry of the drive-the-legs-together experiment."""

from __future__ import annotations

import itertools

import mujoco
import numpy as np
import pytest

from quadcal.robot import LEG_NAMES, Command, StartPose
from quadcal.backends.mujoco_sim import MujocoBackend
from quadcal.errors import InputError
from quadcal.model.builder import MJCF_JOINT_NAMES, load_mujoco
from quadcal.model.contact import apply_contact_model
from quadcal.model.standing import standing_start

G_M_S2 = 9.81
MU = 0.65                      # below the floor's 1.0 and the foot's 0.8: MuJoCo's max-mixing alone would not give it
PAD_TIMECONST_S = 0.005
FOOT_TORSIONAL, FOOT_ROLLING = 0.02, 0.01  # models/a1.xml, class "foot": friction="0.8 0.02 0.01"
FOOT_MJCF_SLIDING = 0.8
FLOOR_SLIDING = 1.0                        # models/scene_flat.xml
SOLIMP_WIDTH_D = 0.95                      # MuJoCo's default solimp (0.9, 0.95, ...): d_w
FOOT_RADIUS_M = 0.02


@pytest.fixture(params=["a1", "a1_rw"])
def profile(request, a1_profile_file, a1_rw_profile_file):
    return (a1_profile_file if request.param == "a1" else a1_rw_profile_file).profile


@pytest.fixture
def rw(a1_rw_profile_file):
    return a1_rw_profile_file.profile


def _stand(profile) -> np.ndarray:
    return np.tile(profile.gains.stand_q_rad, 4)


def _standing(profile, **contact) -> MujocoBackend:
    """On flat ground, joints locked at the stand pose, settled 0.3 s; `contact` given: the contact model applied."""
    be = MujocoBackend(profile, start=standing_start(profile, clearance_m=0.002))
    if contact:
        apply_contact_model(be.model, **contact)
    be.lock_joints(_stand(profile))
    for _ in range(300):
        be.advance()
    return be


def _name(m, g) -> str:
    return mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)


def _foot_floor_contacts(be: MujocoBackend) -> list:
    m, d = be.model, be.data
    feet = {f"{leg}_foot_geom" for leg in LEG_NAMES}
    found = [c for c in d.contact[:d.ncon] if {_name(m, c.geom[0]), _name(m, c.geom[1])} & feet
             and "floor" in (_name(m, c.geom[0]), _name(m, c.geom[1]))]
    assert len(found) == 4
    return found


def _robot_robot_contacts(m, d) -> list[tuple[str, str]]:
    """Contacts whose two geoms are both on the robot (every scene geom here is on the world body)."""
    return [(_name(m, c.geom[0]), _name(m, c.geom[1])) for c in d.contact[:d.ncon]
            if m.geom_bodyid[c.geom[0]] != 0 and m.geom_bodyid[c.geom[1]] != 0]


# --- None keeps the MJCF ------------------------------------------------------------------------------------
def test_nothing_given_keeps_the_compiled_model(rw):
    fresh, edited = load_mujoco(rw), load_mujoco(rw)
    apply_contact_model(edited, ground_friction=None, foot_solref_timeconst_s=None, self_collision=False)
    for field in ("geom_friction", "geom_solref", "geom_solimp", "geom_priority", "geom_contype",
                  "geom_conaffinity", "body_contype", "body_conaffinity"):
        np.testing.assert_array_equal(getattr(edited, field), getattr(fresh, field), err_msg=field)


# --- ground friction ----------------------------------------------------------------------------------------
def test_every_foot_ground_contact_has_friction_mu(rw):
    untouched = _foot_floor_contacts(_standing(rw))
    assert all(c.friction[0] == FLOOR_SLIDING for c in untouched)  # MuJoCo's max(foot 0.8, floor 1.0)
    for c in _foot_floor_contacts(_standing(rw, ground_friction=MU, foot_solref_timeconst_s=None,
                                            self_collision=True)):
        np.testing.assert_array_equal(c.friction, [MU, MU, FOOT_TORSIONAL, FOOT_ROLLING, FOOT_ROLLING])


@pytest.mark.parametrize("mu, slides", [(0.5, True), (0.7, False)])
def test_horizontal_push_slides_the_robot_only_past_mu_n(rw, mu, slides):
    """F = 0.6 m g at ground level (no tipping moment) for 0.3 s: a robot on friction μ < 0.6 slides by
    (F − μ m g) t² / (2 m); at μ > 0.6 it holds."""
    be = _standing(rw, ground_friction=mu, foot_solref_timeconst_s=PAD_TIMECONST_S, self_collision=True)
    m, d = be.model, be.data
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    mass_kg = float(m.body_subtreemass[trunk])
    x0_m = float(d.subtree_com[trunk, 0])
    ground_in_trunk_m = np.array([0.0, 0.0, -float(d.xpos[trunk, 2])])
    be.apply_wrench("trunk", np.array([0.6 * mass_kg * G_M_S2, 0.0, 0.0]), np.zeros(3), ground_in_trunk_m)
    t_s = 0.3
    for _ in range(int(round(t_s / be.control_dt_s))):
        be.advance()
    dx_m = float(d.subtree_com[trunk, 0]) - x0_m
    if slides:
        expected_m = 0.5 * (0.6 - mu) * G_M_S2 * t_s ** 2  # 44 mm; μ ± 0.02 would move it by ± 20 %
        assert expected_m <= dx_m <= 1.2 * expected_m
    else:  # below a tenth of the 44 mm slide at μ = 0.5 (measured 2.5 mm: locked legs and contacts give a little)
        assert 0.0 <= dx_m < 0.1 * 0.5 * 0.1 * G_M_S2 * t_s ** 2


# --- foot pad -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("mu", [MU, None])
def test_foot_pad_time_constant_reaches_the_solver(rw, mu):
    be = _standing(rw, ground_friction=mu, foot_solref_timeconst_s=PAD_TIMECONST_S, self_collision=False)
    for c in _foot_floor_contacts(be):
        np.testing.assert_array_equal(c.solref, [PAD_TIMECONST_S, 1.0])
        k, b = be.data.efc_KBIP[c.efc_address, 0:2]  # the normal row of the contact
        assert b == pytest.approx(2.0 / (SOLIMP_WIDTH_D * PAD_TIMECONST_S), rel=1e-12)
        assert k == pytest.approx(1.0 / (SOLIMP_WIDTH_D * PAD_TIMECONST_S) ** 2, rel=1e-12)
        # the foot's own parameters govern its contacts: with no μ given that is its MJCF friction
        assert c.friction[0] == (MU if mu is not None else FOOT_MJCF_SLIDING)


def test_pad_time_constant_below_two_physics_steps_is_refused(rw):
    model = load_mujoco(rw)
    two_steps_s = 2.0 * model.opt.timestep
    with pytest.raises(InputError, match=r"^simulation\.contact\.foot_solref_timeconst_s: .*twice the physics step"):
        apply_contact_model(model, ground_friction=None, foot_solref_timeconst_s=0.9 * two_steps_s,
                            self_collision=False)
    apply_contact_model(model, ground_friction=None, foot_solref_timeconst_s=two_steps_s, self_collision=False)
    feet = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot_geom") for leg in LEG_NAMES]
    np.testing.assert_array_equal(model.geom_solref[feet], [[two_steps_s, 1.0]] * 4)


@pytest.mark.parametrize("mu", [-0.1, float("nan")])
def test_bad_ground_friction_is_refused(rw, mu):
    with pytest.raises(InputError, match=r"^simulation\.contact\.ground_friction_range: "):
        apply_contact_model(load_mujoco(rw), ground_friction=mu, foot_solref_timeconst_s=None, self_collision=False)


# --- self-collision -----------------------------------------------------------------------------------------
def _part(geom_name: str) -> str:
    """Which part of the robot a geom of models/a1.xml + wheel_module.xml belongs to, from its name."""
    if geom_name == "floor":
        return "world"
    if geom_name == "trunk_box":
        return "trunk"
    if geom_name[:2] in LEG_NAMES:
        return geom_name[:2]
    assert geom_name in ("rw_module_box", "roll_wheel_geom", "pitch_wheel_geom")
    return "module"


def _should_collide(a: str, b: str) -> bool:
    pa, pb = sorted((_part(a), _part(b)))
    if "world" in (pa, pb):
        return pa != pb                       # every robot geom (the wheels too) touches the ground
    if pa in LEG_NAMES or pb in LEG_NAMES:
        return pa != pb                       # a leg touches other legs, the trunk and the module, never itself
    return False                              # the module never touches the trunk it sits on


def test_collision_bits_follow_the_self_collision_table(rw):
    m = load_mujoco(rw)
    apply_contact_model(m, ground_friction=MU, foot_solref_timeconst_s=PAD_TIMECONST_S, self_collision=True)
    ct, ca = m.geom_contype, m.geom_conaffinity
    for a, b in itertools.combinations(range(m.ngeom), 2):
        collide = bool(ct[a] & ca[b] or ct[b] & ca[a])  # MuJoCo's bitmask rule
        assert collide == _should_collide(_name(m, a), _name(m, b)), (_name(m, a), _name(m, b))
    for body in range(m.nbody):  # the broadphase's body filter: the OR of the body's geoms
        geoms = m.geom_bodyid == body
        assert m.body_contype[body] == np.bitwise_or.reduce(ct[geoms], initial=0)
        assert m.body_conaffinity[body] == np.bitwise_or.reduce(ca[geoms], initial=0)


@pytest.mark.parametrize("pose", ["stand", "zero"])
def test_no_robot_contact_at_rest_poses(profile, pose):
    m = load_mujoco(profile)
    apply_contact_model(m, ground_friction=MU, foot_solref_timeconst_s=PAD_TIMECONST_S, self_collision=True)
    d = mujoco.MjData(m)
    qadr = [m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n)] for n in MJCF_JOINT_NAMES]
    d.qpos[0:7] = (0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0)  # in the air
    d.qpos[qadr] = _stand(profile) if pose == "stand" else np.zeros(12)
    mujoco.mj_forward(m, d)
    assert _robot_robot_contacts(m, d) == []


def test_no_robot_contact_while_standing(profile):
    be = MujocoBackend(profile, start=standing_start(profile, clearance_m=0.002))
    apply_contact_model(be.model, ground_friction=MU, foot_solref_timeconst_s=PAD_TIMECONST_S, self_collision=True)
    be.lock_joints(_stand(profile))
    for _ in range(500):
        be.advance()
        assert _robot_robot_contacts(be.model, be.data) == []
    truth = be.truth()
    assert truth.foot_contact.all() and not truth.non_foot_contact


def _drive_front_hips_together(profile, self_collision: bool) -> dict[str, float]:
    """Weightless robot in the air at the stand pose; the PD servo drives the FR hip to +0.8 rad and the FL hip
    to −0.8 rad (its limits), which swings each front foot under the body, past the other one's track
    (at 0.8 rad a foot is ≈ 0.09 m across the midline). Returns the extremes over 1 s of: the lateral order of the
    feet in the trunk frame, y_FR − y_FL (negative: FR still on the right), their centre distance, the number of
    robot–robot contacts, and whether the backend ever reported a foot or non-foot contact."""
    q = _stand(profile)
    be = MujocoBackend(profile, start=StartPose((0.0, 0.0, 1.0), (0.0, 0.0, 0.0), tuple(q)))
    apply_contact_model(be.model, ground_friction=MU, foot_solref_timeconst_s=PAD_TIMECONST_S,
                        self_collision=self_collision)
    m, d = be.model, be.data
    m.opt.gravity[:] = 0.0
    q_des = q.copy()
    q_des[0], q_des[3] = 0.8, -0.8
    be.write_command(Command.joint_pd(q_des, profile.gains.joint_kp_nm_per_rad, profile.gains.joint_kd_nm_s_per_rad,
                                      be.n_wheels))
    trunk = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "trunk")
    fr, fl = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"{leg}_foot") for leg in ("FR", "FL"))
    out = {"max_order_m": -np.inf, "final_order_m": 0.0, "min_distance_m": np.inf, "robot_contacts": 0,
           "reported_contact": False}
    for _ in range(1000):
        be.advance()
        rot = d.xmat[trunk].reshape(3, 3)
        order_m = float(rot[:, 1] @ (d.xpos[fr] - d.xpos[fl]))
        out["max_order_m"] = max(out["max_order_m"], order_m)
        out["final_order_m"] = order_m
        out["min_distance_m"] = min(out["min_distance_m"], float(np.linalg.norm(d.xpos[fr] - d.xpos[fl])))
        out["robot_contacts"] += len(_robot_robot_contacts(m, d))
        truth = be.truth()
        out["reported_contact"] |= bool(truth.foot_contact.any() or truth.non_foot_contact)
    return out


def test_front_legs_driven_into_each_other_collide(profile):
    run = _drive_front_hips_together(profile, self_collision=True)
    assert run["robot_contacts"] > 0
    assert run["max_order_m"] < 0.0                                   # FR foot never crosses to FL's side
    assert run["min_distance_m"] >= 2 * FOOT_RADIUS_M - 0.010         # at most 10 mm into each other (measured 9)
    assert not run["reported_contact"]                                # leg–leg is not ground contact


def test_front_legs_pass_through_each_other_without_self_collision(profile):
    run = _drive_front_hips_together(profile, self_collision=False)
    assert run["robot_contacts"] == 0
    assert run["final_order_m"] > 0.1                                 # the feet swapped sides
