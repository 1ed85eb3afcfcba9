"""Tests: the world, the reward terms, and the hand-written pieces of both stages.

    python -m pytest -q test_smoke.py       # a few minutes on two cores
"""
import contextlib
import dataclasses
import json
import math
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET

import numpy as np
import pytest

import common
import go1_env
import rewards
from go1_env import HOME_Q, JOINT_NAMES, OBS_DIM, Go1Env
from springs import SpringParams, Springs

HERE = os.path.dirname(os.path.abspath(__file__))
PY = sys.executable


def run_script(*args, timeout=240):
    return subprocess.run(_command(*args), cwd=HERE, capture_output=True, text=True, timeout=timeout)


def _command(script, *args):
    args = [str(a) for a in args]
    return [PY, script, *(_cli(script, args) if script in ("ars.py", "ppo.py") else args)]


def _cli(script, argv):
    """The learners take a recipe's settings as --set KEY=VALUE,...; the tests write them as flags
    (--n-directions 2, --bc-select, --no-critic-privileged, --lr=1e-3) and this turns those into --set."""
    import ars
    import ppo
    module = {"ars.py": ars, "ppo.py": ppo}[script]
    known = module.DEFAULTS | module.RECIPES["jump_in_place"]
    out, changes, argv, i = [], [], [str(a) for a in argv], 0
    while i < len(argv):
        word, value = argv[i].partition("=")[::2] if argv[i].startswith("--") else (argv[i], "")
        name = word[2:].replace("-", "_")
        negated = name.startswith("no_") and isinstance(known.get(name[3:]), bool)
        key = name[3:] if negated else name
        if word == "--set":  # the test's own --set joins the others
            changes.append(value or argv[i + 1])
            i += 0 if value else 1
        elif not word.startswith("--") or key in module.FLAGS or key not in known:
            out.append(argv[i])
        elif isinstance(known[key], bool):
            changes.append(f"{key}={'false' if negated else 'true'}")
        else:
            if not value:
                i += 1
                value = argv[i]
            changes.append(f"{key}={value}")
        i += 1
    return out + (["--set", ",".join(changes)] if changes else [])


# --- robot model ----------------------------------------------------------------------------------
def total_mass(env):
    """The robot's mass [kg], a payload included (it is one of the robot's links)."""
    p = env.p
    return sum(p.getDynamicsInfo(env.robot_id, link)[0] for link in range(-1, p.getNumJoints(env.robot_id)))


def test_urdf_joints_and_mass():
    env = Go1Env("jump_in_place", obs_noise=False)
    p = env.p
    revolute = [p.getJointInfo(env.robot_id, j)[1].decode() for j in range(p.getNumJoints(env.robot_id))
                if p.getJointInfo(env.robot_id, j)[2] == 0]  # JOINT_REVOLUTE
    assert revolute == list(JOINT_NAMES)
    assert [n[:2] for n in revolute[::3]] == ["FR", "FL", "RR", "RL"]
    assert total_mass(env) == pytest.approx(12.013, abs=2e-3)
    env.close()


def test_urdf_has_no_meshes():
    tree = ET.parse(go1_env.URDF_PATH)
    assert not tree.findall(".//mesh")
    assert len(tree.findall(".//joint[@type='revolute']")) == 12


# --- standing -------------------------------------------------------------------------------------
@pytest.mark.parametrize("springs", [True, False])
def test_reset_height_and_homing_holds(springs):
    env = Go1Env("jump_in_place", springs=springs, obs_noise=False)
    obs, info = env.reset()
    assert 0.30 <= info["pos"][2] <= 0.34
    for _ in range(200):  # 2 s
        obs, r, terminated, truncated, info = env.step(env.home_action)
        assert not terminated, info.get("reason")
        assert abs(info["pitch"]) < 0.05
    assert 0.30 <= info["pos"][2] <= 0.34
    env.close()


# --- springs --------------------------------------------------------------------------------------
def test_spring_torques_by_hand():
    # the constants come from SpringParams, so a changed default changes what is expected
    P = SpringParams()
    s = Springs(P)
    q0_t, q0_c = P.q0_thigh, P.q0_calf
    # thigh compressed (q > q0): -k_thigh (q - q0) - c qdot
    q = np.tile([0.0, q0_t + 0.2, q0_c], 4)
    qd = np.tile([0.0, 1.0, 0.0], 4)
    tau = np.asarray(s.torque(q, qd))
    assert tau[1] == pytest.approx(-P.k_thigh * 0.2 - P.c * 1.0)
    # thigh extended (q < q0): no spring
    q[1] = q0_t - 0.2
    assert np.asarray(s.torque(q, qd))[1] == 0.0
    # calf compressed (q < q0): -k_calf (q - q0) - c qdot
    q = np.tile([0.0, q0_t, q0_c - 0.4], 4)
    qd = np.tile([0.0, 0.0, -2.0], 4)
    tau = np.asarray(s.torque(q, qd))
    assert tau[2] == pytest.approx(P.k_calf * 0.4 + P.c * 2.0)
    q[2] = q0_c + 0.1  # calf extended past rest: no spring
    assert np.asarray(s.torque(q, qd))[2] == 0.0
    # homing preload: the calf at -pi/2 is 0.3 rad past its rest angle (+9 N m with k_calf 30); thigh at rest
    tau = np.asarray(s.torque(HOME_Q, np.zeros(12)))
    assert tau[2::3] == pytest.approx([P.k_calf * (q0_c - HOME_Q[2])] * 4)
    assert tau[1::3] == pytest.approx([0.0] * 4)
    assert tau[0::3] == pytest.approx([0.0] * 4)


def test_spring_scaling_and_hip_option():
    P = SpringParams(k_hip=20.0)
    s = Springs(P.scaled(k_scale=1.3, c_scale=0.7))
    q = np.tile([0.1, P.q0_thigh, -math.pi / 2], 4)
    tau = np.asarray(s.torque(q, np.zeros(12)))
    assert tau[0] == pytest.approx(-P.k_hip * 1.3 * 0.1)
    assert tau[2] == pytest.approx(P.k_calf * 1.3 * (P.q0_calf + math.pi / 2))


# --- action and observation ---------------------------------------------------------------------
@pytest.mark.parametrize("springs", [True, False])
def test_action_mapping(springs):
    env = Go1Env("jump_in_place", springs=springs, obs_noise=False)
    lo = env.action_to_joints(-np.ones(6))
    hi = env.action_to_joints(np.ones(6))
    calf_lo = -2.5 if springs else -2.12
    assert lo[:3] == pytest.approx([-0.2, math.pi / 4 - 0.5, calf_lo])
    assert hi[:3] == pytest.approx([0.2, math.pi / 4 + 0.5, -0.95])
    assert env.action_to_joints(env.home_action) == pytest.approx(HOME_Q)
    assert env.home_action == pytest.approx([0, 0, 0.199, 0, 0, 0.199] if springs else
                                            [0, 0, -0.061, 0, 0, -0.061], abs=1e-3)
    q = env.action_to_joints(np.array([0.5, -0.3, 0.2, -0.7, 0.4, -0.1]))
    assert q[3] == pytest.approx(-q[0]) and q[9] == pytest.approx(-q[6])  # left hip mirrored
    assert q[4:6] == pytest.approx(q[1:3]) and q[10:12] == pytest.approx(q[7:9])
    env.close()


def test_backflip_rear_thigh_bound():
    env = Go1Env("backflip", obs_noise=False)
    assert env.action_to_joints(np.ones(6))[7] == pytest.approx(math.pi / 2)
    assert env.action_to_joints(np.ones(6))[1] == pytest.approx(math.pi / 4 + 0.5)
    env.close()


def test_observation_layout_and_averaging():
    q12 = np.array([0.1, 0.8, -1.5, -0.1, 0.6, -1.7, 0.2, 0.9, -1.4, -0.2, 0.7, -1.6])
    assert go1_env.symmetric(q12) == pytest.approx([0.1, 0.7, -1.6, 0.2, 0.8, -1.5])
    for flag, dim in ((False, 15), (True, 16)):
        env = Go1Env("jump_in_place", obs_noise=False, flight_flag=flag)
        obs, info = env.reset()
        assert env.obs_dim == dim and obs.shape == (dim,)
        assert obs[go1_env.OBS_H] == pytest.approx(info["pos"][2])
        assert obs[go1_env.OBS_Q] == pytest.approx(go1_env.symmetric(env._q))  # the settled joint angles
        assert obs[go1_env.OBS_Q] == pytest.approx(go1_env.symmetric(HOME_Q), abs=0.2)  # near the homing pose
        if flag:
            assert obs[go1_env.OBS_FLIGHT] == 0.0
        env.close()


def test_flight_flag_latches_at_take_off_for_single_jumps():
    """b is 0 while crouching, turns 1 at take-off and stays 1 after landing (jumps);
    for the pronk it follows the feet."""
    crouch = np.array([0.0, 1.0, -1.0, 0.0, 1.0, -1.0])
    extend = np.array([0.0, -1.0, 1.0, 0.0, -1.0, 1.0])
    for task in ("jump_in_place", "pronk"):
        env = Go1Env(task, obs_noise=False, flight_flag=True)
        env.reset()
        flags, airborne = [], []
        for k in range(150):
            a = crouch if k < 50 else extend if k < 75 else env.home_action
            obs, _, term, trunc, info = env.step(a)
            flags.append(obs[go1_env.OBS_FLIGHT])
            airborne.append(info["feet_in_contact"] == 0)
        env.close()
        assert any(airborne) and not all(airborne[75:])  # it flies and lands
        if task == "pronk":
            assert flags == [float(x) for x in airborne]
        else:  # the fast crouch lifts the feet for a moment, but that is no take-off
            assert not any(flags[:50]) and any(airborne[:50])
            assert all(flags[flags.index(1.0):])


def test_observation_noise_is_seeded():
    def trace(seed):
        env = Go1Env("jump_in_place", seed=seed)
        rows = [env.reset()[0]]
        for k in range(20):
            rows.append(env.step(np.sin(0.1 * k) * np.ones(6))[0])
        env.close()
        return np.array(rows)
    a, b, c = trace(3), trace(3), trace(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_reset_is_deterministic():
    env = Go1Env("jump_in_place", obs_noise=False)
    runs = []
    for _ in range(2):
        env.reset()
        runs.append([env.step(np.full(6, 0.5))[0] for _ in range(30)])
    assert np.array_equal(np.array(runs[0]), np.array(runs[1]))
    env.close()


@pytest.mark.parametrize("line, name", [("jump_in_place_springs", "eval_stage1"), ("jump_forward_rigid", "eval_stage2"),
                                        ("pronk_springs", "eval_stage2"), ("backflip_springs", "eval_stage2"),
                                        ("jump_in_place_springs_rand", "eval_stage2_rand")])
def test_committed_policies_replay_their_evaluations_to_the_last_bit(line, name):
    """The simulation, the controllers and the rewards are the same to the last bit as when the committed runs were
    evaluated (a change that moves any float, e.g. to speed up the env, shows here): the first two episodes again."""
    import evaluate
    saved = json.load(open(os.path.join(HERE, "results", line, "seed1", name + ".json")))
    stage = "stage1" if "stage1" in name else "stage2"
    again = evaluate.evaluate(os.path.join(HERE, "results", line, "seed1", stage + ".npz"), 2, saved["seed"],
                              randomize=saved["randomize"])
    assert json.loads(json.dumps(again["episodes"])) == saved["episodes"][:2]


# --- termination ----------------------------------------------------------------------------------
def test_termination_on_back():
    env = Go1Env("jump_in_place", obs_noise=False)
    env.reset()
    p = env.p
    p.resetBasePositionAndOrientation(env.robot_id, [0, 0, 0.3], p.getQuaternionFromEuler([math.pi, 0, 0]))
    for _ in range(100):
        obs, r, terminated, truncated, info = env.step(env.home_action)
        if terminated:
            break
    assert terminated and not truncated
    assert info["reason"]
    assert info["metrics"]["success"] is False
    env.reset()  # a new episode is not terminated, whatever the last one did
    assert env.terminated is False and env.episode_metrics()["steps"] == 0
    env.close()


def test_termination_on_tilt_but_not_for_backflip():
    for task, expect in (("jump_in_place", True), ("backflip", False)):
        env = Go1Env(task, obs_noise=False)
        env.reset()
        p = env.p
        pos, _ = p.getBasePositionAndOrientation(env.robot_id)
        p.resetBasePositionAndOrientation(env.robot_id, [0, 0, 1.0], p.getQuaternionFromEuler([0, 0.7, 0]))
        obs, r, terminated, truncated, info = env.step(env.home_action)
        assert terminated == expect, info.get("reason")
        if expect:
            assert "tilt" in info["reason"]
        env.close()


@pytest.mark.parametrize("task", ["jump_in_place", "jump_forward", "pronk"])
def test_time_limit_is_truncation_and_standing_is_no_jump(task):
    env = Go1Env(task, obs_noise=False)
    env.reset()
    assert env.episode_metrics()["success"] is (task == "pronk")  # nothing has happened yet
    for k in range(env.max_steps):
        obs, r, terminated, truncated, info = env.step(env.home_action)
        assert not terminated
    assert truncated and info["reason"] == "time limit" and env.max_steps == (600 if task == "pronk" else 300)
    m = info["metrics"]
    assert m["jumps"] == 0 and m["max_height"] < 0.35
    # standing still for the whole episode is no jump, so no success; the pronk keeps its own rule
    assert m["success"] is (task == "pronk")
    env.close()


# --- bad input ----------------------------------------------------------------------------------
def test_bad_task_and_actions():
    with pytest.raises(ValueError, match="unknown task"):
        Go1Env("moonwalk")
    env = Go1Env("jump_in_place")
    env.reset()
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(5))
    with pytest.raises(ValueError, match="finite"):
        env.step(np.array([0, 0, np.nan, 0, 0, 0]))
    env.close()


# --- pitch ----------------------------------------------------------------------------------------
def test_pitch_unwrap_through_pi():
    angles = np.linspace(0, -2 * math.pi - 0.5, 200)  # a back-flip's rotation
    u = 0.0
    for a in angles:
        wrapped = math.atan2(math.sin(a), math.cos(a))
        u = go1_env.unwrap(u, wrapped)
    assert u == pytest.approx(angles[-1])
    q = (0.0, math.sin(-0.3 / 2), 0.0, math.cos(-0.3 / 2))  # 0.3 rad about -y: nose up
    assert go1_env.pitch_from_quaternion(*q) == pytest.approx(-0.3)
    q = (0.0, math.sin(2.0 / 2), 0.0, math.cos(2.0 / 2))  # past pi/2: no fold
    assert go1_env.pitch_from_quaternion(*q) == pytest.approx(2.0)


# --- open-loop jump: the world's sanity figures ----------------------------------------------------
def test_open_loop_jump_heights():
    m_rigid, _ = go1_env.open_loop_jump(springs=False)
    m_spring, _ = go1_env.open_loop_jump(springs=True)
    assert 0.85 < m_rigid["max_height"] < 1.1
    assert 1.1 < m_spring["max_height"] < 1.35
    assert m_spring["jumps"] >= 1 and m_spring["landing_force"] > 200


# --- rewards (the paper's Eqs. (3)-(17) with Tables III and IV) -----------------------------------------
def test_kernels_and_normalise():
    assert rewards.kernel(-2.0, 0.5, 0.3) == pytest.approx(0.5 * math.exp(-0.6))
    assert rewards.gauss_kernel(0.15, 0.3, 0.0225) == pytest.approx(0.3 * math.exp(-1))
    assert rewards.normalise(1.2, 0.9) == 1.0 and rewards.normalise(-0.1, 0.9) == 0.0
    assert rewards.normalise(0.45, 0.9) == pytest.approx(0.5)


def test_stage1_jump_in_place_by_hand():
    total, terms = rewards.stage1_reward("jump_in_place", rise=0.45, theta_bar=0.1, drift=0.2,
                                         forward=0.2, early=False)
    h_n = 0.5
    r_end = (0.3 * math.exp(-0.01 / 0.0225) + 0.05 * math.exp(-0.04 / 0.05) + 0.7) * h_n
    assert terms["r_end"] == pytest.approx(r_end)
    assert terms["r_bonus"] == pytest.approx(0.1 * h_n)
    assert total == pytest.approx(r_end + 0.1 * h_n)
    _, terms = rewards.stage1_reward("jump_in_place", 0.45, 0.1, 0.2, 0.2, early=True)
    assert terms["r_bonus"] == pytest.approx(-(0.08 + 0.064 * h_n))


def test_stage1_jump_forward_by_hand():
    total, terms = rewards.stage1_reward("jump_forward", rise=0.15, theta_bar=0.2, drift=0.65,
                                         forward=0.65, early=False)
    h_n, d_n = 0.5, 0.5
    r_end = (0.25 * math.exp(-0.04 / 0.0225) + 0.5 * d_n + 0.25) * h_n  # c_h = 0.25, not 25
    assert terms["r_end"] == pytest.approx(r_end)
    assert terms["r_bonus"] == pytest.approx(0.1 * (h_n + d_n))
    _, terms = rewards.stage1_reward("jump_forward", 0.15, 0.2, 0.65, 0.65, early=True)
    assert terms["r_bonus"] == pytest.approx(-(0.08 + 0.096 * (h_n + d_n)))


def test_stage2_terms_by_hand():
    c = rewards.STAGE2["jump_in_place"]
    assert rewards.r_h(0.8, c) == pytest.approx(0.05 * 0.8)  # a_h, h_min changed from Table IV
    assert rewards.r_h(0.2, c) == 0.0 and rewards.r_h(1.4, c) == 0.0
    assert rewards.r_h(0.33, c) == 0.0 and rewards.r_h(0.40, c) == 0.0  # standing earns no height
    assert rewards.r_c(900.0, c) == pytest.approx(-1.5e-4 * 900)
    assert rewards.r_c(700.0, c) == 0.0
    # a_d, b_d changed, paid once at the touchdown and scaled by the jump's height over h_min
    assert rewards.r_d_jip(0.05, 1.2, c) == pytest.approx(3.0 * math.exp(-5 * 0.05) * (1.2 - 0.45) / (1.3 - 0.45))
    assert rewards.r_d_jip(0.0, 0.40, c) == 0.0 and rewards.r_d_jip(None, 1.2, c) == 0.0  # a hop; no touchdown
    dtau = np.array([3.0, 4.0, 0, 0, 0, 0])
    assert rewards.r_s(dtau, c) == pytest.approx(3e-3 * math.exp(-0.1 * 5.0))
    assert rewards.r_theta(-0.1, c) == pytest.approx(4.2e-3 * math.exp(-2.6))

    def r_bonus(task, early, h_bar, d_bar=0.0):  # Eq. (12), on the last step
        terms = rewards.stage2_reward(task, 0.5, 0.0, None, 0.0, np.zeros(6), 0.0, True, early, h_bar, d_bar)[1]
        return terms["r_bonus"]
    assert r_bonus("jump_in_place", True, 1.1) == pytest.approx(-0.25 * 1.1)
    assert r_bonus("jump_in_place", False, 1.1) == 0.0
    cf = rewards.STAGE2["jump_forward"]
    assert rewards.r_d_jf(0.7, cf) == pytest.approx(3.0 * 0.7) and rewards.r_d_jf(None, cf) == 0.0
    assert rewards.r_d_jf(2.5, cf) == pytest.approx(3.0 * 2.0)  # d_max 2.0, changed from Table IV's 1.3
    assert rewards.r_h(0.40, cf) == 0.0 and rewards.r_h(0.8, cf) == pytest.approx(0.02 * 0.8)  # h_min 0.45, a_h 0.02
    assert r_bonus("jump_forward", False, 1.0, 1.2) == pytest.approx(0.025 * 2.2)
    assert r_bonus("jump_forward", True, 1.0, 1.2) == 0.0
    total, terms = rewards.stage2_reward("jump_forward", h=0.5, f=900.0, drift=0.3, forward=0.3,
                                         delta_tau=np.zeros(6), theta=0.0, done=True, early=False,
                                         h_bar=1.0, d_bar=1.2)
    assert set(terms) == {"r_h", "r_c", "r_d", "r_s", "r_theta", "r_bonus"}
    assert total == pytest.approx(sum(terms.values()))
    assert terms["r_c"] == pytest.approx(-1.2e-4 * 900)


def test_env_stage1_reward_is_sparse():
    env = Go1Env("jump_in_place", obs_noise=False)
    env.reset()
    for k in range(env.max_steps):
        _, r, terminated, truncated, info = env.step(env.home_action)
        if not (terminated or truncated):
            assert r == 0.0
    assert truncated and r == pytest.approx(sum(info["terms"].values()))
    env.close()


# --- speed (a loose floor; NOTES.md has the measured figures) ------------------------------------
def test_env_is_fast_enough():
    env = Go1Env("jump_in_place")
    env.reset()
    import time
    t0 = time.perf_counter()
    for _ in range(300):
        env.step(env.home_action)
    rate = 300 / (time.perf_counter() - t0)
    t0 = time.perf_counter()
    for _ in range(50):
        env.reset()
    reset_ms = (time.perf_counter() - t0) / 50 * 1e3
    env.close()
    assert rate > 500, f"{rate:.0f} policy steps/s"
    assert reset_ms < 20.0


# --- stage 1: ARS ---------------------------------------------------------------------------------
import ars  # noqa: E402


def test_ars_update_against_loop():
    rng = np.random.default_rng(0)
    N, P, b, alpha = 8, 5, 3, 0.03
    theta, deltas = rng.normal(size=P), rng.normal(size=(N, P))
    r_plus, r_minus = rng.normal(size=N), rng.normal(size=N)
    new, top = ars.ars_update(theta, deltas, r_plus, r_minus, b, alpha)
    # slow reference: sort by hand, sum in a loop
    order = sorted(range(N), key=lambda k: -max(r_plus[k], r_minus[k]))[:b]
    used = [r_plus[k] for k in order] + [r_minus[k] for k in order]
    mu = sum(used) / len(used)
    sigma = math.sqrt(sum((u - mu) ** 2 for u in used) / len(used))
    step = np.zeros(P)
    for k in order:
        step += (r_plus[k] - r_minus[k]) * deltas[k]
    assert sorted(top.tolist()) == sorted(order)
    assert new == pytest.approx(theta + alpha / (b * sigma) * step)


def test_normalizer_against_numpy():
    rng = np.random.default_rng(1)
    data = rng.normal(3.0, 2.0, size=(500, OBS_DIM))
    norm = ars.Normalizer(OBS_DIM)
    for chunk in np.array_split(data, 7):
        norm.update(len(chunk), chunk.sum(0), (chunk ** 2).sum(0))
    assert norm.mean == pytest.approx(data.mean(0))
    assert norm.std == pytest.approx(data.std(0))
    assert ars.Normalizer(3).std == pytest.approx(np.ones(3))  # before any data: identity


def test_butterworth_step_response():
    f = go1_env.LowPassFilter(np.zeros(1))
    b, a = go1_env.BUTTER_B, go1_env.BUTTER_A
    ys = [f(np.ones(1))[0] for _ in range(200)]
    # direct recursion with the coefficients, zero history, unit step
    x_h, y_h, ref = [0.0, 0.0], [0.0, 0.0], []
    for _ in range(200):
        y = b[0] + b[1] * x_h[0] + b[2] * x_h[1] - a[1] * y_h[0] - a[2] * y_h[1]
        x_h, y_h = [1.0, x_h[0]], [y, y_h[0]]
        ref.append(y)
    assert ys == pytest.approx(ref)
    assert ys[0] == pytest.approx(b[0])
    assert ys[-1] == pytest.approx(1.0, abs=1e-3)  # unit DC gain
    assert sum(b) / sum(a) == pytest.approx(1.0, abs=1e-5)
    g = go1_env.LowPassFilter(np.full(2, 0.3))  # history started at the homing action
    assert g(np.full(2, 0.3)) == pytest.approx([0.3, 0.3], abs=1e-5)


def test_behaviour_selector_phases():
    """The selector's guards (Sec. II-C) on hand-made states, for the jumps, pronk and back-flip."""
    home = np.array([0, 0, 0.199, 0, 0, 0.199])
    params = {"W": np.zeros((6, OBS_DIM)), "b": np.full(6, 0.5),
              "obs_mean": np.zeros(OBS_DIM), "obs_std": np.ones(OBS_DIM)}
    obs = np.zeros(OBS_DIM)
    stand = {"vel": (0, 0, 0.0), "feet_in_contact": 4, "pitch_unwrapped": 0.0, "pitch0": 0.0}
    shuffle = {"vel": (0, 0, 0.3), "feet_in_contact": 0, "pitch_unwrapped": 0.0, "pitch0": 0.0}  # slow: no flight
    rising = {"vel": (0, 0, 2.0), "feet_in_contact": 0, "pitch_unwrapped": 0.0, "pitch0": 0.0}
    falling = {"vel": (0, 0, -1.0), "feet_in_contact": 0, "pitch_unwrapped": 0.0, "pitch0": 0.0}
    touch = {"vel": (0, 0, -1.0), "feet_in_contact": 2, "pitch_unwrapped": 0.0, "pitch0": 0.0}

    ctrl = go1_env.Stage1Controller(params, home, "jump_in_place")
    a, landing = ctrl.act(obs, stand)
    assert ctrl.phase == "takeoff" and not landing
    assert a == pytest.approx(go1_env.LowPassFilter(home)(np.full(6, 0.5)))  # filtered policy
    ctrl.act(obs, shuffle)
    assert ctrl.phase == "takeoff"
    a, landing = ctrl.act(obs, rising)
    assert ctrl.phase == "flight" and a == pytest.approx(home) and not landing
    a, landing = ctrl.act(obs, touch)
    assert ctrl.phase == "landing" and a == pytest.approx(home) and landing
    ctrl.act(obs, rising)
    assert ctrl.phase == "landing"  # single jump: landing to the end

    pronk = go1_env.Stage1Controller(params, home, "pronk")
    for _ in range(5):
        last, _ = pronk.act(obs, stand)
    a, _ = pronk.act(obs, rising)
    assert pronk.phase == "flight" and a == pytest.approx(last)  # holds the last take-off action
    a, _ = pronk.act(obs, falling)
    assert a == pytest.approx(home)  # past the apex: homing pose
    pronk.act(obs, touch)
    assert pronk.phase == "takeoff"  # touchdown hands back to the policy

    flip = go1_env.Stage1Controller(params, home, "backflip")
    flip.act(obs, stand)
    a, _ = flip.act(obs, rising)
    assert a == pytest.approx(go1_env.BACKFLIP_TUCK)
    early = dict(rising, pitch_unwrapped=-(go1_env.BACKFLIP_TUCK_UNTIL - 0.05))
    a, _ = flip.act(obs, early)
    assert a == pytest.approx(go1_env.BACKFLIP_TUCK)  # still tucked just short of the bound
    turned = dict(rising, pitch_unwrapped=-2.0)  # 2 rad backwards, past the bound
    a, landing = flip.act(obs, turned)
    assert a == pytest.approx(home) and not landing

    # the exercises' settings: no filter (the policy's own action), no selector (the policy acts in the air too)
    raw = go1_env.Stage1Controller(params, home, "jump_in_place", low_pass=False)
    assert raw.act(obs, stand)[0] == pytest.approx(np.full(6, 0.5))
    alone, f = go1_env.Stage1Controller(params, home, "jump_in_place", selector=False), go1_env.LowPassFilter(home)
    for info in (stand, rising, touch, rising):
        a, landing = alone.act(obs, info)
        assert not landing and a == pytest.approx(f(np.full(6, 0.5)))


def _ars_args(tmp_path, *extra):
    return ["ars.py", "--task", "jump_in_place", "--robot", "springs", "--restarts", "1", "--n-directions", "2",
            "--n-top", "1", "--max-env-steps", "1", "--workers", "2", "--select-episodes", "2",
            "--run-dir", str(tmp_path), *extra]


def _progress(run_dir):
    import csv
    with open(os.path.join(run_dir, "progress.csv")) as f:
        return list(csv.DictReader(f))


def test_ars_end_to_end_and_resume(tmp_path):
    a = tmp_path / "a"
    out = run_script(*_ars_args(a, "--max-env-steps", "1201"))
    assert out.returncode == 0, out.stderr
    rows = _progress(a)
    assert len(rows) == 2  # iteration 1 of 4 episodes has at most 1200 steps: 1201 needs two
    params, meta = go1_env.load_policy(str(a / "policy.npz"), task="jump_in_place", robot="springs")
    assert params["W"].shape == (6, OBS_DIM) and meta["config"]["n_directions"] == 2
    saved = json.load(open(a / "config.json"))  # with the reward constants it trained on
    assert saved["task"] == "jump_in_place" and saved["rewards"] == rewards.STAGE1["jump_in_place"]
    # an existing run folder is not overwritten
    again = run_script(*_ars_args(a))
    assert again.returncode == 2 and "exists" in again.stderr and "Traceback" not in again.stderr


def test_ars_with_a_hidden_layer_saves_and_runs_its_network(tmp_path):
    # the exercise of Sec. IV-B: W0, b0, W1, b1 in the policy file, the first layer drawn, the rest from zero
    out = run_script(*_ars_args(tmp_path / "m", "--max-env-steps", "1201", "--hidden", "8"))
    assert out.returncode == 0, out.stderr
    params, meta = go1_env.load_policy(str(tmp_path / "m" / "policy.npz"), stage=1)
    assert {k: params[k].shape for k in ("W0", "b0", "W1", "b1")} == {"W0": (8, OBS_DIM), "b0": (8,), "W1": (6, 8),
                                                                      "b1": (6,)}
    assert "W" not in params and meta["kind"] == "mlp" and meta["config"]["hidden"] == 8
    assert np.std(params["W0"]) > 0.1  # drawn, not zero
    obs = np.linspace(-1.0, 1.0, OBS_DIM)
    s = (obs - params["obs_mean"]) / params["obs_std"]
    want = np.clip(params["W1"] @ np.tanh(params["W0"] @ s + params["b0"]) + params["b1"], -1.0, 1.0)
    assert go1_env.stage1_action(params, obs) == pytest.approx(want)
    import evaluate
    assert evaluate.evaluate(str(tmp_path / "m" / "policy.npz"), 1)["summary"]["max_height"]["mean"] > 0.2
    # a hidden-layer file without its second layer is refused, not run
    go1_env.save_policy(str(tmp_path / "cut.npz"), {k: v for k, v in params.items() if k != "W1"}, 1,
                        meta["task"], meta["robot"], meta["config"])
    with pytest.raises(go1_env.PolicyFileError, match="not a policy file of this project"):
        go1_env.load_policy(str(tmp_path / "cut.npz"))


@pytest.mark.parametrize("flags, message", [
    (["--task", "moonwalk"], "unknown task"),
    (["--robot", "soft"], "unknown robot"),
    (["--n-top", "5"], "cannot exceed"),
    (["--step-size", "0"], "must be positive"),
    (["--max-env-steps", "-3"], "must be positive"),
    (["--workers", "-1"], "workers must be zero or positive"),
    (["--set", "n_directionz=2"], "KEY a recipe setting"),
    (["--set", "n_directions=two"], "takes a whole number"),
    (["--set", "n_directions=2.5"], "takes a whole number"),
    (["--set", "n_top=inf"], "takes a whole number"),
    (["--set", "seed=3"], "seed is a flag of its own, --seed"),
    (["--set", "step_size"], "KEY=VALUE"),
    (["--set", "restarts=20"], "restarts x restart_frac = 20 x"),
    (["--seed", "x"], "invalid int value"),  # argparse's own errors are one line too
    (["--n-top", "1", "--max-env-steps", "1", "--no-such-flag"], "unrecognized arguments"),
])
def test_ars_bad_input(tmp_path, flags, message):
    out = run_script(*_ars_args(tmp_path / "x"), *flags)
    assert out.returncode == 2
    assert message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_evaluate_bad_files(tmp_path):
    missing = run_script("evaluate.py", str(tmp_path / "none.npz"))
    assert missing.returncode == 2 and "does not exist" in missing.stderr
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"not a policy")
    out = run_script("evaluate.py", str(junk))
    assert out.returncode == 2 and "not a readable" in out.stderr and "Traceback" not in out.stderr
    foreign = tmp_path / "foreign.npz"
    np.savez(foreign, W=np.zeros((6, 15)))
    out = run_script("evaluate.py", str(foreign))
    assert out.returncode == 2 and "Traceback" not in out.stderr


def test_policy_file_checks_task_and_robot(tmp_path):
    params = {"W": np.zeros((6, OBS_DIM)), "b": np.zeros(6),
              "obs_mean": np.zeros(OBS_DIM), "obs_std": np.ones(OBS_DIM)}
    path = str(tmp_path / "p.npz")
    go1_env.save_policy(path, params, 1, "jump_forward", "rigid", {})
    with pytest.raises(go1_env.PolicyFileError, match="task jump_forward"):
        go1_env.load_policy(path, task="jump_in_place")
    with pytest.raises(go1_env.PolicyFileError, match="rigid robot"):
        go1_env.load_policy(path, robot="springs")
    bad = dict(params, obs_mean=np.zeros(16), obs_std=np.ones(16))
    go1_env.save_policy(path, bad, 1, "jump_forward", "rigid", {})
    with pytest.raises(go1_env.PolicyFileError, match="observations"):
        go1_env.load_policy(path)


# --- stage 2: PPO ---------------------------------------------------------------------------------
def _stage1_file(path, task="jump_in_place", robot="springs"):
    params = {"W": np.zeros((6, OBS_DIM)), "b": np.array([0, -0.5, 0.5, 0, -0.5, 0.5]),
              "obs_mean": np.zeros(OBS_DIM), "obs_std": np.ones(OBS_DIM)}
    springs = go1_env.robot_config(SpringParams() if robot == "springs" else None)
    go1_env.save_policy(str(path), params, 1, task, robot, {"spring_params": springs})
    return str(path)


def _ppo_main(capsys, *args):
    """ppo.py's command line run in this process (no interpreter to start): its exit code and stderr.
    The command line itself, as a process, is tested by the bad-path and resume tests."""
    import signal
    import ppo
    handler = signal.getsignal(signal.SIGTERM)
    capsys.readouterr()
    try:
        with pytest.raises(SystemExit) as e:  # an error is one line and exit code 2; a traceback fails the test
            ppo.main(_cli("ppo.py", [str(a) for a in args]))
    finally:
        signal.signal(signal.SIGTERM, handler)
    return e.value.code, capsys.readouterr().err


def _ppo(init):
    """ppo.py from a stage-1 file with plain PPO settings (no cloning, selection or early stop), so
    that a test's own flags are all that its run does beyond the paper's PPO."""
    return ["ppo.py", "--init", init, "--bc-steps", "0", "--no-bc-select", "--select-every", "0",
            "--patience", "0", "--no-h-until-landing", "--no-critic-privileged", "--log-std-init", "-1.0",
            "--lr", "2e-4", "--bc-rounds", "5", "--bc-epochs", "10", "--bc-noise", "0.1", "--select-episodes", "8",
            "--rollout-steps", "4096"]


@pytest.mark.parametrize("last", [0.0, 0.7])  # terminated: no bootstrap; truncated: V(s_T)
def test_gae_against_definition(last):
    import ppo
    rng = np.random.default_rng(0)
    T, gamma, lam = 12, 0.9, 0.8
    r, v = rng.normal(size=T), rng.normal(size=T)
    adv, ret = ppo.gae(r, v, last, gamma, lam)
    # slow reference: A_t = sum_l (gamma lam)^l delta_{t+l} to the episode's end
    nxt = np.append(v[1:], last)
    delta = r + gamma * nxt - v
    for t in range(T):
        ref = sum((gamma * lam) ** (k - t) * delta[k] for k in range(t, T))
        assert adv[t] == pytest.approx(ref)
    assert ret == pytest.approx(adv + v)


@pytest.mark.parametrize("task", ["jump_in_place", "pronk"])
def test_an_end_bonus_paid_at_the_time_limit_is_counted_once(task):
    import ppo
    gamma, v_T, bonus = 0.9, 4.0, 1.0  # a three-step episode whose last step pays the end bonus
    r, v = np.array([0.1, 0.2, bonus]), np.array([0.5, 0.6, 0.7])
    _, ret = ppo.gae(r, v, ppo.last_value(task, True, v_T), gamma, 1.0)  # lambda 1: R_t is the discounted sum
    once = [0.1 + gamma * 0.2 + gamma ** 2 * bonus, 0.2 + gamma * bonus, bonus]
    # the pronk pays its bonus at the time limit, which is its end; jump in place pays none there and bootstraps
    tail = 0.0 if task in rewards.TIME_LIMIT_BONUS else v_T
    assert ret == pytest.approx(np.array(once) + tail * gamma ** np.array([3, 2, 1]))
    assert ppo.last_value(task, False, v_T) == 0.0  # an early end is a true end for every task
    # and the rollout worker applies it: a critic that says 4 everywhere, an episode that reaches its time limit
    worker = ppo.RolloutWorker(dict(ppo.config(task=task, init="x").__dict__, spring_params=None, rewards=None),
                               {"W": np.zeros((6, OBS_DIM)), "b": np.zeros(6), "obs_mean": np.zeros(OBS_DIM),
                                "obs_std": np.ones(OBS_DIM)})
    worker.env.max_steps = 3
    model = ppo.ActorCritic(critic_extra=ppo.critic_extra(worker.c))
    critic = ppo.numpy_weights(model.critic)
    critic[-1] = (np.zeros_like(critic[-1][0]), np.array([v_T]))
    out = worker.episode((ppo.numpy_weights(model.actor), critic, np.full(6, -5.0), np.zeros(16), np.ones(16),
                          "select", 7))
    worker.env.close()
    assert len(out["rewards"]) == 3 and out["last_value"] == tail


def test_clipped_loss_by_hand():
    import ppo
    import torch
    old = torch.log(torch.tensor([0.5, 0.5, 0.5]))
    new = torch.log(torch.tensor([0.6, 0.4, 0.9]))  # ratios 1.2, 0.8, 1.8
    adv = torch.tensor([1.0, -2.0, 1.0])
    # eps 0.1: min(1.2, 1.1) * 1 = 1.1; min(0.8 * -2, 0.9 * -2) = -1.8; min(1.8, 1.1) = 1.1
    loss = ppo.ppo_loss(new, old, adv, 0.1)
    assert loss.item() == pytest.approx(-(1.1 - 1.8 + 1.1) / 3)


def test_stage2_save_load_same_actions(tmp_path):
    import ppo
    import torch
    torch.manual_seed(0)
    model = ppo.ActorCritic()
    norm = ppo.RunningNorm(go1_env.OBS_DIM_FLIGHT)
    norm.update(np.random.default_rng(0).normal(size=(50, go1_env.OBS_DIM_FLIGHT)))
    path = str(tmp_path / "p.npz")
    ppo.save_policy(path, model, norm, "jump_in_place", "springs", {})
    arrays, meta = go1_env.load_policy(path, task="jump_in_place", robot="springs", stage=2)
    runner = go1_env.policy_controller(arrays, meta, None)
    obs = np.random.default_rng(1).normal(size=go1_env.OBS_DIM_FLIGHT)
    with torch.no_grad():
        direct = model.actor(torch.as_tensor(norm(obs), dtype=torch.float32)).clamp(-1, 1).numpy()
    assert runner.act(obs, {})[0] == pytest.approx(direct, abs=1e-5)
    with pytest.raises(go1_env.PolicyFileError, match="task jump_in_place"):
        go1_env.load_policy(path, task="jump_forward")
    with pytest.raises(go1_env.PolicyFileError, match="springs robot"):
        go1_env.load_policy(path, robot="rigid")
    with pytest.raises(go1_env.PolicyFileError, match="a stage-2 policy file, not a stage-1 one"):
        go1_env.load_policy(path, stage=1)


def test_ppo_privileged_critic_sees_travel_and_time(tmp_path):
    """--critic-privileged: the value inputs are the normalised observation, then x - x0, vx, t / T."""
    import dataclasses
    import ppo
    params, _ = go1_env.load_policy(_stage1_file(tmp_path / "s1.npz", task="jump_forward"))
    cfg = vars(ppo.config(task="jump_forward", critic_privileged=True, obs_noise=False))
    cfg["spring_params"] = dataclasses.asdict(SpringParams())
    worker = ppo.RolloutWorker(cfg, params)
    model = ppo.ActorCritic(critic_extra=ppo.PRIVILEGED)
    assert model.critic[0].in_features == go1_env.OBS_DIM_FLIGHT + 3
    dim = go1_env.OBS_DIM_FLIGHT
    out = worker.episode((ppo.numpy_weights(model.actor), ppo.numpy_weights(model.critic), np.full(6, -2.0),
                          np.zeros(dim), np.ones(dim), "finetune", 7))
    c = out["critic_in"]
    T = len(out["rewards"])
    assert c.shape == (T, dim + 3) and T > 10
    assert np.array_equal(c[:, :dim], out["obs"])
    assert c[0, dim] == 0.0 and c[0, dim + 2] == 0.0  # the episode's first state: no travel, t = 0
    assert c[10, dim + 2] == pytest.approx(10 / worker.env.max_steps)
    plain = ppo.RolloutWorker(dict(cfg, critic_privileged=False), params)
    _, info = plain.env.reset(seed=7)
    assert np.array_equal(plain.critic_input(np.ones(dim), info), np.ones(dim))
    # critic_roll (the pronk's): also the trunk's roll and its rate about x, here after a push to 0.3 rad, 2 rad/s
    rolled = ppo.RolloutWorker(dict(cfg, critic_roll=True), params)
    assert ppo.critic_extra(rolled.c) == ppo.PRIVILEGED + 2 and ppo.critic_extra(plain.c) == 0
    env = rolled.env
    env.reset(seed=7)
    pos = env.p.getBasePositionAndOrientation(env.robot_id)[0]
    env.p.resetBasePositionAndOrientation(env.robot_id, pos, env.p.getQuaternionFromEuler([0.3, 0.0, 0.0]))
    env.p.resetBaseVelocity(env.robot_id, [0, 0, 0], [2.0, 0, 0])
    _, _, _, _, info = env.step(env.home_action)
    x, y, z, w = env.p.getBasePositionAndOrientation(env.robot_id)[1]
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))  # the roll of a quaternion, by hand
    c = rolled.critic_input(np.ones(dim), info)
    assert c.shape == (dim + 5,) and c[-2] == pytest.approx(roll) and roll == pytest.approx(0.3, abs=0.05)
    assert c[-1] == env.p.getBaseVelocity(env.robot_id)[1][0] and abs(c[-1]) > 0.1  # one step after the push
    for w_ in (worker, plain, rolled):
        w_.env.close()


def test_ppo_end_to_end(tmp_path):
    init = _stage1_file(tmp_path / "s1.npz")
    run = tmp_path / "run"
    out = run_script(*_ppo(init), "--finetune-steps", "768",
                     "--rollout-steps", "256", "--minibatch", "64", "--epochs", "2", "--workers", "2",
                     "--bc-steps", "200", "--bc-epochs", "2", "--run-dir", str(run))
    assert out.returncode == 0, out.stderr
    import csv
    rows = list(csv.DictReader(open(run / "progress.csv")))
    assert [int(r["update"]) for r in rows] == list(range(1, len(rows) + 1)) and len(rows) >= 2
    ev = run_script("evaluate.py", str(run / "policy.npz"), "--episodes", "1", "--json", str(tmp_path / "e.json"))
    assert ev.returncode == 0, ev.stderr
    report = json.load(open(tmp_path / "e.json"))
    assert report["stage"] == 2 and report["task"] == "jump_in_place"
    assert len(report["episodes"][0]["trajectory"]) > 10


def test_ppo_selection_keeps_the_best_scored_update(tmp_path, monkeypatch):
    # --select-every: policy.npz is the network of the best select_return, not the last update's. Every
    # scoring after the first is made worse by 100 per scoring, so that this case always arises
    import csv
    import torch
    import ppo
    real, calls = ppo.select_score, []

    def score(*args):
        value, steps = real(*args)
        calls.append(value)
        return calls[-1] - 100.0 * (len(calls) - 1), steps
    monkeypatch.setattr(ppo, "select_score", score)
    init = _stage1_file(tmp_path / "s1.npz")
    run = tmp_path / "run"
    ppo.main(_cli("ppo.py", [*_ppo(init)[1:], "--finetune-steps", "1024", "--rollout-steps",
                             "256", "--minibatch", "64", "--epochs", "2", "--workers", "1", "--lr", "0.01",
                             "--select-every", "1", "--select-episodes", "1", "--run-dir", str(run)]))
    rows = list(csv.DictReader(open(run / "progress.csv")))
    scores = [float(r["select_return"]) for r in rows]
    assert len(scores) == len(calls) >= 2
    best = int(np.argmax(scores))
    assert best == 0
    meta = go1_env.load_policy(str(run / "policy.npz"))[1]["config"]
    assert meta["selected_update"] == best + 1 and meta["selected_score"] == pytest.approx(scores[best])
    # scoring that network again gives its score: the file holds the scored weights and normaliser
    arrays, meta = go1_env.load_policy(str(run / "policy.npz"))
    env = Go1Env("jump_in_place", obs_noise=True, flight_flag=True, reward_stage=2)
    seed = common.train_seed(1, "ppo_select", 0)
    total = go1_env.run_episode(env, go1_env.policy_controller(arrays, meta, env), seed=seed)[0]
    env.close()
    assert total == pytest.approx(scores[best], rel=1e-5)
    assert torch.load(run / "checkpoint.pt", weights_only=True)["best_update"] == best + 1


def test_ppo_bc_select_starts_from_the_best_scored_clone(tmp_path):
    # --bc-select: each cloning round's network is scored; fine-tuning starts from the best one,
    # and policy.npz stays that clone (selected_update 0) unless a fine-tuned network scores higher
    import csv
    import re
    init = _stage1_file(tmp_path / "s1.npz")
    run = tmp_path / "run"
    out = run_script(*_ppo(init), "--finetune-steps", "256",
                     "--rollout-steps", "256", "--minibatch", "64", "--epochs", "2", "--workers", "1",
                     "--bc-steps", "900", "--bc-rounds", "3", "--bc-epochs", "2", "--bc-select",
                     "--select-every", "1", "--select-episodes", "1", "--run-dir", str(run))
    assert out.returncode == 0, out.stderr
    scores = [float(x) for x in re.findall(r"round \d/3: .*scored ([-\d.]+)", out.stdout)]
    assert len(scores) == 3
    kept = int(re.search(r"keeps round (\d)'s network", out.stdout).group(1))
    assert kept == int(np.argmax(scores)) + 1
    tuned = float(list(csv.DictReader(open(run / "progress.csv")))[-1]["select_return"])
    meta = go1_env.load_policy(str(run / "policy.npz"))[1]["config"]
    if max(scores) >= tuned:
        assert meta["selected_update"] == 0 and meta["selected_score"] == pytest.approx(max(scores), abs=1e-3)
    else:
        assert meta["selected_update"] == 1 and meta["selected_score"] == pytest.approx(tuned)


@pytest.mark.parametrize("decay", [False, True])
def test_ppo_bc_decay_lowers_each_rounds_rate_to_zero(tmp_path, monkeypatch, decay):
    # bc_decay: in each cloning round Adam's rate falls linearly from 1e-3 over the round's n minibatches
    # (1e-3 (1 - i / n) at minibatch i); without it every minibatch is fitted at 1e-3
    import ppo
    import torch
    rates = []

    class Recording(torch.optim.Adam):
        def step(self, *args, **kw):
            if self.defaults["eps"] == 1e-8:  # the cloning's optimiser (PPO's own has eps 1e-5)
                rates.append(self.param_groups[0]["lr"])
            return super().step(*args, **kw)

    monkeypatch.setattr(torch.optim, "Adam", Recording)
    init = _stage1_file(tmp_path / "s1.npz")
    ppo.main(_cli("ppo.py", [*_ppo(init)[1:], "--bc-steps", "300", "--bc-rounds", "2", "--bc-epochs", "2",
                             "--minibatch", "64", "--finetune-steps", "64", "--rollout-steps", "64", "--workers", "1",
                             "--set", f"bc_decay={str(decay).lower()}", "--run-dir", str(tmp_path / "run")]))
    starts = [i for i, r in enumerate(rates) if r == 1e-3 and (i == 0 or decay)]
    assert len(starts) == (2 if decay else 1) and len(rates) > 8
    for a, b in zip(starts, starts[1:] + [len(rates)]):
        n = b - a
        expected = [1e-3 * (1 - i / n) if decay else 1e-3 for i in range(n)]
        assert rates[a:b] == pytest.approx(expected, rel=1e-12, abs=0)


@pytest.mark.parametrize("clone", [False, True])
def test_ppo_normaliser_after_a_cloning_is_the_clones(tmp_path, clone):
    # after a cloning, fine-tuning's rollouts no longer move the normaliser; without one, they make it
    import torch
    init = _stage1_file(tmp_path / "s1.npz")
    run = tmp_path / "run"
    out = run_script(*_ppo(init), "--finetune-steps", "512",
                     "--rollout-steps", "256", "--minibatch", "64", "--epochs", "1", "--workers", "1",
                     "--run-dir", str(run), *(["--bc-steps", "400", "--bc-rounds", "1", "--bc-epochs", "1"] if clone
                                              else []))
    assert out.returncode == 0, out.stderr
    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    cloned = int(re.search(r"round 1/1: (\d+) steps", out.stdout).group(1)) if clone else 0  # whole episodes
    assert ck["norm_n"] == (cloned if clone else ck["env_steps"]) and ck["env_steps"] >= 512
    assert not clone or cloned >= 400
    mean = go1_env.load_policy(str(run / "policy.npz"))[0]["obs_mean"]
    assert np.allclose(mean, ck["norm_mean"].numpy())


@pytest.mark.parametrize("case", ["task", "robot", "missing", "junk", "stage2_as_init"])
def test_ppo_rejects_wrong_init(tmp_path, capsys, case):
    if case == "task":
        init = _stage1_file(tmp_path / "s1.npz", task="jump_forward")
    elif case == "robot":
        init = _stage1_file(tmp_path / "s1.npz", robot="rigid")
    elif case == "missing":
        init = str(tmp_path / "none.npz")
    elif case == "junk":
        init = str(tmp_path / "junk.npz")
        open(init, "wb").write(b"junk")
    else:
        import ppo
        init = str(tmp_path / "s2.npz")
        ppo.save_policy(init, ppo.ActorCritic(), ppo.RunningNorm(16), "jump_in_place", "springs", {})
    code, err = _ppo_main(capsys, *_ppo(init)[1:], "--run-dir", tmp_path / "run")
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


# --- robustness -------------------------------------------------------------------------------------
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_ENV = {}


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.lists(st.floats(min_value=-1e12, max_value=1e12, allow_nan=False), min_size=6, max_size=6),
                min_size=1, max_size=40), st.booleans())
def test_env_survives_any_finite_actions(actions, landing):
    env = _ENV.setdefault("env", Go1Env("backflip", obs_noise=True))
    obs, _ = env.reset(seed=0)
    for a in actions:
        obs, r, terminated, truncated, info = env.step(np.array(a), landing=landing)
        assert np.all(np.isfinite(obs)) or terminated
        assert math.isfinite(r)
        if terminated or truncated:
            assert "metrics" in info and info["reason"]
            break


# --- the whole chain with tiny budgets -----------------------------------------------------------------
def test_run_all_smoke(tmp_path):
    env = dict(os.environ, SMOKE="1", RUN=str(tmp_path / "run"), STAGES="stage1 stage2 rand eval report")
    out = subprocess.run(["bash", "run_all.sh"], cwd=HERE, env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    for section in ("stage1", "stage2", "rand", "eval", "report"):  # each section prints its wall time
        assert re.search(rf"^== {section} took \d+ s \(the chain so far: \d+ s\)$", out.stdout, re.M), section
    res = tmp_path / "run" / "results"
    for name in ("jump_in_place_springs", "jump_in_place_rigid", "jump_forward_springs", "jump_forward_rigid",
                 "pronk_springs", "backflip_springs", "jump_in_place_springs_rand", "jump_forward_springs_rand"):
        for f in ("stage1.npz", "stage2.npz", "eval_stage1.json", "eval_stage2.json", "stage1_progress.csv",
                  "stage2_progress.csv", "stage1_config.json", "stage2_config.json"):
            assert (res / name / "seed1" / f).is_file(), f"{name}/seed1/{f} missing"
        assert (res / "figures" / f"{name}.gif").is_file() and (res / "figures" / f"{name}_strip.png").is_file()
        assert (res / "figures" / f"learning_{name}.png").is_file()
    for name in ("jump_in_place_springs", "jump_forward_springs", "jump_in_place_springs_rand"):
        assert (res / name / "seed1" / "eval_stage2_rand.json").is_file()
    assert (res / "backflip_rigid" / "seed1" / "eval_stage1.json").is_file()
    assert not (res / "backflip_rigid" / "seed1" / "stage2.npz").exists()
    for fig in ("trajectory_jump_forward.png", "pronk_limit_cycle.png"):
        assert (res / "figures" / fig).is_file(), fig
    md = (res / "RESULTS.md").read_text()
    assert "| jump_forward: springs over rigid, medians of stage 2 distance | >= +15% |" in md
    assert "| jump_forward | ARS+DRL-r |" in md
    # RESULTS.md's numbers are the evaluation JSON's
    s = json.load(open(res / "jump_forward_rigid" / "seed1" / "eval_stage2.json"))["summary"]["max_height"]
    assert f"{s['mean']:.3f} ± {s['std']:.3f}" in md
    assert not list(res.glob("*.tmp"))


def test_the_quick_section_writes_every_output_file(tmp_path):
    # the classroom run: jump in place with both robots through both stages, their GIFs and the side-by-side table
    env = {k: v for k, v in os.environ.items() if k not in CHAIN_VARS} | dict(SMOKE="1", RUN=str(tmp_path / "run"))
    out = subprocess.run(["bash", "run_all.sh", "quick"], cwd=HERE, env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    res = tmp_path / "run" / "results"
    assert sorted(p.name for p in res.iterdir()) == ["RESULTS.md", "figures", "jump_in_place_rigid",
                                                     "jump_in_place_springs"]
    for robot in ("springs", "rigid"):
        seed1 = res / f"jump_in_place_{robot}" / "seed1"
        assert sorted(p.name for p in seed1.iterdir()) == sorted(
            f"{pre}{n}{post}" for n in (1, 2) for pre, post in (("stage", ".npz"), ("stage", "_config.json"),
                                                                 ("stage", "_progress.csv"), ("eval_stage", ".json")))
        assert (res / "figures" / f"jump_in_place_{robot}.gif").stat().st_size > 0
        row = rf"^\| jump_in_place_{robot} \| 2 \| 1 \| [0-9.]+ \| [-0-9.]+ \| \d+ \| [0-9.]+ \| \d+% \|"  # printed
        assert re.search(row, out.stdout, re.M)
    # without SMOKE the same section trains on the classroom budgets, and only these two lines
    out = _chain(DRY_RUN="1", RUN="runs/never-made", QUICK="1")
    cmds = [line for line in out.stdout.splitlines() if line.startswith("+ python")]
    assert len(cmds) == 4 and all("--task jump_in_place" in c for c in cmds)
    assert sum("--set max_env_steps=600000 " in c for c in cmds) == 2
    assert sum("--set finetune_steps=600000 " in c for c in cmds) == 2


def test_the_exercises_section_writes_every_output_file(tmp_path):
    # every exercise of EXERCISES.md trains its settings and writes its comparison (one seed, tiny budgets)
    env = {k: v for k, v in os.environ.items() if k not in CHAIN_VARS + ("EXERCISES", "OUT")}
    env |= dict(SMOKE="1", SEEDS="1", RUN=str(tmp_path / "run"), OUT=str(tmp_path / "out"))
    out = subprocess.run(["bash", "run_all.sh", "exercises"], cwd=HERE, env=env, capture_output=True, text=True,
                         timeout=600)
    assert out.returncode == 0, out.stdout[-2000:] + out.stderr[-2000:]
    names = {"springs": ["springs", "rigid"], "calf_stiffness": ["k_calf 15", "k_calf 30", "k_calf 45"],
             "policy": ["linear", "64 tanh units"],
             "stage1_controller": ["filter and selector", "no filter", "no selector"],
             "randomised": ["nominal", "randomised"], "warm_start": ["cloned", "not cloned"],
             "reward_gaming": ["at the landing", "every step"]}
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == sorted(names)
    assert "12 runs to train" in out.stdout  # 16 settings; the springs robot on the recipe, in 5 of them, once
    files = {name: {g["label"]: g["files"] for g in json.load(open(tmp_path / "out" / name / "compare.json"))["groups"]}
             for name in names}
    shared = [files["springs"]["springs"], files["policy"]["linear"], files["stage1_controller"]["filter and selector"],
              files["calf_stiffness"]["k_calf 30"]]  # one run, copied into each exercise's folder
    assert all(os.path.dirname(f[0]) == str(tmp_path / "out" / n)
               for n, f in zip(["springs", "policy", "stage1_controller", "calf_stiffness"], shared))
    assert len({open(f[0], "rb").read() for f in shared}) == 1
    for name, labels in names.items():
        saved = json.load(open(tmp_path / "out" / name / "compare.json"))
        assert [g["label"] for g in saved["groups"]] == labels and saved["randomize"] == (name == "randomised")
        assert (tmp_path / "out" / name / "compare.png").stat().st_size > 0
    k45 = go1_env.load_policy(str(tmp_path / "run" / "calf_stiffness" / "k_calf_45_seed1" / "policy.npz"))[1]
    assert k45["config"]["spring_params"]["k_calf"] == 45.0  # the setting is recorded with its run
    run = tmp_path / "run"
    assert not go1_env.load_policy(str(run / "stage1_controller" / "no_filter_seed1" / "policy.npz"))[1]["config"][
        "low_pass"]
    paid = [json.load(open(run / "reward_gaming" / f"{n}_seed1" / "config.json"))["rewards"]
            for n in ("at_the_landing", "every_step")]
    assert [(r["d_at_touchdown"], r["k_d"]) for r in paid] == [(True, 3.0), (False, 1.52e-2)]
    # a second run trains nothing again
    again = subprocess.run(["bash", "exercises.sh"], cwd=HERE, env=env | dict(EXERCISES="springs"),
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "0 runs to train" in again.stdout, again.stdout + again.stderr
    # run alone, an exercise takes the springs exercise's policies from OUT instead of training them again
    alone = subprocess.run(["bash", "exercises.sh"], cwd=HERE, env=env | dict(EXERCISES="calf_stiffness", RUN=str(
        tmp_path / "run2")), capture_output=True, text=True, timeout=300)
    assert alone.returncode == 0 and "2 runs to train" in alone.stdout, alone.stdout + alone.stderr
    assert not (tmp_path / "run2" / "calf_stiffness" / "k_calf_30_seed1").exists()
    bad = subprocess.run(["bash", "exercises.sh"], cwd=HERE, env=env | dict(EXERCISES="springs bogus"),
                         capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and bad.stderr.startswith("exercises.sh: unknown exercise 'bogus'")


CHAIN_VARS = ("SEEDS", "MOTIONS", "STAGES", "RUN", "RESULTS_DIR", "SMOKE", "DRY_RUN", "SLOTS", "QUICK")


def _chain(**env):
    """run_all.sh with only these of its variables set (none inherited from the caller)"""
    clean = {k: v for k, v in os.environ.items() if k not in CHAIN_VARS}
    return subprocess.run(["bash", "run_all.sh"], cwd=HERE, capture_output=True, text=True, timeout=120,
                          env=clean | env)


def _chain_commands(**env):
    out = _chain(DRY_RUN="1", SMOKE="1", RUN="runs/never-made", **env)
    assert out.returncode == 0, out.stderr
    return [line[2:] for line in out.stdout.splitlines() if line.startswith("+ python")]


def test_the_recipe_table_is_the_only_source_of_settings():
    # every training line of a two-seed chain differs from its task's other lines only in robot, seed and
    # paths: what it trains with comes from RECIPES in ars.py and ppo.py
    cmds = _chain_commands(SEEDS="1 2")
    assert len(cmds) == 2 * (7 + 6)  # 7 stage-1 lines, 6 stage-2 lines, for each seed
    by_task = {}
    for cmd in cmds:
        words = cmd.split()
        task = words[words.index("--task") + 1]
        seed, robot = words[words.index("--seed") + 1], words[words.index("--robot") + 1]
        assert seed in ("1", "2") and robot in ("springs", "rigid")
        masked = re.sub(r"\S*(seed\d|R/)\S*", "PATH", cmd)
        masked = masked.replace(f"--seed {seed}", "--seed S").replace(f"--robot {robot}", "--robot X")
        masked = masked.replace(f"_{robot}", "_X")
        by_task.setdefault((task, words[1]), set()).add(masked)
    assert len(by_task) == 4 + 4  # the four tasks, both stages
    for key, variants in by_task.items():
        assert len(variants) == 1, (key, variants)
        words = next(iter(variants)).split()
        flags = {w for w in words if w.startswith("--")}
        assert flags <= {"--task", "--robot", "--seed", "--init", "--workers", "--run-dir", "--resume", "--set"}, flags
        changed = {item.split("=")[0] for item in words[words.index("--set") + 1].split(",")}
        assert changed <= {"max_env_steps", "n_directions", "n_top", "bc_steps", "bc_rounds",
                           "finetune_steps", "rollout_steps", "select_episodes"}, changed  # SMOKE's sizes


def test_a_bad_seeds_value_stops_the_chain_before_anything_runs(tmp_path):
    # DRY_RUN: were the check broken, nothing would train either
    for bad, says in (("1 x", "SEEDS must be positive integers, got 'x'"), ("0", "got '0'"), ("1,2", "got '1,2'"),
                      ("-1", "got '-1'"), ("2.5", "got '2.5'"), ("1 *", "got '*'"), ("1 2 1", "names seed 1 twice"),
                      (" ", "SEEDS is empty")):
        out = _chain(SEEDS=bad, RUN=str(tmp_path / "run"), DRY_RUN="1")
        assert out.returncode == 2 and out.stdout == "", bad
        assert len(out.stderr.strip().splitlines()) == 1 and says in out.stderr, (bad, out.stderr)
        assert not (tmp_path / "run").exists()
    out = _chain(MOTIONS="jump_in_place_springs jump_sideways", RUN=str(tmp_path / "run"), DRY_RUN="1")
    assert out.returncode == 2 and "unknown motion 'jump_sideways'" in out.stderr and out.stdout == ""
    out = _chain(STAGES="stage1 stage3", RUN=str(tmp_path / "run"), DRY_RUN="1")
    assert out.returncode == 2 and "unknown stage 'stage3'" in out.stderr and out.stdout == ""
    assert len(_chain_commands(SEEDS=" 3 ")) == 13 and len(_chain_commands(MOTIONS="jump_in_place_springs_rand")) == 0
    assert not os.path.exists(os.path.join(HERE, "runs", "never-made"))


def test_results_targets_are_checked_over_seeds(tmp_path):
    # a results tree of three seeds made from the committed evaluations, with hand-set figures
    import report
    src = os.path.join(HERE, "results")
    for name in ("jump_forward_springs", "jump_forward_rigid"):
        for seed in (1, 2, 3):
            d = tmp_path / name / f"seed{seed}"
            d.mkdir(parents=True)
            for stage in ("stage1", "stage2"):
                rep = json.load(open(os.path.join(src, name, "seed1", f"eval_{stage}.json")))
                (d / f"eval_{stage}.json").write_text(json.dumps(rep))
    data = report.collect(str(tmp_path))
    assert list(data["jump_forward_springs"]) == [1, 2, 3]

    def set_distance(name, stage, values):
        for seed, v in zip((1, 2, 3), values):
            data[name][seed][stage]["summary"]["distance"]["mean"] = v

    def rows():
        return {what: (shown, met) for what, _, shown, met in report.acceptance(data)}
    set_distance("jump_forward_springs", "stage2", (1.30, 1.10, 1.25))  # median 1.25, worst 1.10 >= 1.08
    set_distance("jump_forward_rigid", "stage2", (1.00, 1.05, 0.95))  # median 1.00
    set_distance("jump_forward_springs", "stage1", (0.8, 0.8, 0.8))
    r = rows()
    assert r["jump_forward_springs, stage 2 distance: median over seeds"] == ("1.250 m", True)
    assert r["jump_forward_springs, stage 2 distance: worst seed"] == ("1.100 m", True)
    assert r["jump_forward: springs over rigid, medians of stage 2 distance"] == ("+25.0%", True)
    assert r["jump_forward_rigid, stage 2 distance: worst seed"] == ("0.950 m", True)
    set_distance("jump_forward_rigid", "stage2", (1.00, 1.10, 0.89))  # worst below 90 % of 1.00
    set_distance("jump_forward_springs", "stage1", (0.8, 1.2, 0.8))  # seed 2: stage 2 below stage 1
    r = rows()
    assert r["jump_forward_rigid, stage 2 distance: worst seed"] == ("0.890 m", False)
    assert r["jump_forward: springs over rigid, medians of stage 2 distance"] == ("+25.0%", True)
    assert r["jump_forward_springs: stage 2 beats stage 1 on every seed (distance)"][1] is False
    # a missing seed leaves a row unchecked, never met
    del data["jump_forward_rigid"][3]
    r = rows()
    assert r["jump_forward_rigid, stage 2 distance: median over seeds"] == ("1.050 m (2 of 3 seeds)", None)
    assert r["jump_in_place_springs, stage 2 max height: median over seeds"] == ("-", None)
    assert "| jump_in_place_rigid, stage 2 max height: median over seeds | >= 1.00 m | - | - |" in report.results_md(
        data)
    # the pronk, the back-flip and the jump-in-place drift, over three hand-set seeds
    for name in ("pronk_springs", "backflip_springs", "jump_in_place_springs"):  # the pronk: its stage 1's jumps
        rep = json.load(open(os.path.join(src, name, "seed1", f"eval_stage{1 if name == 'pronk_springs' else 2}.json")))
        data[name] = {seed: {"stage1": None, "stage2": json.loads(json.dumps(rep)), "rand_stage1": None,
                             "rand_stage2": None} for seed in (1, 2, 3)}
    for seed, rate in zip((1, 2, 3), (0.95, 0.85, 0.70)):
        data["backflip_springs"][seed]["stage2"]["summary"]["success"]["mean"] = rate
    for seed, drift in zip((1, 2, 3), (0.05, -0.25, 0.1)):
        data["jump_in_place_springs"][seed]["stage2"]["summary"]["distance"]["mean"] = drift
        data["pronk_springs"][seed]["stage2"]["summary"]["jumps"]["mean"] = 6.0
    r = rows()
    assert r["backflip_springs, stage 2 flips landed: median seed"] == ("85%", True)
    assert r["backflip_springs, stage 2 flips landed: worst seed"] == ("70%", True)
    assert r["jump_in_place_springs, stage 2 abs(distance): worst seed"] == ("0.250 m", False)
    assert r["pronk_springs, stage 2 jumps 0.10 m high in 6 s: worst seed"][1] is True
    assert r["pronk_springs, stage 2 apex spread, jumps 3+: worst seed"][1] is True
    # a pronk seed that never jumps fails its rows rather than going unchecked
    for e in data["pronk_springs"][2]["stage2"]["episodes"]:
        e["jump_distances"], e["apex_heights"] = [], []
    r = rows()
    assert r["pronk_springs, stage 2 travel per jump: shortest seed"] == ("0.000 m", False)
    assert r["pronk_springs, stage 2 mean apex of jumps 3+: worst seed"] == ("0.000 m", False)
    assert r["pronk_springs, stage 2 apex spread, jumps 3+: worst seed"][1] is False


def test_the_chain_times_each_stage_against_its_ideal(tmp_path, capsys):
    import report
    run, res = tmp_path / "run", tmp_path / "results"
    for line, stage, steps in (("a", "stage1", "100"), ("b", "stage2", "50")):
        (run / line / "seed1" / stage).mkdir(parents=True)
        key = "env_steps" if stage == "stage1" else "sim_steps"
        (run / line / "seed1" / stage / "progress.csv").write_text(f"{key},x\n7,0\n{steps},0\n")
    (res / "a" / "seed1").mkdir(parents=True)
    (res / "a" / "seed1" / "eval_stage1.json").write_text(json.dumps({"episodes": [{"steps": 30}, {"steps": 20}]}))
    assert report.simulated_steps(str(run), str(res)) == 100 + 50 + 50  # the last rows, and the evaluation
    report.chain_stage("stage1", 300, 2_000_000, 1000.0, 2, str(res))  # ideal: 2 M / (2 x 1000) = 1000 s
    report.chain_stage("stage1", 100, 400_000, 2000.0, 2, str(res))  # a continued chain's second row: 100 s
    assert "ideal 16.7 min (2 x 1000 steps/s), wall / ideal 0.30" in capsys.readouterr().out.splitlines()[0]
    rows = report.chain_table(str(res))  # summed per stage, then the whole chain; scaled to 2,000 steps/s:
    assert rows[0][:6] == ["stage1", "6.7 min", "2.40 M", "18.3 min", "0.36", "4.2 min"]
    assert rows[-1][0] == "the chain" and rows[-1][1:6] == rows[0][1:6]
    report.chain_stage("stage1", 60, 120_000, 1000.0, 2, str(res), "1")  # the chain of seed 1: its own rows
    assert "the chain so far (its rows of chain_time.csv): 1.0 min, 0.12 M" in capsys.readouterr().out
    rows = {row[0]: row[1:3] for row in report.chain_table(str(res))}
    assert rows["stage1, seeds 1"] == rows["the chain, seeds 1"] == ["1.0 min", "0.12 M"]
    assert rows["the chain"] == ["6.7 min", "2.40 M"] and rows["all chains"] == ["7.7 min", "2.52 M"]


# --- reliability: kills, determinism, dead workers, bad input ------------------------------------------
def test_ars_sigkill_then_resume_matches_uninterrupted(tmp_path):
    import signal
    import time as _time
    flags = ["ars.py", "--n-directions", "2", "--n-top", "1", "--workers", "1",
             "--max-env-steps", "4000", "--restarts", "3", "--restart-frac", "0.15", "--select-episodes", "2"]
    whole = tmp_path / "whole"
    assert run_script(*flags, "--run-dir", str(whole)).returncode == 0
    cut = tmp_path / "cut"
    proc = subprocess.Popen(_command(*flags, "--run-dir", str(cut)), cwd=HERE, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    deadline = _time.time() + 120
    while _time.time() < deadline:
        if (cut / "checkpoint.npz").exists() and len(_progress(cut)) >= 2:
            break
        _time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert len(_progress(cut)) < len(_progress(whole)), "the run ended before it could be killed"
    res = run_script(*flags, "--run-dir", str(cut), "--resume")
    assert res.returncode == 0, res.stderr
    keys = ["search", "iteration", "env_steps", "mean_return", "max_return"]
    assert [[r[k] for k in keys] for r in _progress(cut)] == [[r[k] for k in keys] for r in _progress(whole)]
    assert {r["search"] for r in _progress(whole)} == {"0", "1", "2"}  # the restarts, killed among them
    a, _ = go1_env.load_policy(str(whole / "policy.npz"))
    b, _ = go1_env.load_policy(str(cut / "policy.npz"))
    assert np.array_equal(a["W"], b["W"]) and np.array_equal(a["obs_std"], b["obs_std"])
    assert not list(cut.glob("*.tmp*"))


def test_ars_same_seed_same_curve_any_worker_count(tmp_path):
    flags = ["ars.py", "--n-directions", "3", "--n-top", "2", "--max-env-steps", "2500",
             "--select-episodes", "2"]
    for w in ("1", "2"):
        assert run_script(*flags, "--workers", w, "--run-dir", str(tmp_path / w)).returncode == 0
    keys = ["iteration", "env_steps", "mean_return", "max_return", "max_height"]
    rows1, rows2 = _progress(tmp_path / "1"), _progress(tmp_path / "2")
    assert len(rows1) >= 2
    assert [[r[k] for k in keys] for r in rows1] == [[r[k] for k in keys] for r in rows2]


def test_ppo_same_seed_same_run_any_worker_count(tmp_path):
    # a rollout is whole episodes in the order of their seeds, however many workers run them
    import csv
    init = _stage1_file(tmp_path / "s1.npz")
    flags = [*_ppo(init), "--finetune-steps", "768", "--rollout-steps",
             "256", "--minibatch", "64", "--epochs", "2", "--bc-steps", "300", "--bc-rounds", "2"]
    for name in ("1", "3"):  # 3 workers: the episodes split unevenly
        out = run_script(*flags, "--workers", name, "--run-dir", str(tmp_path / name))
        assert out.returncode == 0, out.stderr
    keys = ["update", "env_steps", "mean_return", "imitation_error", "pg_loss", "v_loss", "policy_std"]
    rows = [[[r[k] for k in keys] for r in csv.DictReader(open(tmp_path / n / "progress.csv"))] for n in "13"]
    assert len(rows[0]) >= 2 and rows[0] == rows[1]  # a rollout: under 256 + 300 steps


def test_failing_or_dead_worker_stops_the_run():
    import signal
    import time as _time
    import functools
    make = functools.partial(ars.make_env, ars.config(obs_noise=False))
    with common.WorkerPool(2, make, ars.rollout) as pool:
        bad = {"W": np.zeros((6, 3)), "b": np.zeros(6),  # wrong shape: worker raises
               "obs_mean": np.zeros(OBS_DIM), "obs_std": np.ones(OBS_DIM)}
        with pytest.raises(ValueError):  # the worker's own error, raised in the main process
            pool.run([(bad, 0)])
    with common.WorkerPool(2, make, ars.rollout) as pool:
        good = {"W": np.zeros((6, OBS_DIM)), "b": np.zeros(6),
                "obs_mean": np.zeros(OBS_DIM), "obs_std": np.ones(OBS_DIM)}
        assert len(pool.run([(good, 0), (good, 1)])) == 2
        os.kill(list(pool._processes)[1], signal.SIGKILL)  # one of the two worker processes
        t0 = _time.time()
        with pytest.raises(RuntimeError, match="terminated abruptly"):  # concurrent.futures' BrokenProcessPool
            pool.run([(good, k) for k in range(6)])
        assert _time.time() - t0 < 30


def _children(pid):
    """The processes whose parent is pid (Linux's /proc)."""
    kids = []
    for entry in os.listdir("/proc"):
        with contextlib.suppress(OSError, IndexError):
            if entry.isdigit() and int(open(f"/proc/{entry}/stat").read().rsplit(")", 1)[1].split()[1]) == pid:
                kids.append(int(entry))
    return kids


def _alive(pid):  # a zombie is a process that has ended
    with contextlib.suppress(OSError):
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
    return False


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("learner", ["ars.py", "ppo.py"])
def test_sigkill_of_a_run_ends_its_workers(tmp_path, learner):
    import signal
    import time as _time
    flags = (["ars.py", "--max-env-steps", "10000000"] if learner == "ars.py" else
             [*_ppo(_stage1_file(tmp_path / "s1.npz")), "--finetune-steps", "10000000"])
    proc = subprocess.Popen(_command(*flags, "--workers", "2", "--run-dir", str(tmp_path / "run")), cwd=HERE,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = _time.time() + 120  # the workers are up once the run has written a progress row
        while not (tmp_path / "run" / "progress.csv").exists() and _time.time() < deadline:
            _time.sleep(0.1)
        workers = _children(proc.pid)
        assert len(workers) >= 2, workers
    finally:
        os.kill(proc.pid, signal.SIGKILL)  # the main process only: it cannot close its pool
        proc.wait()
    _time.sleep(5)
    assert not [w for w in workers if _alive(w)]


@pytest.mark.parametrize("flags, message", [
    (["--task", "moonwalk"], "unknown task"),
    (["--robot", "soft"], "unknown robot"),
    (["--lr", "0"], "must be positive"),
    (["--lr=-1e-3"], "must be positive"),
    (["--bc-steps", "-5"], "must be zero or positive"),
    (["--finetune-steps", "0"], "finetune_steps must be positive"),
    (["--workers", "-2"], "workers must be zero or positive"),
    (["--bc-select", "--bc-steps", "400"], "bc_select needs"),
    (["--task", "pronk", "--h-until-landing"], "h_until_landing is for the single jumps"),
    (["--set", "bc_select=maybe"], "takes true or false"),
    (["--set", "lr=fast"], "takes a number"),
])
def test_ppo_bad_input(tmp_path, capsys, flags, message):
    init = _stage1_file(tmp_path / "s1.npz")
    code, err = _ppo_main(capsys, *_ppo(init)[1:], "--run-dir", tmp_path / "run", *flags)
    assert code == 2 and message in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "run").exists()


def test_unwritable_output_folders(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = run_script(*_ars_args(blocker / "run"))
    assert out.returncode == 2 and "cannot write" in out.stderr and "Traceback" not in out.stderr
    out = run_script(*_ars_args(blocker))  # the run folder itself is a file
    assert out.returncode == 2 and f"run folder {blocker} is a file" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1 and blocker.read_text() == "x"
    init = _stage1_file(tmp_path / "s1.npz")
    out = run_script(*_ppo(init), "--run-dir", str(blocker / "run"))
    assert out.returncode == 2 and "cannot write" in out.stderr and "Traceback" not in out.stderr
    out = run_script("evaluate.py", init, "--episodes", "1", "--json", str(blocker / "e.json"))
    assert out.returncode == 2 and "cannot write" in out.stderr and "Traceback" not in out.stderr
    # a missing parent folder: one line before any episode runs, and nothing is made
    missing = tmp_path / "missing"
    for cmd in (_ars_args(missing / "run"), [*_ppo(init), "--run-dir", str(missing / "run")],
                ["evaluate.py", init, "--episodes", "1", "--json", str(missing / "e.json")],
                ["evaluate.py", init, "--gif", str(missing / "e.gif")]):
        out = run_script(*cmd)
        assert out.returncode == 2 and f"{missing} does not exist" in out.stderr, (cmd, out.stderr)
        assert len(out.stderr.strip().splitlines()) == 1 and "episodes" not in out.stdout
        assert not missing.exists()
    out = run_script("ars.py", "--out", str(missing / "runs"))
    assert out.returncode == 2 and f"{missing} does not exist" in out.stderr and not missing.exists()
    # the default run folder: <out>/<task>_<robot>_stage1_seed<seed>, out made once and then reused
    tiny = ["--n-directions", "2", "--n-top", "1", "--max-env-steps", "1", "--select-episodes", "1", "--workers", "1"]
    for seed in ("1", "2"):
        out = run_script("ars.py", "--out", str(tmp_path / "runs"), "--seed", seed, *tiny)
        assert out.returncode == 0, out.stderr
        assert (tmp_path / "runs" / f"jump_in_place_springs_stage1_seed{seed}" / "policy.npz").is_file()


def test_truncated_policy_files(tmp_path):
    init = _stage1_file(tmp_path / "s1.npz")
    data = open(init, "rb").read()
    cut = tmp_path / "cut.npz"
    cut.write_bytes(data[: len(data) // 2])
    out = run_script("evaluate.py", str(cut))
    assert out.returncode == 2 and "not a readable" in out.stderr and "Traceback" not in out.stderr
    import ppo
    path = str(tmp_path / "p.npz")
    ppo.save_policy(path, ppo.ActorCritic(), ppo.RunningNorm(16), "jump_in_place", "springs", {})
    data = open(path, "rb").read()
    (tmp_path / "cut2.npz").write_bytes(data[: len(data) // 2])
    out = run_script("evaluate.py", str(tmp_path / "cut2.npz"))
    assert out.returncode == 2 and "not a readable" in out.stderr and "Traceback" not in out.stderr
    np.savez(tmp_path / "other.npz", meta=np.array(json.dumps({"format": "something else"})), W=np.zeros(3))
    np.savez(tmp_path / "bare.npz", meta=np.array(json.dumps({"format": "go1-stage2", "task": "pronk"})))
    for name in ("other.npz", "bare.npz"):  # another format; the right one without its arrays
        out = run_script("evaluate.py", str(tmp_path / name))
        assert out.returncode == 2 and "not a policy file of this project" in out.stderr
        assert "Traceback" not in out.stderr


# --- pronk and back-flip rewards (Appendix B) ------------------------------------------------------
def test_pronk_single_jump_and_entropy():
    c = rewards.STAGE1["pronk"]
    assert rewards.p_single_jump(0.45, 0.6, c) == pytest.approx(1.0)
    assert rewards.p_single_jump(0.225, 0.3, c) == pytest.approx(0.3 * 0.5 + 0.7 * 0.5)
    assert rewards.p_single_jump(0.9, 2.0, c) == pytest.approx(1.0)  # capped
    assert rewards.jump_entropy([0.5, 0.5, 0.5, 0.5]) == pytest.approx(1.0)  # equal jumps: maximal
    unequal = rewards.jump_entropy([0.9, 0.1])
    q = np.array([0.9, 0.1])
    assert unequal == pytest.approx(-(q * np.log(q)).sum() / math.log(2))
    assert unequal < 1.0
    assert rewards.jump_entropy([0.7]) == 0.0 and rewards.jump_entropy([]) == 0.0


def test_pronk_stage1_by_hand():
    c = rewards.STAGE1["pronk"]
    rises, dists = [0.45, 0.225], [0.6, 0.3]
    p = [1.0, 0.5]
    S = -(np.array([2 / 3, 1 / 3]) * np.log([2 / 3, 1 / 3])).sum() / math.log(2)
    total, terms = rewards.stage1_reward("pronk", 0.45, 0.1, 0.0, 0.9, early=False, apex_rises=rises,
                                         jump_distances=dists, t_n=1.0)
    r_avg = 0.75 * (0.3 * math.exp(-0.01 / 0.0225) + 0.5 * 1.0 + 0.5 * S + 0.5)
    assert terms["r_avg"] == pytest.approx(1.0 * r_avg)
    assert terms["r_max"] == pytest.approx(0.5 * 1.0)
    assert terms["r_count"] == pytest.approx(0.1 * 1)  # only the first jump is >= 0.7
    assert terms["r_bonus"] == pytest.approx(0.2)
    assert total == pytest.approx(sum(terms.values()))


def test_backflip_stage1_by_hand():
    total, terms = rewards.stage1_reward("backflip", 0.2, 0.0, 0.0, 0.0, early=True, max_z=0.5,
                                         back_pitch=math.pi)
    h, th = 0.5, 0.5
    assert terms["r_h"] == pytest.approx(0.4 * h) and terms["r_theta"] == pytest.approx(0.4 * th)
    assert terms["r_h_theta"] == pytest.approx(h * th) and terms["r_bonus"] == 0.0
    _, terms = rewards.stage1_reward("backflip", 0.2, 0.0, 0.0, 0.0, early=False, max_z=0.9,
                                     back_pitch=7.0, landed=True)
    assert terms["r_h"] == pytest.approx(0.4) and terms["r_theta"] == pytest.approx(0.4)
    assert terms["r_bonus"] == pytest.approx(1.0)
    # the bonus pays a landed flip only: a full turn that ends on a knee without early end earns none
    _, terms = rewards.stage1_reward("backflip", 0.2, 0.0, 0.0, 0.0, early=False, max_z=0.9,
                                     back_pitch=7.0, landed=False)
    assert terms["r_bonus"] == 0.0
    _, terms = rewards.stage1_reward("backflip", 0.2, 0.0, 0.0, 0.0, early=True, max_z=0.9,
                                     back_pitch=7.0, landed=True)
    assert terms["r_bonus"] == 0.0


def test_backflip_stage1_bonus_follows_the_episode_success():
    """The env hands the reward its own success verdict: the bonus is paid exactly when the flip
    lands. The committed stage-1 flip (seed 1) lands most of its noisy evaluation episodes, not all."""
    import evaluate
    _, env, flip = evaluate.policy_env(os.path.join(HERE, "results", "backflip_springs", "seed1", "stage1.npz"))
    seen = set()
    for seed in range(1000, 1040):  # until a landed and a failed flip are both seen
        total, info, _ = go1_env.run_episode(env, flip, seed=seed)
        landed = info["metrics"]["success"]
        seen.add(landed)
        assert info["terms"]["r_bonus"] == (rewards.STAGE1["backflip"]["b"] if landed else 0.0)
        assert total == pytest.approx(sum(info["terms"].values()))
        if seen == {True, False}:
            break
    assert seen == {True, False}
    obs, info = env.reset(seed=0)
    done = False
    while not done:  # the homing pose held: no flip and no early end, still no bonus
        obs, r, term, trunc, info = env.step(env.home_action)
        done = term or trunc
    assert not info["metrics"]["success"] and info["terms"]["r_bonus"] == 0.0
    env.close()


def test_pronk_and_backflip_stage2_terms_by_hand():
    c = rewards.STAGE2["pronk"]
    assert rewards.r_p(10.0, c) == pytest.approx(2e-3 * math.exp(-0.5))
    p = [0.8, 0.8]
    assert rewards.r_j(p, c) == pytest.approx(4.0 * 0.8 * (1.0 + 0.5))
    assert rewards.r_j([0.8, 0.3], c) == 0.0  # the landed jump is below the threshold
    # p_sj of the jumps that rise 0.10 m, capped at 0.15 m rise and 0.4 m length; none if the one landing is lower
    assert rewards.pronk_jumps([(0.05, 0.5)], c) == [] and rewards.pronk_jumps(None, c) == []
    assert rewards.pronk_jumps([(0.3, 0.9)], c) == pytest.approx([1.0])
    assert rewards.pronk_jumps([(0.3, 0.9), (0.05, 0.3)], c) == []
    p_last = 0.3 * 0.1 / 0.15 + 0.7 * 0.5
    assert rewards.pronk_jumps([(0.3, 0.9), (0.09, 0.3), (0.1, 0.2)], c) == pytest.approx([1.0, p_last])
    total, terms = rewards.stage2_reward("pronk", 0.5, 0.0, 0.0, 0.2, np.zeros(6), 0.0, False, False, 0.8, 0.2,
                                         energy=0.0, landed_jumps=[(0.45, 0.6)])
    assert terms["r_j"] == pytest.approx(4.0 * 1.0 * (0.0 + 0.5)) and "r_d" not in terms and terms["r_bonus"] == 0.0
    assert terms["r_h"] == pytest.approx(0.01 * 0.5)
    # r_theta reads the trunk's tilt from upright (pitch and roll), not the pitch
    terms = rewards.stage2_reward("pronk", 0.5, 0.0, 0.0, 0.2, np.zeros(6), 0.3, False, False, 0.8, 0.2, tilt=0.1)[1]
    assert terms["r_theta"] == pytest.approx(0.02 * math.exp(-26.0 * 0.1))
    # the end: the bonus b when it ends upright at the time limit, -m (1 - t_n) for a fall; r_h only 0.45-0.6 m
    for h, early, t_n, bonus in ((0.4, False, 1.0, 10.0), (0.7, True, 0.25, -10.0 * 0.75), (0.7, True, 0.9, -1.0)):
        terms = rewards.stage2_reward("pronk", h, 0.0, 0.0, 0.2, np.zeros(6), 0.0, True, early, 0.8, 3.0, t_n=t_n)[1]
        assert terms["r_bonus"] == pytest.approx(bonus) and terms["r_h"] == 0.0
    cb = rewards.STAGE2["backflip"]
    total, terms = rewards.stage2_reward("backflip", 0.6, 0.0, 0.0, 0.0, np.zeros(6), -math.pi, True, False,
                                         1.0, 0.0, back_pitch=math.pi, max_back_pitch=2 * math.pi)
    assert terms["r_theta"] == pytest.approx(1e-2 * 0.5)
    assert terms["r_bonus"] == pytest.approx(1.0 * 1.0 * 1.0)
    assert "r_d" not in terms


def test_backflip_success_needs_a_full_turn():
    """Standing still is no back-flip, though it ends upright without early termination."""
    env = Go1Env("backflip", obs_noise=False)
    info = go1_env.run_episode(env, _Hold(env.home_action), seed=0)[1]
    assert info["reason"] == "time limit" and env.upright() > 0.95  # truncated, not terminated
    assert info["metrics"]["success"] is False
    env.close()


class _Hold:
    def __init__(self, action):
        self.action = action

    def reset(self):
        pass

    def act(self, obs, info):
        return self.action, False


def test_stage2_env_rewards_for_all_tasks():
    for task in ("pronk", "backflip"):
        env = Go1Env(task, obs_noise=False, reward_stage=2, flight_flag=True)
        env.reset()
        for k in range(20):
            _, r, te, tr, info = env.step(np.sin(0.3 * k) * np.ones(6))
            assert math.isfinite(r) and r == pytest.approx(sum(info["terms"].values()))
        env.close()



@pytest.mark.parametrize("rule", ["once", "table_iv"])
def test_jump_forward_travel_paid(monkeypatch, rule):
    # Jump forward's r_d. once (rewards.py's change to Table IV): nothing but on the step of the first
    # touchdown, where it is k_d times the flight's length, the distance the evaluation reports;
    # Table IV: k_d = 1.52e-2 times the travel x - x0 at every step
    c = rewards.STAGE2["jump_forward"] | (dict(d_at_touchdown=False, k_d=1.52e-2) if rule == "table_iv" else {})
    monkeypatch.setitem(rewards.STAGE2, "jump_forward", c)
    # the committed stage-1 jump drives: it lands about 0.86 m ahead
    arrays, meta = go1_env.load_policy(os.path.join(HERE, "results/jump_forward_springs/seed1/stage1.npz"))
    springs = meta["robot"] == "springs"
    env = Go1Env("jump_forward", springs=springs, obs_noise=False, reward_stage=2, flight_flag=True)
    paid, landings = [], [0]

    def check(info):
        if "terms" not in info:  # the reset
            return
        paid.append(info["terms"]["r_d"])
        landings.append(len(env.apex_heights))
        if rule == "table_iv":
            assert paid[-1] == pytest.approx(c["k_d"] * min(max(env.x - env.x0, 0.0), c["d_max"]))
        elif landings[-2:] == [0, 1]:  # the step of the first touchdown, and only that one
            assert paid[-1] == pytest.approx(c["k_d"] * env.jump_distances[0])
        else:
            assert paid[-1] == 0.0

    info = go1_env.run_episode(env, go1_env.policy_controller(arrays, meta, env), seed=0, on_step=check)[1]
    env.close()
    m, nonzero = info["metrics"], [r for r in paid if r]
    assert m["jumps"] >= 1 and m["distance"] > 0.3
    if rule == "table_iv":  # paid while the trunk moves on
        assert len(nonzero) > 50 and len(set(nonzero)) > 10
    else:  # one payment: the evaluation's distance
        assert nonzero == [pytest.approx(c["k_d"] * m["distance"])]


def test_jump_in_place_drift_paid_once_at_the_touchdown():
    # Jump in place's r_d (rewards.py's change to Table IV): nothing but on the step of the first
    # touchdown, where it is g_d of the travel then, times the jump's height over h_min
    arrays, meta = go1_env.load_policy(os.path.join(HERE, "results/jump_in_place_springs/seed1/stage1.npz"))
    env = Go1Env("jump_in_place", obs_noise=False, reward_stage=2, flight_flag=True)
    c, paid = rewards.STAGE2["jump_in_place"], []

    def check(info):
        if "terms" in info and info["terms"]["r_d"] != 0.0:
            d, h_n = abs(env.first_landing_forward), (env.m_max_z - c["h_min"]) / (c["h_max"] - c["h_min"])
            assert len(env.apex_heights) == 1 and info["terms"]["r_d"] == pytest.approx(
                c["a_d"] * math.exp(-c["b_d"] * d) * h_n)
            paid.append(env.t)

    info = go1_env.run_episode(env, go1_env.policy_controller(arrays, meta, env), seed=0, on_step=check)[1]
    env.close()
    assert info["metrics"]["jumps"] >= 1 and len(paid) == 1 and paid[0] < env.max_steps - 10


def test_env_pays_the_changed_stage1_reward(monkeypatch):
    # The same jump (the committed stage-1 forward jump, no noise) under the table's constants and
    # under h_f = 0.6, d_f = 2.0 (a student's edit of rewards.py): the motion is the same, and each
    # end reward is Eq. (7) plus the bonus with its own constants
    arrays, meta = go1_env.load_policy(os.path.join(HERE, "results/jump_forward_springs/seed1/stage1.npz"))
    springs = meta["robot"] == "springs"
    paid, motion, table = {}, {}, rewards.STAGE1["jump_forward"]
    for reward in ("", "h_max=0.6,d_max=2.0"):
        c = table if not reward else dict(table, h_max=0.6, d_max=2.0)
        monkeypatch.setitem(rewards.STAGE1, "jump_forward", c)
        env = Go1Env("jump_forward", springs=springs, obs_noise=False)
        total, info = go1_env.run_episode(env, go1_env.policy_controller(arrays, meta, env), seed=0)[:2]
        h_n, d_n = rewards.normalise(env.m_max_z - env.z0, c["h_max"]), rewards.normalise(env.m_max_forward, c["d_max"])
        early = info["reason"] != "time limit"
        g_theta = rewards.gauss_kernel(env.m_max_abs_pitch, c["a_theta"], c["b_theta"])
        r_end = (g_theta + c["c_d"] * d_n + c["c_h"]) * h_n
        r_bonus = -(c["q"] + c["m"] * (h_n + d_n)) if early else c["b"] * (h_n + d_n)  # Eq. (7)
        assert total == pytest.approx(r_end + r_bonus)
        paid[reward], motion[reward] = total, (env.m_max_z, env.m_max_forward)
        env.close()
    assert motion[""] == motion["h_max=0.6,d_max=2.0"]
    assert paid[""] != pytest.approx(paid["h_max=0.6,d_max=2.0"])


@pytest.mark.parametrize("h_until_landing", [True, False])
def test_jump_in_place_height_stops_paying_at_the_first_landing(monkeypatch, h_until_landing):
    # ppo.py --h-until-landing: r_h pays the trunk height until the first jump lands, nothing after.
    # h_min 0.2 here, so that the standing robot after the landing would be paid without the flag
    c = dict(rewards.STAGE2["jump_in_place"], h_min=0.2)
    monkeypatch.setitem(rewards.STAGE2, "jump_in_place", c)
    # the committed rigid stage-1 jump drives: one jump, then it stands
    arrays, meta = go1_env.load_policy(os.path.join(HERE, "results/jump_in_place_rigid/seed1/stage1.npz"))
    springs = meta["robot"] == "springs"
    env = Go1Env("jump_in_place", springs=springs, obs_noise=False, reward_stage=2, flight_flag=True,
                 h_until_landing=h_until_landing)
    before, after = [], []

    def check(info):
        if "terms" not in info:  # the reset
            return
        paid = c["a_h"] * env.z if c["h_min"] <= env.z <= c["h_max"] else 0.0
        if env.first_landing_forward is None:
            before.append(paid)
        else:
            after.append(paid)
            paid = 0.0 if h_until_landing else paid
        assert info["terms"]["r_h"] == pytest.approx(paid)

    info = go1_env.run_episode(env, go1_env.policy_controller(arrays, meta, env), seed=0, on_step=check)[1]
    env.close()
    assert info["metrics"]["jumps"] >= 1 and len(after) > 10
    assert max(before) > 0.0 and max(after) > 0.0  # the test saw r_h paid both before and after


# --- domain randomisation (paper Table II) ----------------------------------------------------------
def test_randomization_reproducible_and_in_range():
    draws = []
    for _ in range(2):
        env = Go1Env("jump_in_place", randomize=True, seed=7, obs_noise=False)
        draws.append([env.reset()[1]["randomization"] for _ in range(3)])
        env.close()
    assert draws[0] == draws[1]
    assert draws[0][0] != draws[0][1]
    for d in draws[0]:
        for name, (nominal, lo, hi) in go1_env.RANDOMIZATION.items():
            vals = np.atleast_1d(d[name])
            assert np.all((lo <= vals) & (vals <= hi)), name


def test_randomization_payload_adds_weight():
    env = Go1Env("jump_in_place", randomize=True, seed=11, obs_noise=False)
    _, info = env.reset()
    rand = info["randomization"]
    legs = sum((s - 1.0) * m for s, m in zip(rand["leg_mass_scale"], [0.591, 0.92, 0.131, 0.06] * 4))
    assert total_mass(env) == pytest.approx(12.012 + legs + rand["payload_mass"], abs=1e-3)
    assert rand["payload_mass"] > 0.5
    for _ in range(100):
        _, _, te, _, info = env.step(env.home_action)
        assert not te
    # standing: the feet carry the whole weight, payload included
    assert sum(info["foot_forces"]) == pytest.approx(total_mass(env) * 9.81, rel=0.05)
    env.close()


def _crouch_push_jump(env):
    """A fixed crouch-then-push action sequence; -> (max trunk height, final pitch)."""
    env.reset(seed=0)
    crouch = env.home_action + np.array([0.0, 0.3, -0.4, 0.0, 0.3, -0.4])
    push = env.home_action + np.array([0.0, -0.5, 0.8, 0.0, -0.5, 0.8])
    top = 0.0
    for k in range(120):
        _, _, te, _, info = env.step(np.clip(crouch if k < 40 else push if k < 55 else env.home_action, -1, 1))
        top = max(top, info["pos"][2])
        if te:
            break
    return top, info["pitch"]


def test_randomization_payload_is_part_of_the_rigid_trunk():
    """A payload rides as a fixed link: 10 g leaves a jump as it was, 3 kg does not."""
    def robot(mass):
        r = {k: ([v[0]] * 16 if k == "leg_mass_scale" else v[0]) for k, v in go1_env.RANDOMIZATION.items()}
        r.update(payload_mass=mass, payload_x=0.1, payload_z=0.05)
        env = Go1Env("jump_in_place", obs_noise=False)
        env._build_world(r)
        return env
    nominal = Go1Env("jump_in_place", obs_noise=False)
    top0, pitch0 = _crouch_push_jump(nominal)
    assert top0 > 0.45  # the sequence does leave the ground
    light, heavy = robot(0.01), robot(3.0)
    assert total_mass(light) == pytest.approx(total_mass(nominal) + 0.01)
    top_light, pitch_light = _crouch_push_jump(light)
    assert top_light == pytest.approx(top0, abs=2e-3) and pitch_light == pytest.approx(pitch0, abs=5e-3)
    top_heavy, _ = _crouch_push_jump(heavy)
    assert top_heavy < top0 - 0.02
    for env in (nominal, light, heavy):
        env.close()


def test_ars_non_finite_update_stops_and_keeps_checkpoint(tmp_path):
    run = tmp_path / "run"
    out = run_script("ars.py", "--n-directions", "2", "--n-top", "1", "--workers", "1",
                     "--step-size", "1e308", "--max-env-steps", "20000", "--run-dir", str(run))
    assert out.returncode == 2 and "non-finite" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    # nothing non-finite was saved: no checkpoint or policy from the failed iteration
    assert not (run / "checkpoint.npz").exists() and not (run / "policy.npz").exists()


def test_a_shorter_budget_is_the_same_run_stopped_earlier(tmp_path):
    # a budget only stops a run: no step-size schedule and no seed depends on it (with restarts, each
    # restart's share is restart_frac of the budget, so this test runs one search)
    import csv
    keys = ["iteration", "env_steps", "mean_return", "max_return", "select_return"]
    rows = {}
    for budget in ("1251", "3601"):  # an iteration: 4 episodes and 1 scoring episode, 1,250 steps in the first
        out = run_script(*_ars_args(tmp_path / f"ars{budget}", "--max-env-steps", budget, "--workers", "1",
                                    "--select-every", "1", "--select-episodes", "1"))
        assert out.returncode == 0, out.stderr
        rows[budget] = [[r[k] for k in keys] for r in _progress(tmp_path / f"ars{budget}")]
    assert 2 == len(rows["1251"]) < len(rows["3601"]) and rows["3601"][:2] == rows["1251"]
    init = _stage1_file(tmp_path / "s1.npz")
    keys = ["update", "env_steps", "mean_return", "imitation_error", "pg_loss", "v_loss", "select_return"]
    for budget in ("512", "1024"):
        out = run_script(*_ppo(init), "--finetune-steps", budget,
                         "--rollout-steps", "256", "--minibatch", "64", "--epochs", "1", "--workers", "1",
                         "--select-every", "1", "--select-episodes", "1", "--run-dir", str(tmp_path / f"ppo{budget}"))
        assert out.returncode == 0, out.stderr
        rows[budget] = [[r[k] for k in keys] for r in csv.DictReader(open(tmp_path / f"ppo{budget}" / "progress.csv"))]
    assert 2 == len(rows["512"]) < len(rows["1024"]) and rows["1024"][:2] == rows["512"]


def test_ppo_non_finite_learning_stops_and_keeps_checkpoint(tmp_path):
    init = _stage1_file(tmp_path / "s1.npz")
    run = tmp_path / "run"
    out = run_script(*_ppo(init), "--lr", "1e30", "--finetune-steps", "2048",
                     "--rollout-steps", "256", "--minibatch", "64", "--epochs", "2", "--workers", "1",
                     "--run-dir", str(run))
    assert out.returncode == 2 and "non-finite" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
    assert not (run / "policy.npz").exists() and not (run / "checkpoint.pt").exists()


def test_worker_pool_results_in_job_order_and_the_shortest_enough_prefix():
    class Sleeper:  # a stand-in world: job k takes a moment that depends on k, answers k
        def close(self):
            pass

    def work(env, k):
        import time as _time
        _time.sleep(0.01 * ((k * 7) % 3))
        return k
    with common.WorkerPool(3, lambda: Sleeper(), work) as pool:
        assert pool.run(range(10)) == list(range(10))
        import itertools
        got = pool.run(itertools.count(), enough=lambda res: sum(res) >= 10)  # endless jobs
        assert got == [0, 1, 2, 3, 4]
        assert pool.run(range(3)) == [0, 1, 2]  # nothing of the last run is left in the pipes


# --- seeds apart, exact resume, kills, full disks, policy files that keep their robot -------------------
def test_training_and_selection_seeds_never_meet_evaluation_seeds():

    evaluation = set(range(1000, 1040)) | set(range(5000, 5100))
    sets = {}
    for seed in (1, 2, 3):
        sets["ars_train", seed] = {common.train_seed(seed, "ars_train", it, j) for it in range(300) for j in range(34)}
        sets["ars_select", seed] = set(ars.select_seeds(seed, 32))
        sets["ppo_rollout", seed] = {common.train_seed(seed, "ppo_rollout", phase, u, j)
                                     for phase, n in ((0, 16), (1, 600)) for u in range(n) for j in range(20)}
        sets["ppo_select", seed] = {common.train_seed(seed, "ppo_select", e) for e in range(32)}
    union, total = set(), 0
    for key, seeds in sets.items():
        assert min(seeds) >= 2 ** 63, key  # never a small integer, as evaluation seeds are
        assert not seeds & evaluation, key
        union |= seeds
        total += len(seeds)
    assert len(union) == total  # no two roles, and no two run seeds, share an episode


def _checkpoint_update(run):
    import torch
    try:
        return int(torch.load(run / "checkpoint.pt", weights_only=True)["update"])
    except Exception:  # not written yet
        return -1


def _kill_when(proc, condition, timeout=120):
    import signal
    import time as _time
    deadline = _time.time() + timeout
    while not condition() and _time.time() < deadline and proc.poll() is None:
        _time.sleep(0.002)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()


def _same_stage2_files(a, b):
    import csv
    skip = ("wall_time", "learn_frac")
    rows = [[{k: v for k, v in r.items() if k not in skip} for r in csv.DictReader(open(d / "progress.csv"))]
            for d in (a, b)]
    assert rows[0] == rows[1]
    pa, pb = (go1_env.load_policy(str(d / "policy.npz"))[0] for d in (a, b))
    assert sorted(pa) == sorted(pb) and all(np.array_equal(pa[k], pb[k]) for k in pa)
    return rows[0]


def test_ppo_killed_at_any_update_and_resumed_is_the_uninterrupted_run(tmp_path):
    init, kill_after = _stage1_file(tmp_path / "s1.npz"), 3  # update 3 is one that --select-every 2 skips
    flags = [*_ppo(init), "--finetune-steps", "2048", "--rollout-steps", "256", "--minibatch", "64", "--epochs", "1",
             "--workers", "1", "--select-every", "2", "--select-episodes", "1"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert run_script(*flags, "--run-dir", str(whole)).returncode == 0
    for attempt in range(3):  # a very slow machine may run past the update before the kill lands
        proc = subprocess.Popen(_command(*flags, "--run-dir", str(cut), "--overwrite"), cwd=HERE,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        _kill_when(proc, lambda: _checkpoint_update(cut) >= kill_after)
        if _checkpoint_update(cut) == kill_after:
            break
    assert _checkpoint_update(cut) == kill_after
    out = run_script(*flags, "--run-dir", str(cut), "--resume")
    assert out.returncode == 0, out.stderr
    assert f"resuming {cut} at update {kill_after}" in out.stdout
    rows = _same_stage2_files(whole, cut)
    assert len(rows) >= 4  # --select-every 2 scores every second update, and the last
    n = len(rows)
    scored = [k for k in range(1, n + 1) if k % 2 == 0 or k == n]
    assert [i for i, r in enumerate(rows, 1) if r["select_return"]] == scored
    # a resume with other settings is refused, in one line that names the first difference
    out = run_script(*flags, "--run-dir", str(cut), "--resume", "--lr", "1e-3")
    assert out.returncode == 2 and "Traceback" not in out.stderr and len(out.stderr.strip().splitlines()) == 1
    assert "has lr=0.0002, not 0.001" in out.stderr
    # and so is one whose stage-1 file is another one now: the config records the file's digest
    go1_env.save_policy(init, dict(go1_env.load_policy(init)[0], b=np.zeros(6)), 1, "jump_in_place", "springs",
                        {"spring_params": go1_env.robot_config(SpringParams())})
    out = run_script(*flags, "--run-dir", str(cut), "--resume")
    assert out.returncode == 2 and "has init_sha256=" in out.stderr and len(out.stderr.strip().splitlines()) == 1
    saved = json.load(open(cut / "config.json"))  # the saved settings stay, reward constants included
    assert saved["lr"] == 2e-4 and saved["rewards"] == rewards.STAGE2["jump_in_place"]
    # and the world is built on the rewards the config records, in the workers too (not re-read from rewards.py)
    import ppo
    other = dict(saved["rewards"], a_d=0.5)
    env = ppo.RolloutWorker(dict(saved, rewards=other), go1_env.load_policy(init)[0]).env
    assert env.reward_c == other and env.reward_c != rewards.STAGE2["jump_in_place"]
    env.close()


def _cloning_round(run):  # the cloning rounds a checkpoint holds as done; -1: none, or the cloning is over
    import torch
    try:
        return int(torch.load(run / "checkpoint.pt", weights_only=True)["cloning"]["round"])
    except Exception:
        return -1


def test_ppo_killed_in_the_cloning_and_resumed_is_the_uninterrupted_run(tmp_path):
    init = _stage1_file(tmp_path / "s1.npz")
    flags = [*_ppo(init), "--bc-steps", "1500", "--bc-rounds", "3", "--bc-epochs", "2", "--bc-select", "--bc-decay",
             "--select-every", "1", "--select-episodes", "1", "--finetune-steps", "512", "--rollout-steps", "256",
             "--minibatch", "64", "--epochs", "1", "--workers", "1"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert run_script(*flags, "--run-dir", str(whole)).returncode == 0
    for attempt in range(3):  # a very slow machine may finish the cloning before the kill lands
        proc = subprocess.Popen(_command(*flags, "--run-dir", str(cut), "--overwrite"), cwd=HERE,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
        _kill_when(proc, lambda: _cloning_round(cut) >= 1)
        if _cloning_round(cut) in (1, 2):
            break
    done = _cloning_round(cut)
    assert done in (1, 2)
    out = run_script(*flags, "--run-dir", str(cut), "--resume")
    assert out.returncode == 0, out.stderr
    assert f"resuming {cut} at cloning round {done + 1}" in out.stdout
    assert f"behaviour cloning round {done}/3" not in out.stdout and "behaviour cloning round 3/3" in out.stdout
    _same_stage2_files(whole, cut)


def test_a_run_killed_before_its_first_checkpoint_starts_again_on_resume(tmp_path):
    init = _stage1_file(tmp_path / "s1.npz")
    flags = [*_ppo(init), "--finetune-steps", "512", "--rollout-steps", "256",
             "--minibatch", "64", "--epochs", "1", "--workers", "1", "--bc-steps", "600", "--bc-rounds", "2"]
    whole, cut = tmp_path / "whole", tmp_path / "cut"
    assert run_script(*flags, "--run-dir", str(whole)).returncode == 0
    proc = subprocess.Popen(_command(*flags, "--run-dir", str(cut)), cwd=HERE, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, start_new_session=True)
    _kill_when(proc, lambda: (cut / "config.json").exists())  # killed in the behaviour cloning
    assert not (cut / "checkpoint.pt").exists()
    out = run_script(*flags, "--run-dir", str(cut), "--resume")
    assert out.returncode == 0, out.stderr
    assert "no checkpoint yet: starting from the beginning" in out.stdout
    _same_stage2_files(whole, cut)
    # ARS, killed in its first iteration, likewise
    a, b = tmp_path / "ars_whole", tmp_path / "ars_cut"
    assert run_script(*_ars_args(a, "--max-env-steps", "1201", "--workers", "1")).returncode == 0
    b.mkdir()
    common.write_json(str(b / "config.json"), json.load(open(a / "config.json")) | {"run_dir": str(b)})
    out = run_script(*_ars_args(b, "--max-env-steps", "1201", "--workers", "1", "--resume"))
    assert out.returncode == 0, out.stderr
    ca, cb = np.load(a / "checkpoint.npz"), np.load(b / "checkpoint.npz")
    assert np.array_equal(ca["c0_theta"], cb["c0_theta"]) and np.array_equal(ca["c0_norm_m2"], cb["c0_norm_m2"])


def test_progress_csv_keeps_the_whole_rows_up_to_the_checkpoint(tmp_path):
    path, names = str(tmp_path / "progress.csv"), ["update", "mean_return", "select_return"]
    common.write_progress(path, names, [{"update": u, "mean_return": u / 10} for u in (1, 2, 3)])
    with open(path, "a") as f:
        f.write("1")  # half a row (a kill during an older version's append)
    rows = common.read_progress(path, "update", 2)  # row 3 is past the checkpoint
    assert [(r["update"], r["mean_return"], r["select_return"]) for r in rows] == [("1", "0.1", ""), ("2", "0.2", "")]
    common.write_progress(path, names, rows + [{"update": 3, "select_return": 1.5}])
    assert [r["select_return"] for r in common.read_progress(path, "update", 9)] == ["", "", "1.5"]
    assert common.read_progress(str(tmp_path / "none.csv"), "update", 9) == []


def test_write_file_failure_is_one_line_and_leaves_the_old_file(tmp_path):
    import errno
    path = str(tmp_path / "checkpoint.npz")
    common.write_file(path, lambda f: f.write(b"old"))

    def full_disk(f):
        f.write(b"half of the new")
        raise OSError(errno.ENOSPC, "No space left on device")
    with pytest.raises(RuntimeError) as e:
        common.write_file(path, full_disk)
    assert str(e.value) == f"no space left on device while writing {path}; the last checkpoint is intact"
    assert open(path, "rb").read() == b"old" and os.listdir(tmp_path) == ["checkpoint.npz"]


@pytest.mark.parametrize("learner", ["ars", "ppo", "evaluate"])
def test_a_full_disk_stops_with_one_line_and_the_last_checkpoint_intact(tmp_path, monkeypatch, capsys, learner):
    import errno
    import evaluate
    import ppo
    run = tmp_path / "run"

    class FullDisk:  # a file on a disk that fills up half way through the second write of `name`
        def __init__(self, f):
            self.f = f

        def write(self, data):
            self.f.write(data[:len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, attr):
            return getattr(self.f, attr)

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

    def disk_open(path, *a, **kw):
        f = open(path, *a, **kw)
        return FullDisk(f) if path.endswith(name + ".tmp") and os.path.exists(run / name) else f
    init = _stage1_file(tmp_path / "s1.npz")
    if learner == "ars":
        name, main = "checkpoint.npz", lambda a: ars.main(_cli("ars.py", a))
        argv = _ars_args(run, "--max-env-steps", "4000", "--workers", "1", "--select-every", "1",
                         "--select-episodes", "1")[1:]
    elif learner == "ppo":
        name, main = "checkpoint.pt", lambda a: ppo.main(_cli("ppo.py", a))
        argv = [*_ppo(init)[1:], "--finetune-steps", "1024", "--rollout-steps", "256",
                "--minibatch", "64", "--epochs", "1", "--workers", "1", "--run-dir", str(run)]
    else:
        run.mkdir()
        (run / "e.json").write_text("{}")
        name, main = "e.json", evaluate.main
        argv = [init, "--episodes", "1", "--json", str(run / "e.json")]
    monkeypatch.setattr(common, "open", disk_open, raising=False)
    with pytest.raises(SystemExit) as e:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and len(err) == 1, err
    assert err[0].endswith(f"no space left on device while writing {run / name}"
                           + ("" if learner == "evaluate" else "; the last checkpoint is intact"))
    assert not [f for f in os.listdir(run) if "tmp" in f]
    monkeypatch.undo()
    if learner == "ars":
        assert int(np.load(run / name)["c0_iteration"]) == 1
        assert go1_env.load_policy(str(run / "policy.npz"))[0]["W"].shape == (6, OBS_DIM)
        ars.main(_cli("ars.py", argv + ["--resume"]))  # space freed: the run continues
        assert int(np.load(run / name)["c0_iteration"]) >= 3
    elif learner == "ppo":
        assert _checkpoint_update(run) == 1
        ppo.main(_cli("ppo.py", argv + ["--resume"]))
        assert _checkpoint_update(run) >= 3
    else:
        assert (run / "e.json").read_text() == "{}"


def test_a_policy_file_keeps_its_robot(tmp_path, monkeypatch, capsys):
    # the course's spring exercise changes springs.py's defaults: a file keeps the robot it was trained on
    import dataclasses
    import evaluate
    path = os.path.join(HERE, "results/jump_in_place_springs/seed1/stage1.npz")
    committed_file = os.path.join(HERE, "results/jump_in_place_springs/seed1/eval_stage1.json")
    committed = json.load(open(committed_file))["episodes"][0]

    trained = go1_env.load_policy(path)[1]["config"]["spring_params"]
    other = trained["k_calf"] + 15.0

    @dataclasses.dataclass
    class Stiffer(SpringParams):
        k_calf: float = other
    monkeypatch.setattr(go1_env, "SpringParams", Stiffer)
    rep = evaluate.evaluate(path, episodes=1, seed=1000)
    assert rep["episodes"][0]["max_height"] == committed["max_height"] and rep["episodes"][0]["success"]
    assert rep["spring_params"] == trained
    assert capsys.readouterr().err == ""
    # a spring flag that differs from the file's: evaluated on that robot, with a note naming it
    rep = evaluate.evaluate(path, episodes=1, seed=1000, springs={"k_calf": other})
    assert rep["episodes"][0]["max_height"] != committed["max_height"] and rep["spring_params"]["k_calf"] == other
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"k_calf={other:g} (trained with {trained['k_calf']:g})" in err[0]
    # a springs file that does not record its springs is refused, not run on springs.py's defaults
    params, meta = go1_env.load_policy(path)
    del meta["config"]["spring_params"]
    old = str(tmp_path / "old.npz")
    go1_env.save_policy(old, params, 1, meta["task"], meta["robot"], meta["config"])
    with pytest.raises(go1_env.PolicyFileError, match="does not record its springs"):
        evaluate.evaluate(old, episodes=1, seed=1000)
    # the rigid robot has no springs to set
    with pytest.raises(ValueError, match="are for the springs robot"):
        evaluate.evaluate(os.path.join(HERE, "results/jump_in_place_rigid/seed1/stage1.npz"), 1,
                          springs={"k_calf": 30.0})


def test_a_chain_killed_at_any_point_continues_to_the_same_files(tmp_path):
    # run_all.sh started again with the same RUN continues every unfinished run: killed in stage 1's
    # first iteration, right as its run ends, in stage 2's behaviour cloning and right as it ends
    import csv
    env = dict(os.environ, SMOKE="1", STAGES="stage1 stage2", MOTIONS="jump_in_place_springs")

    def chain(run):
        return subprocess.Popen(["bash", "run_all.sh"], cwd=HERE, env=dict(env, RUN=str(run)),
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, start_new_session=True)
    assert chain(tmp_path / "whole").wait(timeout=300) == 0
    m = tmp_path / "cut" / "jump_in_place_springs" / "seed1"

    def log_says_done(name):
        return lambda: (m / name).exists() and "done:" in (m / name).read_text()
    for point in (lambda: (m / "stage1" / "config.json").exists(), log_says_done("stage1.log"),
                  lambda: (m / "stage2" / "config.json").exists(), log_says_done("stage2.log")):
        _kill_when(chain(tmp_path / "cut"), point, timeout=300)
    assert chain(tmp_path / "cut").wait(timeout=300) == 0
    a, b = (tmp_path / run / "results" / "jump_in_place_springs" / "seed1" for run in ("whole", "cut"))
    pa, pb = go1_env.load_policy(str(a / "stage1.npz"))[0], go1_env.load_policy(str(b / "stage1.npz"))[0]
    assert all(np.array_equal(pa[k], pb[k]) for k in ("W", "b", "obs_mean", "obs_std"))
    ta, tb = (go1_env.load_policy(str(d / "stage2.npz"))[0] for d in (a, b))
    assert sorted(ta) == sorted(tb) and all(np.array_equal(ta[k], tb[k]) for k in ta)
    for f in ("stage1_progress.csv", "stage2_progress.csv"):
        rows = [[{k: v for k, v in r.items() if k not in ("wall_time", "learn_frac")}
                 for r in csv.DictReader(open(d / f))] for d in (a, b)]
        assert rows[0] == rows[1] and rows[0], f


def test_ars_restarts_continue_the_best_scored_search(tmp_path):
    run = tmp_path / "run"
    out = run_script("ars.py", "--n-directions", "2", "--n-top", "1", "--workers", "2",
                     "--max-env-steps", "9000", "--restarts", "3", "--restart-frac", "0.2", "--select-every", "2",
                     "--select-episodes", "1", "--run-dir", str(run))
    assert out.returncode == 0, out.stderr
    rows = _progress(run)
    own, phase, prev = {0: 0, 1: 0, 2: 0}, [], 0  # each search's own steps; where each row falls
    for r in rows:
        c, steps = int(r["search"]), int(r["env_steps"])
        restarting = own[c] < 0.2 * 9000
        own[c] += steps - prev
        prev = steps
        phase.append((c, restarting))
        if restarting and own[c] >= 0.2 * 9000:
            assert r["select_return"], "a restart is scored when its share of the budget is spent"
    restarts = [c for c, restarting in phase if restarting]
    assert restarts == sorted(restarts) and set(restarts) == {0, 1, 2}  # 0, then 1, then 2
    best = {c: max(float(r["select_return"]) for r, (cc, rs) in zip(rows, phase) if cc == c and rs
                   and r["select_return"]) for c in range(3)}
    continued = {c for c, restarting in phase if not restarting}
    assert continued == {max(range(3), key=lambda c: (best[c], -c))}  # then only the best-scored one
    meta = go1_env.load_policy(str(run / "policy.npz"))[1]["config"]
    assert meta["selected_score"] == pytest.approx(max(float(r["select_return"]) for r in rows if r["select_return"]))


def test_early_stopping_rule_on_a_hand_made_score_sequence():
    import ppo
    assert not ppo.early_stop([1.0, 0.5, 0.4], 0)  # patience 0: never
    assert not ppo.early_stop([1.0, 0.5], 2)  # not yet patience scorings after the best
    assert ppo.early_stop([1.0, 0.5, 0.4], 2)
    assert ppo.early_stop([1.0, 0.5, 1.0], 2)  # an equal score is no improvement
    assert not ppo.early_stop([1.0, 0.5, 1.1], 2)
    assert not ppo.early_stop([0.1, 0.2, 0.3, 0.2], 2)
    assert ppo.early_stop([0.1, 0.3, 0.2, 0.25], 2)


def test_gui_without_a_display_is_a_one_line_error():
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    policy = os.path.join(HERE, "results/jump_in_place_springs/seed1/stage1.npz")
    out = subprocess.run([sys.executable, "evaluate.py", policy, "--gui"], cwd=HERE, env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 2
    assert out.stderr.strip().splitlines() == ["evaluate.py: error: --gui needs a display (DISPLAY is not set); "
                                               "without one, use --gif instead"]


def test_compare_reports_medians_and_paired_differences():
    import evaluate
    p = os.path.join(HERE, "results")
    # three files a group, so that a median is not a mean
    a = [os.path.join(p, n, "seed1", "stage1.npz")
         for n in ("jump_in_place_springs", "jump_forward_springs", "backflip_springs")]
    b = [os.path.join(p, n, "seed1", "stage1.npz")
         for n in ("jump_in_place_rigid", "jump_forward_rigid", "backflip_rigid")]
    h = {f: evaluate.evaluate(f, 1)["summary"]["max_height"]["mean"] for f in a + b}
    lines, means, _ = evaluate.compare([a, b], episodes=1)
    assert len(lines) == 4 and lines[1].startswith("group 1 (3)") and lines[3].startswith("group 2 - group 1")
    assert [m["max_height"]["mean"] for m in means[1]] == [h[f] for f in b]
    diffs = [h[y] - h[x] for x, y in zip(a, b)]
    assert lines[3].split()[5:8] == [f"{np.median(diffs):+.3f}", f"[{min(diffs):+.3f},", f"{max(diffs):+.3f}]"]
    assert lines[2].split()[3] == f"{np.median([h[f] for f in b]):+.3f}"
    assert np.median(diffs) != np.mean(diffs)
    with pytest.raises(ValueError, match="one file per training seed"):
        evaluate.compare([a, b[:1]], episodes=1)
    with pytest.raises(ValueError, match="names 1 groups"):
        evaluate.compare([a, b], episodes=1, labels=["k 30"])


def test_compare_writes_its_json_and_figure(tmp_path, capsys):
    import evaluate
    p = os.path.join(HERE, "results")
    a, b = (os.path.join(p, f"jump_in_place_{robot}", "seed1", "stage1.npz") for robot in ("springs", "rigid"))
    out, fig = str(tmp_path / "c.json"), str(tmp_path / "c.png")
    evaluate.main(["--compare", a, b, "--labels", "springs,rigid", "--episodes", "1", "--json", out, "--plot", fig])
    printed = capsys.readouterr().out.splitlines()
    assert printed[2].startswith("springs (1)") and printed[4].startswith("rigid - springs")
    saved = json.load(open(out))
    assert [g["label"] for g in saved["groups"]] == ["springs", "rigid"] and saved["groups"][1]["files"] == [b]
    h = saved["groups"][1]["summaries"][0]["max_height"]["mean"]
    assert h == evaluate.evaluate(b, 1)["summary"]["max_height"]["mean"]
    assert open(fig, "rb").read(8) == b"\x89PNG\r\n\x1a\n"


DELETED_SETTINGS = {"reward": "", "rand_level": 1.0, "policy": "linear", "d_flight": False, "ent_coef": 0.0,
                    "imitation_steps": 0, "freeze_norm": True, "gamma_imitation": 0.9, "imitation_target": 0.1,
                    "w_a": 0.1, "w_b": 2.0}
# a run from before a setting came: its value then
ADDED_SETTINGS = {1: {"low_pass": True, "selector": True, "hidden": 0}, 2: {"bc_decay": False, "critic_roll": False}}


def test_the_committed_runs_of_a_task_share_one_recipe():
    # every committed config of one task and stage agrees on every setting but the robot (its springs
    # included), the seed and the file paths, the reward constants included; the springs robot is
    # springs.py's own in every run; and what they agree on is today's recipe and reward table
    import glob
    robot_keys = {"robot", "spring_params", "k_hip", "k_thigh", "k_calf", "spring_damping"}
    groups = {}
    for path in glob.glob(os.path.join(HERE, "results", "*", "seed*", "stage*_config.json")):
        c = json.load(open(path))
        if c["robot"] == "springs":
            assert c["spring_params"] == dataclasses.asdict(SpringParams()), path
        for key, value in DELETED_SETTINGS.items():  # a run from before an option went: it had today's behaviour
            assert c.pop(key, value) == value, (path, key)
        c = ADDED_SETTINGS[c["stage"]] | c
        setting = {k: v for k, v in c.items() if k not in robot_keys | {"seed", "run_dir", "init", "init_sha256"}}
        import ppo
        learner, table = (ars, rewards.STAGE1) if c["stage"] == 1 else (ppo, rewards.STAGE2)
        recipe = vars(learner.config(task=c["task"]))
        recipe = {k: v for k, v in recipe.items() if k not in set(common.RUN) | {"init"}}
        assert {k: c[k] for k in recipe} == recipe, path
        assert c["rewards"] == table[c["task"]], path
        groups.setdefault((c["task"], c["randomize"], os.path.basename(path)), []).append((path, setting))
    assert groups, "no committed recipe runs"
    for key, runs in groups.items():
        for path, setting in runs[1:]:
            first_path, first = runs[0]
            assert setting == first, (key, path, first_path, {k for k in set(setting) | set(first)
                                                              if setting.get(k) != first.get(k)})
