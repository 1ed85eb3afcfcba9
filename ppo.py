"""Stage 2: PPO refines the stage-1 jump (paper Sec. II-B-2, III-D-2b).

Two phases, one network:
  1. imitation: reward r_ini = w_a exp(-w_b ||a - a_ars||^2) (Sec. II-B-2), where a_ars is what
     the stage-1 controller (linear policy + 3 Hz filter + behaviour selector, run alongside in
     the same state) would output; discount gamma_imitation. Ends when the mean action error
     ||mu(s) - a_ars|| falls below imitation_target, or after imitation_steps.
  2. fine-tuning: the dense reward of Eq. (8)-(12) with Table IV, discount gamma.
The network sees the flight flag b (16-D observation) and acts in every phase: no selector,
no filter.

PPO (clipped surrogate, Schulman et al. 2017), per update:
    collect rollout_steps transitions from the workers with pi_old
    A_t = GAE(gamma, lambda) ;  R_t = A_t + V(s_t)
    for epochs, for minibatches:  L = -min(rho A, clip(rho, 1-eps, 1+eps) A) + vf_coef (V - R)^2
                                  rho = pi(a|s) / pi_old(a|s)
Terminated vs truncated: an early termination is a true end (no bootstrap, V(s_T) = 0); the time
limit is not (bootstrap with V of the last real observation).

Symbols -> names: eps clip, lambda gae_lambda, w_a / w_b imitation weights.

    python ppo.py --task jump_in_place --robot springs --init results/jump_in_place_springs/stage1.npz

Run folder runs/<task>_<robot>_stage2_seed<seed>/: config.json, progress.csv, checkpoint.pt
(for --resume) and policy.pt (what evaluate.py loads): the last update's network, or with
--select-every K the best of the fine-tuning networks scored every K updates (select_score);
with --bc-select as well, the best-scored behaviour-cloning round's network is the first of them.
Every rollout is whole episodes, each seeded from a hash of (seed, update, index), in that order:
a run is the same for any number of workers, and --resume continues it exactly.
"""
import copy
import functools
import io
import itertools
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, replace

import numpy as np
import torch
import torch.nn as nn

import common
import go1_env
import rewards
from go1_env import ACT_DIM, OBS_DIM_FLIGHT, Go1Env, PolicyFileError, Stage1Controller, check_task
from springs import SpringParams

torch.set_num_threads(1)


# --- the recipe: one entry per task, the same for both robots and every seed --------------------
# A setting left at None on the command line comes from the task's entry. Not in the paper (see
# the fields below): behaviour cloning in DAgger rounds before the PPO phases, a small exploration
# std, the normaliser frozen after the cloning, the best scored network kept, and an early stop
# when the score has not improved for `patience` scorings.
JUMP = dict(bc_steps=100_000, bc_rounds=5, bc_epochs=10, bc_noise=0.05, bc_select=False, log_std_init=-2.5,
            imitation_steps=0, finetune_steps=2_000_000, freeze_norm=True, rollout_steps=4096, lr=2e-4,
            select_every=10, select_episodes=8, patience=15, critic_privileged=False, h_until_landing=True)
RECIPES = {
    "jump_in_place": JUMP,
    # the travel r_d pays is a function of the whole episode, which the value network is shown
    "jump_forward": JUMP | dict(critic_privileged=True),
    # its clone stays above the imitation target: the whole imitation budget runs first
    "pronk": JUMP | dict(imitation_steps=1_000_000, finetune_steps=1_000_000, freeze_norm=False, select_every=0,
                         patience=0, critic_privileged=True, h_until_landing=False),
    # the stage-1 flip fails under small action noise (0.01 -> 61 % landed, measured): cloned without
    # noise in 15 longer rounds, the best-scored round kept, fine-tuned with std 0.01, lr 2e-5 and
    # 16 k-step rollouts (lr 5e-5 or 2e-4: no flips after 1-3 updates), every update scored on 32
    # episodes (with 16 it kept a 75 % update)
    "backflip": JUMP | dict(bc_steps=450_000, bc_rounds=15, bc_epochs=20, bc_noise=0.0, bc_select=True,
                            log_std_init=-4.6, lr=2e-5, rollout_steps=16384, finetune_steps=600_000, select_every=1,
                            select_episodes=32, patience=10, critic_privileged=True, h_until_landing=False),
}


@dataclass
class Config:
    """PPO stage-2 settings; every field is a command-line flag (None: the task's recipe)."""

    task: str = "jump_in_place"  # jump_in_place | jump_forward
    robot: str = "springs"  # springs | rigid
    init: str = ""  # stage-1 policy file to imitate (required)
    seed: int = 1
    imitation_steps: int = None  # budget of the imitation phase [env steps]
    imitation_target: float = 0.1  # end imitation when mean ||mu(s) - a_ars|| is below this
    finetune_steps: int = None  # budget of the dense-reward phase [env steps]
    bc_steps: int = None  # not in the paper: behaviour cloning on this many env steps first (0 = off)
    bc_rounds: int = None  # cloning rounds: the first driven by stage 1, the rest by the network (DAgger)
    bc_epochs: int = None  # passes of supervised regression mu(s) -> a_ars over the data, per round
    bc_noise: float = None  # std of noise added to the executed actions while cloning (DART)
    bc_select: bool = None  # score each round's cloned network as --select-every scores (needs it);
    # fine-tuning starts from the best, and policy.pt keeps it unless a fine-tuned network scores higher
    freeze_norm: bool = None  # not in the paper: the observation normaliser stops updating when the
    # cloning ends, so the cloned network's inputs keep their meaning (measured on the back-flip: the
    # clone's normaliser moved by 50 k steps of its own rollouts alone took it from 60 % to 10 % flips)
    rollout_steps: int = None  # transitions per update at least: whole episodes, all workers together
    minibatch: int = 128
    epochs: int = 10
    lr: float = None
    gamma: float = 0.999  # fine-tuning discount
    gamma_imitation: float = 0.9  # imitation discount (not in the paper: the authors' code's)
    gae_lambda: float = 0.95
    clip: float = 0.1  # eps of the clipped surrogate (paper)
    vf_coef: float = 0.5
    ent_coef: float = 0.0
    max_grad_norm: float = 0.5
    log_std_init: float = None  # initial log std of the Gaussian policy
    critic_privileged: bool = None  # not in the paper: the value network (never the policy) also
    # sees the trunk's forward travel, forward velocity and the episode time (PRIVILEGED below)
    select_every: int = None  # not in the paper: every this many fine-tuning updates, score the mean
    # policy on select_episodes fixed-seed episodes; policy.pt keeps the best scored (as ars.py does);
    # 0 = policy.pt is the last update's network
    select_episodes: int = None
    patience: int = None  # not in the paper: stop fine-tuning after this many scorings without a
    # better score (0 = run the whole budget); the same rule for every run of the task
    h_until_landing: bool = None  # not in the paper: r_h pays nothing once the first jump has landed
    # (jump tasks; used for the rigid jump in place, whose fine-tuning otherwise learned a second
    # jump after landing that crashed 80 % of the time, because r_h pays height at every step)
    d_flight: bool = False  # not in the paper: jump forward's d (in r_d and the end bonus) is the
    # first jump's flight distance, take-off to touchdown, from its touchdown on, and 0 before it.
    # Otherwise d is the trunk's travel x - x0 up to the first landing (rewards.py), which adds the
    # lean before take-off to the flight: the rigid jump's trunk was 1.35 m ahead at touchdown for
    # a 0.94 m flight, so d_max = 1.3 capped r_d and a longer flight paid nothing more
    reward: str = ""  # changes to rewards.py's STAGE2 constants for this run, e.g. "d_max=2.0"
    w_a: float = 0.1  # imitation reward scale
    w_b: float = 2.0  # imitation reward sharpness [1 / action^2]
    obs_noise: bool = True
    k_hip: float = None  # [N m/rad] spring stiffness (springs robot; None = the stage-1 file's)
    k_thigh: float = None  # [N m/rad]
    k_calf: float = None  # [N m/rad]
    spring_damping: float = None  # [N m s/rad] c of every active spring
    randomize: bool = False  # domain randomisation (Table II) in every episode
    rand_level: float = 1.0  # scales the randomisation ranges, 0 = nominal robot
    workers: int = 0  # rollout processes; 0 = number of cores
    out: str = "runs"
    run_dir: str = ""  # empty = <out>/<task>_<robot>_stage2_seed<seed>
    resume: bool = False
    overwrite: bool = False


ROBOTS = ("springs", "rigid")
HIDDEN = (64, 64)


def with_recipe(cfg):
    """The config with every None setting taken from its task's recipe."""
    check_task(cfg.task)
    if cfg.task not in RECIPES:
        raise ValueError(f"stage 2 has recipes for {', '.join(RECIPES)}, not {cfg.task}")
    return replace(cfg, **{k: v for k, v in RECIPES[cfg.task].items() if getattr(cfg, k) is None})


def validate(cfg):
    check_task(cfg.task)
    if cfg.task not in rewards.STAGE2:
        raise ValueError(f"stage 2 has dense rewards for {', '.join(rewards.STAGE2)}, not {cfg.task}")
    if cfg.robot not in ROBOTS:
        raise ValueError(f"unknown robot {cfg.robot!r}; choose one of {', '.join(ROBOTS)}")
    if not cfg.init:
        raise ValueError("--init STAGE1_POLICY is required: stage 2 starts from a stage-1 policy file")
    if cfg.bc_steps < 0 or cfg.bc_epochs < 0 or cfg.bc_noise < 0:
        raise ValueError("--bc-steps, --bc-epochs and --bc-noise must be zero or positive")
    if cfg.bc_rounds < 1:
        raise ValueError(f"--bc-rounds must be at least 1, got {cfg.bc_rounds}")
    for name in ("rollout_steps", "minibatch", "epochs"):
        if getattr(cfg, name) <= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {getattr(cfg, name)}")
    for name in ("imitation_steps", "finetune_steps"):
        if getattr(cfg, name) < 0:
            raise ValueError(f"--{name.replace('_', '-')} must be zero or positive, got {getattr(cfg, name)}")
    if cfg.imitation_steps + cfg.finetune_steps <= 0:
        raise ValueError("the budget --imitation-steps + --finetune-steps must be positive")
    for name in ("lr", "clip", "w_a", "w_b"):
        if not getattr(cfg, name) > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {getattr(cfg, name)}")
    if cfg.workers < 0:
        raise ValueError(f"--workers must be positive (or 0 for the number of cores), got {cfg.workers}")
    if not 0.0 <= cfg.rand_level <= 1.0:
        raise ValueError(f"--rand-level must be in [0, 1], got {cfg.rand_level}")
    if cfg.select_every < 0 or cfg.select_episodes <= 0 or cfg.patience < 0:
        raise ValueError("--select-every and --patience must be >= 0 and --select-episodes positive")
    if cfg.bc_select and not (cfg.select_every and cfg.bc_steps):
        raise ValueError("--bc-select needs --bc-steps and --select-every (the fine-tuned networks must be "
                         "scored too)")
    if cfg.freeze_norm and not cfg.bc_steps:
        raise ValueError("--freeze-norm needs --bc-steps (the normaliser it keeps is the cloning's)")
    if cfg.h_until_landing and cfg.task not in ("jump_in_place", "jump_forward"):
        raise ValueError(f"--h-until-landing is for the single jumps (jump_in_place, jump_forward), not {cfg.task}")
    if cfg.d_flight and cfg.task != "jump_forward":
        raise ValueError(f"--d-flight is for jump_forward's distance reward, not {cfg.task}")
    rewards.constants(cfg.task, 2, cfg.reward)  # an unknown name or a bad value: one line that says so
    go1_env.check_spring_flags(cfg.robot, asdict(cfg))
    go1_env.spring_params(asdict(cfg))
    if cfg.resume and cfg.overwrite:
        raise ValueError("choose either --resume or --overwrite, not both")


# --- networks -----------------------------------------------------------------------------------
def mlp(n_in, n_out):
    return nn.Sequential(nn.Linear(n_in, HIDDEN[0]), nn.Tanh(), nn.Linear(HIDDEN[0], HIDDEN[1]), nn.Tanh(),
                         nn.Linear(HIDDEN[1], n_out))


class ActorCritic(nn.Module):
    """Gaussian policy with a state-independent log std, and a value network, both [64, 64] tanh."""

    def __init__(self, obs_dim=OBS_DIM_FLIGHT, act_dim=ACT_DIM, log_std_init=-1.0, critic_extra=0):
        super().__init__()
        self.actor = mlp(obs_dim, act_dim)
        self.critic = mlp(obs_dim + critic_extra, 1)
        self.log_std = nn.Parameter(torch.full((act_dim,), float(log_std_init)))
        with torch.no_grad():  # small last layers: start near a = 0 and V = 0
            self.actor[-1].weight.mul_(0.01)
            self.actor[-1].bias.zero_()
            self.critic[-1].weight.mul_(0.1)

    def dist(self, obs):
        # validate_args=False: a non-finite std is caught by the learner's own check, with its message
        return torch.distributions.Normal(self.actor(obs), self.log_std.exp(), validate_args=False)

    def value(self, obs):
        return self.critic(obs).squeeze(-1)


def numpy_weights(net):
    """Layers of a Sequential MLP as [(W, b), ...] numpy arrays, for the workers."""
    return [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy()) for m in net if isinstance(m, nn.Linear)]


def np_forward(layers, x):
    for i, (W, b) in enumerate(layers):
        x = W @ x + b
        if i < len(layers) - 1:
            x = np.tanh(x)
    return x


# --- what the value network sees ------------------------------------------------------------------
# With --critic-privileged the value network gets three more inputs that the 16-D observation
# lacks: forward travel x - x0 [m], forward velocity [m/s] and the elapsed fraction of the episode.
# The jump-forward reward r_d pays k_d (x - x0) at every step until the time limit, so the value of
# a state depends on exactly these; without them the critic cannot tell a long jump from a short
# one. The policy still sees only the observation, so the trained network needs nothing more.
PRIVILEGED = 3


def privileged(env, info):
    return [info["pos"][0] - env.x0, info["vel"][0], info["t"] / env.max_steps]


# --- observation normaliser -----------------------------------------------------------------------
class RunningNorm:
    """Running mean / variance from (count, sum, sum of squares) batches; clipped output."""

    def __init__(self, dim, clip=10.0):
        self.n, self.mean, self.m2, self.clip = 0, np.zeros(dim), np.zeros(dim), clip

    def update(self, x):
        x = np.asarray(x, dtype=float)
        count = x.shape[0]
        if count == 0:
            return
        b_mean = x.mean(0)
        b_m2 = ((x - b_mean) ** 2).sum(0)
        n = self.n + count
        delta = b_mean - self.mean
        self.mean = self.mean + delta * count / n
        self.m2 = self.m2 + b_m2 + delta ** 2 * self.n * count / n
        self.n = n

    @property
    def std(self):
        if self.n < 2:
            return np.ones_like(self.mean)
        return np.maximum(np.sqrt(self.m2 / self.n), 1e-3)

    def __call__(self, x, mean=None, std=None):
        mean = self.mean if mean is None else mean
        std = self.std if std is None else std
        return np.clip((x - mean) / std, -self.clip, self.clip)


# --- GAE (Schulman et al. 2016) ---------------------------------------------------------------------
def gae(rewards_, values, last_value, gamma, lam):
    """Advantages and returns of one whole episode, arrays (T,). last_value is V(s_T): the value of
    the last observation if the time limit truncated the episode (the task goes on, so bootstrap),
    0 if it terminated early (a true end)."""
    T = len(rewards_)
    adv = np.zeros(T)
    next_adv, next_v = 0.0, last_value
    for t in reversed(range(T)):
        delta = rewards_[t] + gamma * next_v - values[t]  # TD error
        next_adv = delta + gamma * lam * next_adv
        adv[t], next_v = next_adv, values[t]
    return adv, adv + values


def ppo_loss(new_logp, old_logp, adv, clip):
    """Clipped surrogate: -mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A))."""
    ratio = torch.exp(new_logp - old_logp)
    return -torch.min(ratio * adv, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * adv).mean()


# --- rollouts: one whole episode per job ----------------------------------------------------------------
def stage2_env(c, seed=0):
    """The training world of a config dict: the rollout workers and the selection scoring use this
    one constructor, so that both pay the same reward on the same robot."""
    springs = SpringParams(**c["spring_params"]) if c["spring_params"] else None
    return Go1Env(c["task"], springs=c["robot"] == "springs", obs_noise=c["obs_noise"], seed=seed, flight_flag=True,
                  reward_stage=2, randomize=c["randomize"], rand_level=c["rand_level"], spring_params=springs,
                  h_until_landing=c["h_until_landing"], d_flight=c["d_flight"], reward=c.get("reward", ""))


class RolloutWorker:
    """One env and its stage-1 controller (the imitation target)."""

    def __init__(self, cfg_dict, stage1_params):
        self.cfg = cfg_dict
        self.env = stage2_env(cfg_dict)
        self.teacher = Stage1Controller(stage1_params, self.env.home_action, cfg_dict["task"])
        self.privileged = cfg_dict["critic_privileged"]

    def close(self):
        self.env.close()

    def critic_input(self, s, info):
        return np.concatenate([s, privileged(self.env, info)]) if self.privileged else s

    def episode(self, job):
        """One episode from reset(seed) to its end. phase: imitation | finetune (the network acts),
        teacher (stage 1 acts, cloning data) or student (the network acts, stage 1 labels)."""
        actor, critic, log_std, mean, std, phase, seed = job
        rng = np.random.default_rng([seed, 2])  # action noise, apart from the env's two streams
        std_a = np.exp(log_std)
        obs, info = self.env.reset(seed=seed)
        self.teacher.reset()
        out = {k: [] for k in ("obs_raw", "obs", "critic_in", "actions", "a_ars", "logp", "values", "rewards",
                               "imit_err")}
        ep_return, terms = 0.0, {}
        while True:
            s = np.clip((obs - mean) / std, -10.0, 10.0)
            mu = np_forward(actor, s)
            a = mu + std_a * rng.standard_normal(ACT_DIM)
            logp = float(-0.5 * (((a - mu) / std_a) ** 2).sum() - np.log(std_a).sum() - 0.5 * ACT_DIM * math.log(2 * math.pi))
            a_ars, landing = self.teacher.act(obs, info)  # what stage 1 would do here
            if phase == "teacher":  # behaviour-cloning data: the stage-1 controller itself acts,
                # with a little noise so that the data also covers states just off its path (DART)
                mu = a_ars.copy()
                a = a_ars + self.cfg["bc_noise"] * rng.standard_normal(ACT_DIM)
            elif phase == "student":  # DAgger rounds: the network acts, stage 1 only labels
                a = mu + self.cfg["bc_noise"] * rng.standard_normal(ACT_DIM)
            a_env = np.clip(a, -1.0, 1.0)
            c_in = self.critic_input(s, info)
            obs_next, r_env, terminated, truncated, info = self.env.step(a_env, landing=landing and phase == "teacher")
            r = rewards.r_imitation(a_env, a_ars, self.cfg["w_a"], self.cfg["w_b"]) if phase == "imitation" else r_env
            for k, v in (("obs_raw", obs), ("obs", s), ("critic_in", c_in), ("actions", a), ("a_ars", a_ars),
                         ("logp", logp), ("values", np_forward(critic, c_in)[0]), ("rewards", r),
                         ("imit_err", float(np.linalg.norm(np.clip(mu, -1, 1) - a_ars)))):
                out[k].append(v)
            ep_return += r
            for k, v in info["terms"].items():
                terms[k] = terms.get(k, 0.0) + v
            obs = obs_next
            if terminated or truncated:
                break
        out = {k: np.array(v) for k, v in out.items()}
        s = np.clip((obs - mean) / std, -10.0, 10.0)
        out["last_value"] = float(np_forward(critic, self.critic_input(s, info))[0]) if truncated else 0.0
        m = info["metrics"]
        out["episode"] = {"return": ep_return, "terms": terms, "max_height": m["max_height"],
                          "distance": m["distance"], "success": m["success"], "landing_force": m["landing_force"]}
        return out


def make_worker(cfg_dict, stage1_params, index):
    return RolloutWorker(cfg_dict, stage1_params)


def collect(pool, model, norm, phase, n_steps, seeds):
    """Whole episodes, in the order of `seeds`, until they hold at least n_steps transitions: the
    same episodes for any number of workers."""
    net = (numpy_weights(model.actor), numpy_weights(model.critic), model.log_std.detach().numpy().copy(),
           norm.mean.copy(), norm.std.copy(), phase)
    jobs = (net + (s,) for s in seeds)
    return pool.run(jobs, enough=lambda eps: sum(len(e["rewards"]) for e in eps) >= n_steps)


# --- policy file --------------------------------------------------------------------------------------
FORMAT = "go1-stage2"


def save_policy(path, model, norm, task, robot, config):
    obj = {"format": FORMAT, "task": task, "robot": robot, "stage": 2, "obs_dim": OBS_DIM_FLIGHT,
           "act_dim": ACT_DIM, "actor": model.actor.state_dict(), "log_std": model.log_std.detach().clone(),
           "obs_mean": torch.tensor(norm.mean), "obs_std": torch.tensor(norm.std), "config": json.dumps(config)}
    common.write_file(path, torch_bytes(obj))


def torch_bytes(obj):
    """A writer of obj's torch serialisation: made in memory first, so that a full disk fails in
    the file's write (an OSError that names the file), not inside torch."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    return lambda f: f.write(buf.getvalue())


def load_policy(path, task=None, robot=None):
    """-> (actor layers as numpy, obs_mean, obs_std, meta); checks format, task, robot, sizes."""
    if not os.path.isfile(path):
        raise PolicyFileError(f"policy file {path} does not exist")
    try:
        obj = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:
        raise PolicyFileError(f"{path} is not a readable stage-2 policy file ({type(e).__name__})") from None
    if not isinstance(obj, dict) or obj.get("format") != FORMAT:
        raise PolicyFileError(f"{path} is not a stage-2 policy file")
    if task is not None and obj["task"] != task:
        raise PolicyFileError(f"{path} was trained for task {obj['task']}, not {task}")
    if robot is not None and obj["robot"] != robot:
        raise PolicyFileError(f"{path} was trained for the {obj['robot']} robot, not {robot}")
    if obj["obs_dim"] != OBS_DIM_FLIGHT or tuple(obj["obs_mean"].shape) != (OBS_DIM_FLIGHT,):
        raise PolicyFileError(f"{path} expects {obj['obs_dim']}-D observations, stage 2 uses {OBS_DIM_FLIGHT}")
    net = mlp(OBS_DIM_FLIGHT, ACT_DIM)
    net.load_state_dict(obj["actor"])
    meta = {k: obj[k] for k in ("task", "robot", "stage", "obs_dim")}
    meta["config"] = json.loads(obj["config"])
    return numpy_weights(net), obj["obs_mean"].numpy(), obj["obs_std"].numpy(), meta


class Stage2Runner:
    """The trained network as a controller: deterministic mean action, no selector, no filter."""

    def __init__(self, layers, mean, std):
        self.layers, self.mean, self.std = layers, mean, std

    def reset(self):
        pass

    def act(self, obs, info):
        s = np.clip((obs - self.mean) / self.std, -10.0, 10.0)
        return np.clip(np_forward(self.layers, s), -1.0, 1.0), False


def load_stage2_runner(path):
    """For evaluate.py: -> (stage, meta, make(env) -> controller)."""
    layers, mean, std, meta = load_policy(path)
    return 2, meta, lambda env: Stage2Runner(layers, mean, std)


# --- main ----------------------------------------------------------------------------------------------
def parse_args(argv=None):
    return common.parse_config(Config, argv, "Stage 2: PPO warm-started from a stage-1 policy (see the docstring).")


PROGRESS_FIELDS = ["update", "phase", "env_steps", "wall_time", "mean_return", "r_h", "r_c", "r_d", "r_s",
                   "r_theta", "r_bonus", "imitation_error", "max_height", "distance", "landing_force",
                   "success", "episodes", "policy_std", "pg_loss", "v_loss", "learn_frac", "select_return"]


def early_stop(scores, patience):
    """The recipe's stopping rule: the last `patience` scores are none of them better than the best
    before them (patience 0: never stop early)."""
    return bool(patience) and len(scores) > patience and max(scores[-patience:]) <= max(scores[:-patience])


def select_score(env, model, norm, seed, n_episodes):
    """Mean dense return of the network's mean action on n_episodes fixed episodes, the same for
    every candidate network (seeds of their own, apart from training's and evaluation's)."""
    runner = Stage2Runner(numpy_weights(model.actor), norm.mean.copy(), norm.std.copy())
    seeds = [common.train_seed(seed, "ppo_select", e) for e in range(n_episodes)]
    return float(np.mean([go1_env.run_episode(env, runner, seed=s)[0] for s in seeds]))


def behaviour_cloning(cfg, model, norm, pool, score=None):
    """Not in the paper (an option): supervised regression of the actor's mean onto the stage-1
    controller's actions, in rounds (DAgger, Ross et al. 2011). Round 1 lets stage 1 drive; later
    rounds let the network drive while stage 1, run alongside, labels the states it reaches; each
    round refits on all data so far. Both add bc_noise to the executed actions (DART). The later
    rounds label the states the network itself reaches, which stage 1's own runs never visit.
    Measured on jump in place with springs: cloned with or without the later rounds, the network
    crouches and jumps, but its deterministic policy lets a knee touch the ground in the crouch;
    PPO's imitation and fine-tuning phases then make it land safely.
    score(model, norm), if given (--bc-select): each round's fitted network is scored and the best
    one, with the normaliser it was fitted with, is what the function leaves in model and norm;
    -> its score (None without score). A round's refit can lose what the round before had learnt:
    on the back-flip the network driving rounds 10-15 landed 58, 1, 75, 63, 30 and 25 % of its flips."""
    t0 = time.time()
    raws, targets = [], []
    bc_opt = torch.optim.Adam(model.actor.parameters(), lr=1e-3)
    per_round = math.ceil(cfg.bc_steps / cfg.bc_rounds)
    best = None  # (score, round, actor weights, normaliser n, mean, m2)
    for k in range(cfg.bc_rounds):
        seeds = (common.train_seed(cfg.seed, "ppo_rollout", 0, k, j) for j in itertools.count())
        parts = collect(pool, model, norm, "teacher" if k == 0 else "student", per_round, seeds)
        rng = np.random.default_rng(common.train_seed(cfg.seed, "ppo_learner", 0, k))
        raw = np.concatenate([p["obs_raw"] for p in parts])
        raws.append(raw)
        targets.append(np.concatenate([p["a_ars"] for p in parts]))
        norm.update(raw)
        obs = torch.as_tensor(norm(np.concatenate(raws)), dtype=torch.float32)
        target = torch.as_tensor(np.concatenate(targets), dtype=torch.float32)
        assert obs.shape == (target.shape[0], OBS_DIM_FLIGHT)
        for epoch in range(cfg.bc_epochs):
            perm = rng.permutation(obs.shape[0])
            for i in range(0, len(perm), cfg.minibatch):
                idx = torch.as_tensor(perm[i:i + cfg.minibatch])
                loss = ((model.actor(obs[idx]) - target[idx]) ** 2).sum(-1).mean()
                bc_opt.zero_grad()
                loss.backward()
                bc_opt.step()
        with torch.no_grad():
            err = (model.actor(obs).clamp(-1, 1) - target).norm(dim=-1).mean().item()
        eps = [p["episode"] for p in parts]
        who = "stage 1" if k == 0 else "network"
        jumps = (f", {who} drove: h {np.mean([e['max_height'] for e in eps]):.3f} m, "
                 f"ok {np.mean([e['success'] for e in eps]):.0%}") if eps else ""
        scored = ""
        if score is not None:
            s = score(model, norm)
            scored = f", scored {s:.3f}"
            if best is None or s > best[0]:
                best = (s, k, copy.deepcopy(model.actor.state_dict()), norm.n, norm.mean.copy(), norm.m2.copy())
        print(f"behaviour cloning round {k + 1}/{cfg.bc_rounds}: {obs.shape[0]} steps, action error {err:.3f}"
              f"{jumps}{scored}, {time.time() - t0:.0f} s", flush=True)
    if best is None:
        return None
    s, k, state, norm.n, norm.mean, norm.m2 = best
    model.actor.load_state_dict(state)
    print(f"behaviour cloning keeps round {k + 1}'s network (scored {s:.3f})", flush=True)
    return s


def train(cfg):
    cfg = with_recipe(cfg)
    validate(cfg)
    stage1_params, stage1_meta = go1_env.load_stage1(cfg.init, task=cfg.task, robot=cfg.robot)
    springs, notes = go1_env.trained_springs(cfg.init, stage1_meta, asdict(cfg))
    for note in notes:
        print(f"note: {note}", flush=True)
    cfg = go1_env.with_springs(cfg, springs)
    run_dir = cfg.run_dir or os.path.join(cfg.out, f"{cfg.task}_{cfg.robot}_stage2_seed{cfg.seed}")
    config = common.run_config(cfg, run_dir=run_dir, stage=2, spring_params=go1_env.robot_config(cfg.robot, springs))
    resuming = common.prepare_run_dir(run_dir, config, "checkpoint.pt", cfg.resume, cfg.overwrite)
    n_workers = cfg.workers or os.cpu_count() or 1
    torch.manual_seed(cfg.seed)
    model = ActorCritic(log_std_init=cfg.log_std_init, critic_extra=PRIVILEGED if cfg.critic_privileged else 0)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, eps=1e-5)
    norm = RunningNorm(OBS_DIM_FLIGHT)
    update, env_steps, phase_steps, finetune_updates, wall_offset = 0, 0, 0, 0, 0.0
    phase = "imitation" if cfg.imitation_steps > 0 else "finetune"
    best_score, best_update, scores, select_env = -math.inf, 0, [], None

    def selection_env():  # made once, in this process, while the workers wait
        nonlocal select_env
        if select_env is None:
            select_env = stage2_env(config)
        return select_env
    ckpt_path, progress_path = os.path.join(run_dir, "checkpoint.pt"), os.path.join(run_dir, "progress.csv")
    policy_path = os.path.join(run_dir, "policy.pt")

    def save_checkpoint():
        ck = {"model": model.state_dict(), "optimizer": opt.state_dict(), "norm_n": norm.n,
              "norm_mean": torch.tensor(norm.mean), "norm_m2": torch.tensor(norm.m2), "update": update,
              "env_steps": env_steps, "phase": phase, "phase_steps": phase_steps, "finetune_updates": finetune_updates,
              "wall_time": time.time() - t_start,
              "best_score": best_score, "best_update": best_update, "scores": scores}
        common.write_file(ckpt_path, torch_bytes(ck))
    if resuming:
        ck = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        model.load_state_dict(ck["model"])
        opt.load_state_dict(ck["optimizer"])
        norm.n, norm.mean, norm.m2 = int(ck["norm_n"]), ck["norm_mean"].numpy(), ck["norm_m2"].numpy()
        update, env_steps, phase_steps = int(ck["update"]), int(ck["env_steps"]), int(ck["phase_steps"])
        finetune_updates = int(ck["finetune_updates"])
        phase, wall_offset = ck["phase"], float(ck["wall_time"])
        best_score, best_update, scores = float(ck["best_score"]), int(ck["best_update"]), list(ck["scores"])
        print(f"resuming {run_dir} at update {update} ({phase}), {env_steps} env steps", flush=True)
    common.trim_progress(progress_path, PROGRESS_FIELDS, "update", update)

    pool = common.WorkerPool(n_workers, functools.partial(make_worker, config, stage1_params), RolloutWorker.episode)
    total_budget = cfg.imitation_steps + cfg.finetune_steps
    t_start = time.time() - wall_offset
    try:
        if cfg.bc_steps > 0 and not resuming:
            score = None
            if cfg.bc_select:
                score = lambda m, n: select_score(selection_env(), m, n, cfg.seed, cfg.select_episodes)  # noqa: E731
            clone_score = behaviour_cloning(cfg, model, norm, pool, score=score)
            if clone_score is not None:  # the clone is the first candidate (update 0)
                best_score, scores = clone_score, [clone_score]
                save_policy(policy_path, model, norm, cfg.task, cfg.robot,
                            config | {"selected_update": 0, "selected_score": best_score})
            save_checkpoint()  # a kill from here on resumes after the cloning
        print(f"columns: err = action error against stage 1; R = mean episode return of the rollout, height = "
              f"highest trunk height (standing: {go1_env.STANDING_Z[cfg.robot]:.2f} m), d = forward travel, "
              f"ok = success, over its episodes; std = exploration std; learn = the learner's share of the time; "
              f"select = the mean policy's score on {cfg.select_episodes} fixed episodes", flush=True)
        eta_t0, eta_steps0 = time.time(), env_steps  # the ETA from the PPO updates alone, not the cloning
        while True:
            budget = cfg.imitation_steps if phase == "imitation" else cfg.finetune_steps
            if early_stop(scores, cfg.patience):
                print(f"early stop: no better score in the last {cfg.patience} scorings (best {best_score:.3f} at "
                      f"update {best_update})", flush=True)
                break
            if phase_steps >= budget:
                if phase == "imitation":
                    phase, phase_steps = "finetune", 0
                    continue
                break
            t0 = time.time()
            seeds = (common.train_seed(cfg.seed, "ppo_rollout", 1, update, j) for j in itertools.count())
            parts = collect(pool, model, norm, phase, cfg.rollout_steps, seeds)
            t_collect = time.time() - t0

            gamma = cfg.gamma_imitation if phase == "imitation" else cfg.gamma
            advs, rets = zip(*(gae(p["rewards"], p["values"], p["last_value"], gamma, cfg.gae_lambda) for p in parts))
            cat = lambda k: np.concatenate([p[k] for p in parts])  # noqa: E731
            obs_b = torch.as_tensor(cat("obs"), dtype=torch.float32)
            crit_b = torch.as_tensor(cat("critic_in"), dtype=torch.float32)
            act_b = torch.as_tensor(cat("actions"), dtype=torch.float32)
            logp_b = torch.as_tensor(cat("logp"), dtype=torch.float32)
            adv_b = torch.as_tensor(np.concatenate(advs), dtype=torch.float32)
            adv_b = (adv_b - adv_b.mean()) / (adv_b.std() + 1e-8)  # normalised over the whole rollout
            ret_b = torch.as_tensor(np.concatenate(rets), dtype=torch.float32)
            N = obs_b.shape[0]
            assert obs_b.shape == (N, OBS_DIM_FLIGHT) and act_b.shape == (N, ACT_DIM)
            assert adv_b.shape == ret_b.shape == logp_b.shape == (N,)
            if not (torch.isfinite(adv_b).all() and torch.isfinite(obs_b).all() and torch.isfinite(crit_b).all()):
                raise RuntimeError(f"non-finite rollout data at update {update + 1}; the last good checkpoint is kept")

            rng = np.random.default_rng(common.train_seed(cfg.seed, "ppo_learner", 1, update))
            pg_losses, v_losses = [], []
            for _ in range(cfg.epochs):
                perm = rng.permutation(N)
                for i in range(0, N, cfg.minibatch):
                    idx = torch.as_tensor(perm[i:i + cfg.minibatch])
                    dist = model.dist(obs_b[idx])
                    new_logp = dist.log_prob(act_b[idx]).sum(-1)
                    pg = ppo_loss(new_logp, logp_b[idx], adv_b[idx], cfg.clip)
                    v = ((model.value(crit_b[idx]) - ret_b[idx]) ** 2).mean()
                    loss = pg + cfg.vf_coef * v - cfg.ent_coef * dist.entropy().sum(-1).mean()
                    if not torch.isfinite(loss):
                        raise RuntimeError(f"learning produced a non-finite loss at update {update + 1}; "
                                           "the last good checkpoint is kept")
                    opt.zero_grad()
                    loss.backward()
                    nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
                    opt.step()
                    pg_losses.append(pg.item())
                    v_losses.append(v.item())
            with torch.no_grad():
                finite = (all(torch.isfinite(p).all() for p in model.parameters())
                          and torch.isfinite(model.actor(obs_b)).all() and torch.isfinite(model.value(crit_b)).all())
            if not finite:
                raise RuntimeError(f"the update made the network non-finite at update {update + 1}; "
                                   "the last good checkpoint is kept")
            if not cfg.freeze_norm:
                norm.update(cat("obs_raw"))
            update += 1
            env_steps += N
            phase_steps += N
            wall = time.time() - t_start
            t_learn = time.time() - t0 - t_collect

            eps = [p["episode"] for p in parts]
            imit_err = float(cat("imit_err").mean())
            row = {"update": update, "phase": phase, "env_steps": env_steps, "wall_time": round(wall, 2),
                   "imitation_error": imit_err, "episodes": len(eps),
                   "policy_std": float(model.log_std.detach().exp().mean()), "pg_loss": float(np.mean(pg_losses)),
                   "v_loss": float(np.mean(v_losses)), "learn_frac": t_learn / (t_learn + t_collect),
                   "mean_return": float(np.mean([e["return"] for e in eps]))}
            for k in ("max_height", "distance", "landing_force", "success"):
                row[k] = float(np.mean([e[k] for e in eps]))
            for k in ("r_h", "r_c", "r_d", "r_s", "r_theta", "r_bonus"):
                row[k] = float(np.mean([e["terms"].get(k, 0.0) for e in eps]))
            selected = ""
            finetune_updates += phase == "finetune"
            if cfg.select_every and phase == "finetune":
                if finetune_updates % cfg.select_every == 0 or phase_steps >= cfg.finetune_steps:
                    row["select_return"] = select_score(selection_env(), model, norm, cfg.seed, cfg.select_episodes)
                    scores.append(row["select_return"])
                    if row["select_return"] > best_score:
                        best_score, best_update = row["select_return"], update
                        save_policy(policy_path, model, norm, cfg.task, cfg.robot,
                                    config | {"selected_update": update, "selected_score": best_score})
                    selected = f" | select {row['select_return']:.3f} (best {best_score:.3f} @ {best_update})"
            switch = phase == "imitation" and imit_err < cfg.imitation_target
            if switch:  # decided before the checkpoint, so that a resumed run makes the same switch
                phase, phase_steps = "finetune", 0
            common.append_row(progress_path, PROGRESS_FIELDS, row)
            if best_score == -math.inf:  # nothing scored yet: policy.pt is the latest network
                save_policy(policy_path, model, norm, cfg.task, cfg.robot, config)
            save_checkpoint()
            eta = (time.time() - eta_t0) / max(env_steps - eta_steps0, 1) * max(total_budget - env_steps, 0)
            print(f"upd {update:4d} {row['phase']:9s} | steps {env_steps:8d} | err {imit_err:.3f} | R {row['mean_return']:.3f} "
                  f"height {row['max_height']:.3f} m d {row['distance']:+.3f} m ok {row['success']:.0%} | "
                  f"std {row['policy_std']:.2f} learn {row['learn_frac']:.0%}{selected} | {wall / 60:5.1f} min, "
                  f"ETA {eta / 60:5.1f} min", flush=True)
            if switch:
                print(f"imitation reached error {imit_err:.3f} < {cfg.imitation_target} after {update} updates",
                      flush=True)
    finally:
        pool.close()
        if select_env is not None:
            select_env.close()
    print(f"done: {run_dir}/policy.pt", flush=True)
    return run_dir


def main(argv=None):
    common.stop_on_term()
    try:
        train(parse_args(argv))
    except (ValueError, RuntimeError, PolicyFileError) as e:
        print(f"ppo.py: error: {str(e).splitlines()[0]}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("ppo.py: interrupted; continue with --resume", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
