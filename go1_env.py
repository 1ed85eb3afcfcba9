"""The Go1 world: PyBullet simulation, observation, action, termination, episode metrics, the stage-1 controller
(linear policy, 3 Hz filter, behaviour selector) that stage 2 imitates, stage 2's network as a controller, and the
policy files of both stages. numpy + pybullet only.

    env = Go1Env("jump_in_place", springs=True, obs_noise=True, seed=0)   # render=True: the PyBullet GUI
    obs, info = env.reset()
    obs, reward, terminated, truncated, info = env.step(action)   # action in [-1, 1]^6
    python go1_env.py            # open-loop crouch-and-extend jump and the drop test, rigid vs springs

Observation (Sec. III-A), 15-D, 16-D with the flight flag: [h, hdot, theta, q_bar (6), qdot_bar (6), (b)]: trunk-origin
height [m], its vertical velocity [m/s], pitch [rad] (the trunk x-axis' angle in the world x-z plane, unwrapped, nose
down positive: a back-flip turns it towards -2 pi), left/right averages per joint (front hip, thigh, calf, rear hip,
thigh, calf; left hip negated), the flight flag (see _observation). Action (Sec. III-B), 6-D, the same joints, in
[-1, 1], mapped linearly to joint targets; the left legs copy the right ones, hip negated.

Episode metrics, measured every physics step (1 kHz), returned in info["metrics"] at the end:
    max_height     largest absolute trunk-origin z [m] (paper Table I "height")
    distance       forward trunk x from the first flight's take-off to its touchdown [m] (pronk: the whole episode's)
    landing_force  peak of total foot normal force / feet in contact [N] (f) in the 0.1 s after each touchdown
                   that ends a flight of >= 50 ms (take-off pushes excluded); 0 if it never lands
    hops           counted flights after the first one (single jumps: the bounces after the landing)
    rotation       total unwrapped pitch change [rad] (a back-flip gives about -2 pi)
    jumps          flights with all four feet off the ground for >= 50 ms in which the trunk rose >= 2 cm (pronk:
                   and whose apex is >= 0.10 m over the standing height, PRONK_MIN_RISE)
    success        no early termination and upright (trunk z . world z > 0.85) at the end; jump_in_place and
                   jump_forward also need a counted jump, the back-flip a backward rotation >= 2 pi - 0.35 rad
    apex_heights, jump_distances   per counted flight (the pronk's limit cycle)
"""
import contextlib
import ctypes
import functools
import hashlib
import json
import math
import os
import sys
import tempfile
import time
from dataclasses import asdict, replace
from types import SimpleNamespace

import numpy as np


@contextlib.contextmanager
def _quiet_c_stdout():
    """PyBullet's C code prints a banner on import and on connect; keep the logs readable."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved, null = [os.dup(1), os.dup(2)], os.open(os.devnull, os.O_WRONLY)
    for fd in (1, 2):
        os.dup2(null, fd)
    try:
        yield
    finally:
        ctypes.CDLL(None).fflush(None)  # C stdio buffers the banner: flush it into /dev/null, not later
        for fd, old in zip((1, 2), saved):
            os.dup2(old, fd)
            os.close(old)
        os.close(null)


with _quiet_c_stdout():
    import pybullet
import pybullet_data

import common
import rewards
from springs import SpringParams, Springs

URDF_PATH = os.path.join(os.path.dirname(os.path.abspath(__file__)), "go1.urdf")

# --- simulation constants (not in the paper, which names only PyBullet) --------------------------
PHYSICS_DT = 0.001  # [s]
ACTION_REPEAT = 10  # physics steps per policy step -> 100 Hz policy
POLICY_DT = PHYSICS_DT * ACTION_REPEAT  # [s]
SOLVER_ITERATIONS = 30
GRAVITY = 9.81  # [m/s^2]
SETTLE_STEPS = 500  # 0.5 s at the homing pose before the episode's first step
START_Z = 0.34  # [m] trunk height the robot is dropped from before settling
STANDING_Z = {"springs": 0.328, "rigid": 0.309}  # [m] trunk height settled at the homing pose (measured)

LEGS = ("FR", "FL", "RR", "RL")
JOINT_NAMES = tuple(f"{leg}_{j}_joint" for leg in LEGS for j in ("hip", "thigh", "calf"))
FOOT_NAMES = tuple(f"{leg}_foot" for leg in LEGS)
HOME_Q = np.tile([0.0, math.pi / 4, -math.pi / 2], 4)  # (12,) homing pose [rad]
TORQUE_LIMIT = [23.7, 23.7, 33.55] * 4  # (12,) motor torque clip [N m]: the authors' (the URDF's calf: 35.55)
KP = {True: np.full(12, 75.0), False: np.tile([55.0, 60.0, 60.0], 4)}  # springs -> gains
KD = np.tile([0.8, 1.0, 1.0], 4)  # both robots
KP_LANDING, KD_LANDING = [60.0] * 12, [1.5] * 12  # landing PD (Sec. II-C): more damped; springs robot: also softer

# --- observation (Sec. III-A) ------------------------------------------------------------------
OBS_H, OBS_HDOT, OBS_THETA = 0, 1, 2
OBS_Q, OBS_QDOT = slice(3, 9), slice(9, 15)  # q_bar (6), qdot_bar (6)
OBS_FLIGHT = 15  # only with flight_flag
OBS_DIM, OBS_DIM_FLIGHT = 15, 16
OBS_NOISE_STD = np.array([0.0032, 0.04, 0.028] + [0.0002, 0.0013, 0.0025] * 2 + [0.06] * 6)  # (15,) white noise std

# --- action (Sec. III-B) -----------------------------------------------------------------------
# a = -1 and +1 map to these joint targets: the authors' ranges, narrower than the URDF's joint limits
# (hip +-1.05, thigh -0.66..2.97, calf -2.72..-0.84 rad; Sec. III-B names joint limits, without numbers)
ACT_DIM = 6
HIP_RANGE = (-0.2, 0.2)  # [rad]
THIGH_RANGE = (math.pi / 4 - 0.5, math.pi / 4 + 0.5)  # [rad]
CALF_RANGE = {True: (-2.5, -0.95), False: (-2.12, -0.95)}  # springs let the robot crouch deeper

# --- termination (Sec. III-C) ------------------------------------------------------------------
MIN_HEIGHT = 0.10  # [m]
MIN_UPRIGHT = 0.85  # trunk z-axis . world z
# --- what the metrics count as a jump, a flip and a landing --------------------------------------
MIN_FLIGHT_TIME = 0.05  # [s] a flight shorter than this is not a jump
FLIGHT_MIN_HDOT = 0.589  # [m/s] v/g > 0.06 s: a shuffle is not a jump (authors' guard)
BACKFLIP_MIN_ROTATION = 2 * math.pi - 0.35  # [rad] backward rotation of a successful back-flip
# not in the paper: a jump's trunk must rise too (a fast crouch lifts all four feet for 50 ms while it falls)
MIN_FLIGHT_RISE = 0.02  # [m]
LANDING_WINDOW = 0.1  # [s] after a touchdown that ends a flight of MIN_FLIGHT_TIME: where landing_force is read
# [m] a pronk jump's apex over the standing height z0 (r_j's rise_min too): lower flights are a gait, not a pronk
PRONK_MIN_RISE = 0.10

# --- domain randomisation (Table II; friction is not in it): (nominal, low, high) per quantity --
RANDOMIZATION = {"leg_mass_scale": (1.0, 0.8, 1.2),  # every leg link's mass (and inertia), drawn per link
                 "payload_mass": (0.0, 0.0, 4.0),  # [kg] added mass, a fixed link on the trunk
                 "payload_x": (0.0, -0.2, 0.2), "payload_z": (0.0, -0.2, 0.2),  # [m] its offset from the trunk origin
                 "spring_k_scale": (1.0, 0.7, 1.3), "spring_c_scale": (1.0, 0.7, 1.3),  # spring stiffness, damping
                 "friction": (1.0, 0.5, 1.0)}  # ground lateral friction
PAYLOAD_BOX = 0.06  # [m] side of the payload cube (its inertia and its picture in renders)


def draw_randomization(rng, n_leg_links=16):
    """One robot drawn from the ranges: a scale per leg link, one value for each other quantity."""
    return {name: rng.uniform(lo, hi, n_leg_links).tolist() if name == "leg_mass_scale" else float(rng.uniform(lo, hi))
            for name, (_, lo, hi) in RANDOMIZATION.items()}


# per task: (time limit [s], tilt termination, upper bound of the rear thigh target [rad]), the authors' but for the
# pronk's 6 s (not in the paper, because it fits five or more jumps); the back-flip's rear thigh may tuck to pi/2
TASKS = {"jump_in_place": (3.0, True, THIGH_RANGE[1]), "jump_forward": (3.0, True, THIGH_RANGE[1]),
         "pronk": (6.0, True, THIGH_RANGE[1]), "backflip": (3.0, False, math.pi / 2)}
ROBOTS = ("springs", "rigid")


def pitch_from_quaternion(qx, qy, qz, qw):
    """Angle of the trunk x-axis in the world x-z plane, atan2(-R[2,0], R[0,0]); no fold at pi/2."""
    r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
    r20 = 2.0 * (qx * qz - qw * qy)
    return math.atan2(-r20, r00)


def unwrap(prev_unwrapped, wrapped):
    """Continue an unwrapped angle with a new wrapped reading (steps smaller than pi)."""
    return prev_unwrapped + math.remainder(wrapped - math.remainder(prev_unwrapped, 2 * math.pi), 2 * math.pi)


def symmetric(x):
    """(12,) per-joint values -> a list of 6 left/right averages, left hip negated (Sec. III-A). x: the legs FR
    (x[0:3]), FL (x[3:6]), RR (x[6:9]) and RL (x[9:12]), each (hip, thigh, calf); out: front, then rear."""
    return [(x[0] - x[3]) / 2, (x[1] + x[4]) / 2, (x[2] + x[5]) / 2, (x[6] - x[9]) / 2, (x[7] + x[10]) / 2,
            (x[8] + x[11]) / 2]


class _Client:
    """One PyBullet server, its functions bound once to the client id (BulletClient rebinds per call: slow)."""

    def __init__(self, mode):
        with _quiet_c_stdout():
            self.id = pybullet.connect(mode)

    def __getattr__(self, name):
        attr = getattr(pybullet, name)
        if callable(attr):
            attr = functools.partial(attr, physicsClientId=self.id)
            setattr(self, name, attr)
        return attr


class Go1Env:
    """Unitree Go1 jumping world with a Gymnasium-style API (without gym)."""

    def __init__(self, task, springs=True, obs_noise=True, seed=0, flight_flag=False, reward_stage=1, render=False,
                 spring_params=None, randomize=False, h_until_landing=False, reward_c=None):
        if task not in TASKS:
            raise ValueError(f"unknown task {task!r}; choose one of {', '.join(TASKS)}")
        self.task_name = task
        time_limit, self.tilt_termination, rear_thigh_high = TASKS[task]
        self.springs_on, self.obs_noise, self.flight_flag = bool(springs), bool(obs_noise), bool(flight_flag)
        self.reward_stage, self.randomize = reward_stage, bool(randomize)
        self.h_until_landing = bool(h_until_landing)  # stage 2's r_h stops paying at the first landing
        self.reward_c = reward_c or (rewards.STAGE1 if reward_stage == 1 else rewards.STAGE2).get(task)  # or recorded
        self._track_energy = reward_stage == 2 and task == "pronk"  # only the pronk's r_p reads it
        self.obs_dim = OBS_DIM_FLIGHT if self.flight_flag else OBS_DIM
        self.max_steps = int(round(time_limit / POLICY_DT))
        self.rng, self.rand_rng = np.random.default_rng(seed), np.random.default_rng([seed, 1])  # noise; robot draws
        self.spring_params = spring_params or SpringParams()
        self.kp, self.kd = KP[self.springs_on].tolist(), KD.tolist()
        calf = CALF_RANGE[self.springs_on]  # (6,) joint targets for a = -1 and a = +1:
        self.act_low = np.array([HIP_RANGE[0], THIGH_RANGE[0], calf[0]] * 2)
        self.act_high = np.array([HIP_RANGE[1], THIGH_RANGE[1], calf[1], HIP_RANGE[1], rear_thigh_high, calf[1]])
        self.home_action = 2.0 * (HOME_Q[[0, 1, 2, 6, 7, 8]] - self.act_low) / (self.act_high - self.act_low) - 1.0
        self.p = _Client(pybullet.GUI if render else pybullet.DIRECT)
        self._build_world()

    # --- world ---------------------------------------------------------------------------------
    def _build_world(self, rand=None):
        """Load plane and robot, settle 0.5 s at the homing pose, snapshot. rand: a drawn robot."""
        p = self.p
        p.resetSimulation()
        p.setAdditionalSearchPath(pybullet_data.getDataPath())
        p.setGravity(0, 0, -GRAVITY)
        p.setPhysicsEngineParameter(fixedTimeStep=PHYSICS_DT, numSolverIterations=SOLVER_ITERATIONS,
                                   deterministicOverlappingPairs=1)  # else restoreState leaves
        # the contact pairs in the order the last episode made them, and a replayed episode differs
        self.plane = p.loadURDF("plane.urdf")
        p.changeDynamics(self.plane, -1, lateralFriction=1.0 if rand is None else rand["friction"])
        self.robot_id = robot = self._load_robot(rand)
        scale = (1.0, 1.0) if rand is None else (rand["spring_k_scale"], rand["spring_c_scale"])  # k, c
        self.rand, self.springs = rand, Springs(self.spring_params.scaled(*scale))
        names = {p.getJointInfo(robot, j)[1].decode(): j for j in range(p.getNumJoints(robot))}
        links = {p.getJointInfo(robot, j)[12].decode(): j for j in range(p.getNumJoints(robot))}
        self.joint_ids = [names[n] for n in JOINT_NAMES]
        self.foot_slot = {links[n]: i for i, n in enumerate(FOOT_NAMES)}  # foot link -> its place in foot_forces
        for link in range(-1, p.getNumJoints(robot)):
            p.changeDynamics(robot, link, lateralFriction=1.0)
        if rand is not None:  # the drawn leg masses (the payload came with the robot)
            for link, scale in zip(range(p.getNumJoints(robot)), rand["leg_mass_scale"]):
                mass, _, inertia = p.getDynamicsInfo(robot, link)[:3]
                p.changeDynamics(robot, link, mass=mass * scale, localInertiaDiagonal=[i * scale for i in inertia])
        p.setJointMotorControlArray(robot, self.joint_ids, p.VELOCITY_CONTROL, forces=[0.0] * 12)  # motors off
        # the 1 kHz calls, bound once with their arguments (vectorised joint calls: measured faster)
        self._joint_states = functools.partial(p.getJointStates, robot, self.joint_ids)
        self._set_torques = functools.partial(p.setJointMotorControlArray, robot, self.joint_ids, p.TORQUE_CONTROL)
        self._ground_contacts = functools.partial(p.getContactPoints, robot, self.plane)
        self._base_pose = functools.partial(p.getBasePositionAndOrientation, robot)
        for j, q in zip(self.joint_ids, HOME_Q):
            p.resetJointState(robot, j, q, 0.0)
        for _ in range(SETTLE_STEPS):
            self._physics_step(HOME_Q.tolist(), self.kp, self.kd)
        self._state_id = p.saveState()

    def _load_robot(self, rand):
        """Load the Go1; a drawn payload rides on it as a fixed child link, one rigid body with the trunk (a separate
        body on a fixed constraint changed the dynamics by itself); h, x and pitch stay the trunk's own (NOTES:
        "Randomisation (Sec. IV-F)", the payload's mount)."""
        p = self.p
        if rand is None or rand["payload_mass"] <= 0.0:
            return p.loadURDF(URDF_PATH, [0, 0, START_Z], flags=p.URDF_USE_SELF_COLLISION)
        m, x, z = rand["payload_mass"], rand["payload_x"], rand["payload_z"]
        side, inertia = PAYLOAD_BOX, m * PAYLOAD_BOX**2 / 6  # a cube: m side^2 / 6 about each axis
        link = (f'  <joint name="payload_joint" type="fixed"><origin xyz="{x!r} 0 {z!r}" rpy="0 0 0"/>'
                f'<parent link="trunk"/><child link="payload"/></joint>\n  <link name="payload"><inertial>'
                f'<origin xyz="0 0 0" rpy="0 0 0"/><mass value="{m!r}"/><inertia ixx="{inertia!r}" ixy="0" '
                f'ixz="0" iyy="{inertia!r}" iyz="0" izz="{inertia!r}"/></inertial><visual><geometry>'
                f'<box size="{side} {side} {side}"/></geometry><material name="black"/></visual></link>\n</robot>')
        with tempfile.TemporaryDirectory(prefix="go1_payload_") as folder:
            path = os.path.join(folder, "go1.urdf")
            with open(URDF_PATH) as nominal, open(path, "w") as f:
                f.write(nominal.read().replace("</robot>", link))
            robot = p.loadURDF(path, [0, 0, START_Z], flags=p.URDF_USE_SELF_COLLISION)
        # without a collision shape PyBullet cannot derive the payload's inertia; set it
        p.changeDynamics(robot, p.getNumJoints(robot) - 1, localInertiaDiagonal=[inertia] * 3)
        return robot

    def _physics_step(self, q_ref, kp, kd):
        """One 1 kHz step, tau = clip(kp (q_ref - q) - kd qdot) + tau_spring; returns tau, a list of 12 [N m]. Plain
        Python, not numpy: for 12 joints at 1 kHz it is several times faster (its largest share of the env's Python)."""
        q, qd, _, _ = zip(*self._joint_states())  # angles, velocities, reaction forces, motor torques
        tau = []
        for kp_i, kd_i, r, lim, qi, qdi in zip(kp, kd, q_ref, TORQUE_LIMIT, q, qd):
            t = kp_i * (r - qi) - kd_i * qdi
            tau.append(t if -lim <= t <= lim else (lim if t > 0.0 else -lim))  # the clipped motor torque
        if self.springs_on:
            tau = [t + ts for t, ts in zip(tau, self.springs.torque(q, qd))]  # springs add unclipped
        self._set_torques(forces=tau)
        self.p.stepSimulation()
        self._q, self._qd = q, qd
        return tau

    # --- action mapping ------------------------------------------------------------------------
    def action_to_joints(self, action):
        """(6,) action in [-1, 1] -> a list of 12 joint targets, left legs mirrored (hip negated)."""
        t = (self.act_low + (np.asarray(action) + 1.0) * 0.5 * (self.act_high - self.act_low)).tolist()  # front, rear
        return [t[0], t[1], t[2], -t[0], t[1], t[2], t[3], t[4], t[5], -t[3], t[4], t[5]]

    # --- episode -------------------------------------------------------------------------------
    def reset(self, seed=None):
        if seed is not None:
            self.rng, self.rand_rng = np.random.default_rng(seed), np.random.default_rng([seed, 1])
        if self.randomize:
            self._build_world(draw_randomization(self.rand_rng))  # a new robot: rebuild and settle it
        self.p.restoreState(self._state_id)
        self.t = 0
        pos, self.orn = self._base_pose()
        (self.x0, _, self.z0), (self.x, _, self.z) = pos, pos
        self.pitch = self.pitch_unwrapped = self.pitch0 = pitch_from_quaternion(*self.orn)
        self._q, self._qd, _, _ = zip(*self._joint_states())  # (12,) each
        self._prev_tau6, self.terminated, self._jumps_rewarded, self._step_energy = None, False, 0, 0.0
        # episode trackers (1 kHz); pitch relative to the settled pitch0
        self.m_max_z, self.m_max_drift, self.m_max_forward, self.m_landing_force = pos[2], 0.0, 0.0, 0.0
        self.m_max_abs_pitch = self.m_max_back_pitch = 0.0
        self.took_off, self.flight = False, None  # took_off: the flight flag's latch (single jumps)
        self.first_landing_forward = None  # x - x0 when the first jump landed
        self.apex_heights, self.jump_distances, self.bad_contact, self._step_force = [], [], None, 0.0
        self._landing_until = -1.0  # [s] the end of the current landing window
        self._contacts()
        return self._observation(), self._info()

    def _contacts(self):
        """Foot normal forces (4,) and the first non-foot ground contact, if any."""
        forces = [0.0, 0.0, 0.0, 0.0]
        for c in self._ground_contacts():
            slot = self.foot_slot.get(c[3])
            if slot is not None:
                forces[slot] += c[9]
            elif self.bad_contact is None:
                self.bad_contact = f"link {c[3]} touched the ground"
        self.foot_forces = forces
        self.n_contact = (forces[0] > 0.0) + (forces[1] > 0.0) + (forces[2] > 0.0) + (forces[3] > 0.0)

    def _track(self, t_phys):
        """Episode metrics at 1 kHz (the largest values: `a if a > b else b`, not max(), which costs more here)."""
        (x, _, z), self.orn = self._base_pose()
        self.pitch = pitch_from_quaternion(*self.orn)
        self.pitch_unwrapped = unwrap(self.pitch_unwrapped, self.pitch)
        dx, dpitch = x - self.x0, self.pitch_unwrapped - self.pitch0
        self.m_max_z = z if z > self.m_max_z else self.m_max_z
        self.m_max_forward = dx if dx > self.m_max_forward else self.m_max_forward
        self.m_max_drift = abs(dx) if abs(dx) > self.m_max_drift else self.m_max_drift
        self.m_max_abs_pitch = abs(dpitch) if abs(dpitch) > self.m_max_abs_pitch else self.m_max_abs_pitch
        self.m_max_back_pitch = -dpitch if -dpitch > self.m_max_back_pitch else self.m_max_back_pitch  # nose up: < 0
        self._contacts()
        f = sum(self.foot_forces) / self.n_contact if self.n_contact else 0.0
        self._step_force = f if f > self._step_force else self._step_force  # r_c's f: the control step's peak
        if self.flight is None and self.n_contact == 0:
            self.flight, self.flight_apex = (t_phys, x, z), z  # the take-off's time, x and z
        elif self.flight is not None:
            self.flight_apex = z if z > self.flight_apex else self.flight_apex
            if self.n_contact > 0:
                (t_up, x_up, z_up), self.flight = self.flight, None
                if t_phys - t_up >= MIN_FLIGHT_TIME - 1e-9:  # a landing: its force is read for LANDING_WINDOW
                    self._landing_until = t_phys + LANDING_WINDOW
                if t_phys - t_up >= MIN_FLIGHT_TIME - 1e-9 and self.flight_apex >= z_up + MIN_FLIGHT_RISE:
                    if not self.jump_distances:
                        self.first_landing_forward = x - self.x0
                    self.apex_heights.append(self.flight_apex)
                    self.jump_distances.append(x - x_up)
        if t_phys <= self._landing_until + 1e-9:
            self.m_landing_force = f if f > self.m_landing_force else self.m_landing_force
        self.x, self.z = x, z

    def step(self, action, landing=False):
        """Advance one policy step (10 physics steps). landing=True is the behaviour selector's hook
        (Sec. II-C): the action is ignored, the homing pose held with the softer landing gains."""
        a = np.asarray(action, dtype=float)
        if a.shape != (ACT_DIM,):
            raise ValueError(f"action must have shape ({ACT_DIM},), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action must be finite, got {a.tolist()}")
        q_ref = HOME_Q.tolist() if landing else self.action_to_joints(np.clip(a, -1.0, 1.0))
        kp, kd = (KP_LANDING, KD_LANDING) if landing else (self.kp, self.kd)
        energy, t0, self._step_force = 0.0, self.t * POLICY_DT, 0.0
        for i in range(ACTION_REPEAT):
            tau = self._physics_step(q_ref, kp, kd)
            self._track(t0 + (i + 1) * PHYSICS_DT)
            if self._track_energy:
                energy += sum(abs(t * v) for t, v in zip(tau, self._qd)) * PHYSICS_DT  # joint work [J], springs' in tau
        self._step_energy, self._tau, self.t = energy, tau, self.t + 1
        terminated, reason = self._termination()
        truncated = not terminated and self.t >= self.max_steps
        obs = self._observation()
        if not np.all(np.isfinite(obs)):
            terminated, truncated, reason = True, False, "non-finite state"
            obs = np.nan_to_num(obs, nan=0.0, posinf=0.0, neginf=0.0)
        self.terminated, done = terminated, terminated or truncated
        reward, terms = self._reward(done, terminated)
        info = self._info() | {"terms": terms}
        if done:
            info |= {"reason": reason if terminated else "time limit", "metrics": self.episode_metrics()}
        return obs, reward, terminated, truncated, info

    def _termination(self):
        if self.bad_contact is not None:
            return True, self.bad_contact
        if self.p.getContactPoints(self.robot_id, self.robot_id):
            return True, "self-collision"
        if self.z < MIN_HEIGHT:
            return True, f"trunk below {MIN_HEIGHT} m"
        if self.tilt_termination and self.upright() < MIN_UPRIGHT:
            return True, f"trunk tilted (z . world z < {MIN_UPRIGHT})"
        return False, ""  # a non-finite state: step's check of the observation

    def upright(self):
        qx, qy, _, _ = self.orn
        return 1.0 - 2.0 * (qx * qx + qy * qy)  # R[2,2]: trunk z-axis . world z

    def _observation(self):
        self.vel = vel = self.p.getBaseVelocity(self.robot_id)[0]  # the trunk's velocity, also _info's
        obs = np.empty(self.obs_dim)
        obs[OBS_H], obs[OBS_HDOT], obs[OBS_THETA] = self.z, vel[2], self.pitch_unwrapped
        obs[OBS_Q], obs[OBS_QDOT] = symmetric(self._q), symmetric(self._qd)
        if self.obs_noise:
            obs[:OBS_DIM] += self.rng.standard_normal(OBS_DIM) * OBS_NOISE_STD  # = normal(0, std), faster
        # the flight flag b. Pronk: airborne now. One jump: latched at take-off (the selector's guard); read as
        # "airborne now", standing before and after the jump looked alike, and a network imitating stage 1 stood still
        if self.flight_flag:
            airborne = self.n_contact == 0
            self.took_off = self.took_off or (airborne and vel[2] > FLIGHT_MIN_HDOT)
            obs[OBS_FLIGHT] = float(airborne if self.task_name == "pronk" else self.took_off)
        return obs

    def _info(self):
        return {"pos": self._base_pose()[0], "vel": self.vel, "pitch": self.pitch,  # vel: as _observation read it
                "pitch_unwrapped": self.pitch_unwrapped, "pitch0": self.pitch0, "foot_forces": list(self.foot_forces),
                "feet_in_contact": int(self.n_contact), "t": self.t, "randomization": self.rand}

    def _reward(self, done, early):
        if self.reward_stage == 1:
            if not done:
                return 0.0, {}
            return rewards.stage1_reward(
                self.task_name, self.m_max_z - self.z0, self.m_max_abs_pitch, self.m_max_drift, self.m_max_forward,
                early, apex_rises=[h - self.z0 for h in self.apex_heights], jump_distances=self.jump_distances,
                t_n=self.t / self.max_steps, max_z=self.m_max_z, back_pitch=self.m_max_back_pitch,
                landed=self.task_name == "backflip" and self.episode_metrics()["success"], c=self.reward_c)
        tau6 = symmetric(self._tau)
        delta = [0.0] * 6 if self._prev_tau6 is None else [a - b for a, b in zip(tau6, self._prev_tau6)]
        self._prev_tau6 = tau6
        landed = ([(h - self.z0, d) for h, d in zip(self.apex_heights, self.jump_distances)]
                  if len(self.apex_heights) > self._jumps_rewarded else None)  # a jump landed during this step
        self._jumps_rewarded = len(self.apex_heights)
        forward, d_bar, drift = self.x - self.x0, self.m_max_forward, abs(self.x - self.x0)
        if self.reward_c.get("d_at_touchdown"):  # r_d paid once, at the first touchdown: the drift, the flight's length
            first, d_bar = landed is not None and len(landed) == 1, (self.jump_distances or [0.0])[0]
            drift, forward = (abs(self.first_landing_forward), self.jump_distances[0]) if first else (None, None)
        # h_until_landing: r_h pays nothing once the first jump has landed (h = 0 is below any h_min)
        h = 0.0 if self.h_until_landing and self.first_landing_forward is not None else self.z
        theta = self.pitch_unwrapped - self.pitch0
        return rewards.stage2_reward(self.task_name, h, self._step_force, drift, forward, delta, theta, done, early,
                                     self.m_max_z, d_bar, energy=self._step_energy, landed_jumps=landed,
                                     back_pitch=-theta, max_back_pitch=self.m_max_back_pitch, c=self.reward_c,
                                     t_n=self.t / self.max_steps, tilt=math.acos(min(self.upright(), 1.0)))

    def counted_jumps(self):
        """(apex z, length) of the flights the metrics count as jumps (the pronk's: PRONK_MIN_RISE high)."""
        jumps = zip(self.apex_heights, self.jump_distances)
        return [j for j in jumps if self.task_name != "pronk" or j[0] >= self.z0 + PRONK_MIN_RISE - 1e-9]

    def episode_metrics(self):
        """The episode's metrics so far (see the module docstring)."""
        jumps = self.counted_jumps()
        rotation = self.pitch_unwrapped - self.pitch0
        success = (not self.terminated and self.upright() > MIN_UPRIGHT
                   and (self.task_name != "backflip" or -rotation >= BACKFLIP_MIN_ROTATION)
                   and (self.task_name not in ("jump_in_place", "jump_forward") or len(self.apex_heights) >= 1))
        return {"max_height": float(self.m_max_z),
                "distance": float(self.x - self.x0 if self.task_name == "pronk" else (self.jump_distances or [0.0])[0]),
                "landing_force": float(self.m_landing_force), "rotation": float(rotation),
                "jumps": len(jumps), "hops": max(len(jumps) - 1, 0), "success": bool(success),
                "apex_heights": [float(h) for h, _ in jumps], "jump_distances": [float(d) for _, d in jumps],
                "steps": int(self.t)}

    def close(self):
        with contextlib.suppress(pybullet.error):
            self.p.disconnect()


# --- stage-1 controller (Sec. II-C): filter, behaviour selector --------------------------------
BUTTER_B = np.array([0.0078202, 0.0156404, 0.0078202])  # 2nd-order Butterworth, 3 Hz at 100 Hz
BUTTER_A = np.array([1.0, -1.7347258, 0.7660066])
BACKFLIP_TUCK = np.array([0.0, 1.0, -1.0, 0.0, 1.0, -1.0])  # thighs up, calves folded
# [rad] backward rotation that ends the tuck. Not the authors' 5 pi / 8 (1.96 rad), because with it ARS found flips
# that over-rotated onto a knee; untucked at 1.2 rad, the turn slows sooner and lands (NOTES: "Back-flip")
BACKFLIP_TUCK_UNTIL = 1.2


class LowPassFilter:
    """Second-order IIR low-pass per action dimension, direct form I, with BUTTER_B and BUTTER_A (a[0] = 1)."""

    def __init__(self, initial):
        self.reset(initial)

    def reset(self, initial):
        self.x = self.y = [np.array(initial, dtype=float)] * 2  # x[k-1], x[k-2] and y[k-1], y[k-2]

    def __call__(self, x):
        b, a = BUTTER_B, BUTTER_A
        y = b[0] * x + b[1] * self.x[0] + b[2] * self.x[1] - a[1] * self.y[0] - a[2] * self.y[1]
        self.x = [np.array(x, dtype=float), self.x[0]]
        self.y = [y, self.y[0]]
        return y


def stage1_action(params, obs):
    """Eq. (1) on a 15-D observation: a = W s_n + b, s_n = (s - mean) / std, clipped to [-1, 1] (or a hidden
    tanh layer's W1 tanh(W0 s_n + b0) + b1 in place of W s_n + b: the exercise of Sec. IV-B)."""
    s = (np.asarray(obs)[:OBS_DIM] - params["obs_mean"]) / params["obs_std"]
    a = params["W"] @ s + params["b"] if "W" in params else mlp_forward(network_layers(params), s)
    return np.clip(a, -1.0, 1.0)


class Stage1Controller:
    """The whole stage-1 controller (Sec. II-C); act(obs, info) -> (action, env.step's landing flag):
      takeoff  the policy through the 3 Hz filter, normal gains
      flight   from no foot touching and hdot > FLIGHT_MIN_HDOT: the homing pose (pronk: the last take-off
               action until the apex, hdot <= 0; back-flip: BACKFLIP_TUCK until BACKFLIP_TUCK_UNTIL turned)
      landing  from hdot < 0 and a foot touching: the homing pose to the end, soft gains but for the back-flip
               (the pronk goes straight back to take-off instead, the filter restarted at the homing action)
    low_pass=False: no filter; selector=False: the policy acts throughout, normal gains (exercises, not the paper)."""

    def __init__(self, params, home_action, task, low_pass=True, selector=True):
        self.params, self.home, self.task = params, np.asarray(home_action, dtype=float), task
        self.low_pass, self.selector = low_pass, selector
        self.reset()

    def reset(self):
        self.phase = "takeoff"
        self.filter = LowPassFilter(self.home)
        self.last_takeoff = self.home.copy()
        self.past_apex = self.tuck_done = False

    def act(self, obs, info):
        hdot = float(info["vel"][2])
        airborne = info["feet_in_contact"] == 0
        if self.phase == "takeoff" and airborne and hdot > FLIGHT_MIN_HDOT:
            self.phase, self.past_apex = "flight", False
        elif self.phase == "flight" and hdot < 0.0 and not airborne:
            self.phase = "takeoff" if self.task == "pronk" else "landing"
            if self.task == "pronk":
                self.filter.reset(self.home)
        if self.phase == "takeoff" or not self.selector:
            a = stage1_action(self.params, obs)
            self.last_takeoff = self.filter(a) if self.low_pass else a
            return self.last_takeoff, False
        if self.phase == "flight":
            if self.task == "pronk":
                self.past_apex = self.past_apex or hdot <= 0.0
                return (self.home if self.past_apex else self.last_takeoff), False
            if self.task == "backflip":
                backward = -(info["pitch_unwrapped"] - info["pitch0"])
                self.tuck_done = self.tuck_done or backward >= BACKFLIP_TUCK_UNTIL
                return (self.home if self.tuck_done else BACKFLIP_TUCK), False
            return self.home, False
        return self.home, self.task != "backflip"  # landing


# --- stage 2's network as a controller ----------------------------------------------------------
def mlp_forward(layers, x):
    """An MLP's output: layers [(W, b), ...], tanh between them (stage 2's [64, 64], Sec. IV-A; stage 1's hidden)."""
    for W, b in layers[:-1]:
        x = np.tanh(W @ x + b)
    W, b = layers[-1]
    return W @ x + b


class NetworkController:
    """Stage 2's network as a controller: its mean action alone, no selector, no filter."""

    def __init__(self, layers, mean, std):
        self.layers, self.mean, self.std = layers, mean, std

    def reset(self):
        pass

    def act(self, obs, info):
        s = np.clip((obs - self.mean) / self.std, -10.0, 10.0)
        return np.clip(mlp_forward(self.layers, s), -1.0, 1.0), False


# --- policy files: named arrays and a JSON header, no pickles ------------------------------------
class PolicyFileError(ValueError):
    """A policy file that is missing, unreadable or made for something else."""


FORMATS = {1: "go1-stage1", 2: "go1-stage2"}


def save_policy(path, arrays, stage, task, robot, config):
    """Stage 1: W, b (Eq. (1)); stage 2: the actor's W0, b0, W1, ..., log_std; both obs_mean, obs_std. Atomic."""
    meta = {"format": FORMATS[stage], "kind": "linear" if "W" in arrays else "mlp", "task": task, "robot": robot,
            "stage": stage, "obs_dim": OBS_DIM if stage == 1 else OBS_DIM_FLIGHT, "act_dim": ACT_DIM, "config": config}
    common.write_file(path, lambda f: np.savez(f, meta=np.array(json.dumps(meta)), **arrays))


def load_policy(path, task=None, robot=None, stage=None):
    """A policy file, checked against the task, robot and stage asked for (None: any). -> (arrays, meta)."""
    if not os.path.isfile(path):
        raise PolicyFileError(f"{path} is a folder, not a policy file" if os.path.isdir(path) else
                              f"policy file {path} does not exist")
    try:
        with np.load(path, allow_pickle=False) as f:
            arrays = {k: f[k].astype(float) for k in f.files if k != "meta"}
            meta = json.loads(str(f["meta"]))
        with open(path, "rb") as raw:  # the file's identity: stage 2 records it, and --resume checks it
            meta["sha256"] = hashlib.sha256(raw.read()).hexdigest()
    except Exception as e:  # zip, npy or json damage, or another kind of file: all mean the same to the user
        raise PolicyFileError(f"{path} is not a readable policy file ({type(e).__name__})") from None
    meta["stage"] = {name: n for n, name in FORMATS.items()}.get(meta.get("format"))
    layers = {1: ("W", "b") if "W" in arrays else ("W0", "b0", "W1", "b1"), 2: ("W0", "b0", "log_std")}
    need = {"obs_mean", "obs_std", *layers.get(meta["stage"], ())}
    if not meta["stage"] or not {"task", "robot", "config"} <= set(meta) or not need <= set(arrays):
        raise PolicyFileError(f"{path} is not a policy file of this project (stage-1 and stage-2 files are .npz)")
    if stage is not None and meta["stage"] != stage:
        raise PolicyFileError(f"{path} is a stage-{meta['stage']} policy file, not a stage-{stage} one")
    if task is not None and meta["task"] != task:
        raise PolicyFileError(f"{path} was trained for task {meta['task']}, not {task} (--task {meta['task']})")
    if robot is not None and meta["robot"] != robot:
        raise PolicyFileError(f"{path} was trained for the {meta['robot']} robot, not {robot} "
                              f"(--robot {meta['robot']})")
    dim = OBS_DIM if meta["stage"] == 1 else OBS_DIM_FLIGHT
    if arrays["obs_mean"].shape != (dim,) or arrays["obs_std"].shape != (dim,):
        raise PolicyFileError(f"{path} has a normaliser for {arrays['obs_mean'].shape} observations, "
                              f"stage {meta['stage']} uses ({dim},)")
    return arrays, meta


def stage1_switches(config):
    """The stage-1 controller's low_pass and selector settings of a stage-1 config (files without them: both on)."""
    return {k: bool(config.get(k, True)) for k in ("low_pass", "selector")}


def policy_controller(arrays, meta, env):
    """A policy file's controller in env: stage 1's policy with its filter and selector, or stage 2's network."""
    if meta["stage"] == 1:
        return Stage1Controller(arrays, env.home_action, meta["task"], **stage1_switches(meta["config"]))
    return NetworkController(network_layers(arrays), arrays["obs_mean"], arrays["obs_std"])


def network_layers(arrays):  # a policy file's network as [(W0, b0), (W1, b1), ...]
    return [(arrays[f"W{i}"], arrays[f"b{i}"]) for i in range(sum(k[0] == "W" for k in arrays))]


# --- the robot a run trains, and the robot a policy file was trained on -------------------------
SPRING_FLAGS = {"k_hip": "k_hip", "k_thigh": "k_thigh", "k_calf": "k_calf", "spring_damping": "c"}


def robot_springs(robot, given, base=None):
    """The springs of a robot: base (springs.py's if None) with the spring flags of `given` (a dict;
    None keeps base's value) on top; None for the rigid robot, which takes no spring flags."""
    if robot not in ROBOTS:
        raise ValueError(f"unknown robot {robot!r}; choose one of {', '.join(ROBOTS)}")
    changes = {field: float(given[flag]) for flag, field in SPRING_FLAGS.items() if given.get(flag) is not None}
    if robot == "rigid" and changes:
        raise ValueError("the spring flags (--k-hip, --k-thigh, --k-calf, --spring-damping) are for the springs robot, "
                         "not the rigid one")
    for flag, field in SPRING_FLAGS.items():
        if changes.get(field, 0.0) < 0.0:
            raise ValueError(f"--{flag.replace('_', '-')} must be zero or positive, got {changes[field]}")
    return replace(base or SpringParams(), **changes) if robot == "springs" else None


def with_springs(cfg, springs):
    """Settings (a namespace) with the spring flags filled in from springs (unchanged for the rigid robot)."""
    return cfg if springs is None else SimpleNamespace(
        **vars(cfg) | {flag: getattr(springs, field) for flag, field in SPRING_FLAGS.items()})


def robot_config(springs):
    """What a config and a policy file record of the robot: every k, c and rest angle (None: rigid)."""
    return asdict(springs) if springs else None


def trained_springs(path, meta, given):
    """The springs a policy file was trained with (every k, c and rest angle it records), the spring
    flags of `given` on top -> SpringParams, or None for the rigid robot; a note on stderr where they differ."""
    saved = meta["config"].get("spring_params")
    if meta["robot"] == "springs" and not saved:
        raise PolicyFileError(f"{path} does not record its springs (every file this project writes does)")
    base = SpringParams(**(saved or {}))
    springs = robot_springs(meta["robot"], given, base)
    diff = [f"{k}={v:g} (trained with {getattr(base, k):g})" for k, v in asdict(springs).items()
            if v != getattr(base, k)] if springs else []
    if diff:
        print(f"note: {path}: a different robot than it was trained on: {', '.join(diff)}", file=sys.stderr)
    return springs


def run_episode(env, controller, seed=None, record=False, on_step=None):
    """One episode of a controller (act(obs, info) -> (action, landing)) -> (return, last info, trajectory rows
    (t, x, z, pitch) at 100 Hz from t = 0 if record). on_step(info) sees the info after reset and each step."""
    obs, info = env.reset(seed=seed)
    controller.reset()
    total, traj, done = 0.0, [], False
    while True:
        if record:
            traj.append((env.t * POLICY_DT, info["pos"][0], info["pos"][2], info["pitch_unwrapped"]))
        if on_step is not None:
            on_step(info)
        if done:
            return total, info, traj
        action, landing = controller.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action, landing=landing)
        total += reward
        done = terminated or truncated


# --- command line --------------------------------------------------------------------------------
def open_loop_jump(springs):
    """Crouch 0.5 s, extend 0.25 s, land with the soft gains (a check of the world, not in the paper)."""
    env = Go1Env("jump_in_place", springs=springs, obs_noise=False)
    env.reset()
    for k in range(env.max_steps):
        a = np.array([0.0, 1.0, -1.0, 0.0, 1.0, -1.0]) * (1 if k < 50 else -1)  # crouch, then extend
        _, _, terminated, truncated, info = env.step(a if k < 75 else env.home_action, landing=k >= 75)
        if terminated or truncated:
            break
    env.close()
    return info["metrics"], info["reason"]


def policy_steps_per_second(seconds=3.0):
    """This machine's speed: policy steps per second of one Go1Env (springs, jump in place) holding its homing pose,
    stepped for about `seconds` (run_all.sh times it at its start)."""
    env = Go1Env("jump_in_place", obs_noise=False)
    env.reset()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        env.step(env.home_action)
        n += 1
        if env.t >= env.max_steps:
            env.reset()
    rate = n / (time.perf_counter() - t0)
    env.close()
    return rate


def drop_test(springs, drop=0.3, soft_gains=False, seconds=1.0):
    """The landing alone: the settled robot lifted by `drop` [m] and let fall, holding the homing pose with its own
    gains (as stage 2 lands) or with the soft landing gains (as the stage-1 selector lands) -> the metrics."""
    env = Go1Env("jump_in_place", springs=springs, obs_noise=False)
    env.reset()
    pos, orn = env._base_pose()
    env.p.resetBasePositionAndOrientation(env.robot_id, [pos[0], pos[1], pos[2] + drop], orn)
    for _ in range(int(round(seconds / POLICY_DT))):
        env.step(env.home_action, landing=soft_gains)
    m = env.episode_metrics()
    env.close()
    return m


if __name__ == "__main__":
    for springs in (False, True):
        m, reason = open_loop_jump(springs)
        print(f"{'springs' if springs else 'rigid':8s} open-loop jump: max_height {m['max_height']:.3f} m, distance "
              f"{m['distance']:+.3f} m, landing_force {m['landing_force']:.0f} N, jumps {m['jumps']}, success "
              f"{m['success']} ({reason})")
    print("drop test: the robot at its homing pose, lifted and let fall; the landing's peak force per foot in contact "
          "and the bounces after it (flights of >= 50 ms rising 2 cm)")
    for drop in (0.3, 0.6):
        for soft in (False, True):
            cells = [f"{name} {m['landing_force']:4.0f} N, {m['jumps']} bounces" for name, m in
                     (("rigid", drop_test(False, drop, soft)), ("springs", drop_test(True, drop, soft)))]
            print(f"  {drop:.2f} m, {'landing gains' if soft else 'own gains    '}: {' | '.join(cells)}")
