"""Stage 2: PPO refines the stage-1 jump (paper Sec. II-B-2; its reward: Sec. III-D-2b).

One network, two phases:
  1. the warm start, by behaviour cloning: the actor's mean regressed onto a_ars, what the stage-1 controller does in
     the same state, in DAgger rounds (Ross et al. 2011), with DART noise (Laskey et al. 2017) where the recipe has
     it (bc_noise). PPO on the paper's imitation reward (Sec. II-B-2) never left the standing pose here.
  2. fine-tuning: the dense reward, Eq. (8) with the terms of Eq. (9)-(12) and Table IV.
The network sees the flight flag b (16-D observation) and acts alone: no selector, no filter.

PPO (Schulman et al. 2017) trains the policy of Eq. (2), a network NN(s), per update:
    collect >= rollout_steps transitions (whole episodes) with pi_old
    A_t = GAE(gamma, lambda), R_t = A_t + V(s_t)        an early end is a true end (V(s_T) = 0); so is the
                                                        time limit where it pays an end bonus; else V(s_T)
    for epochs, for minibatches:  L = -min(rho A, clip(rho, 1 - eps, 1 + eps) A) + vf_coef (V - R)^2
                                  rho = pi(a|s) / pi_old(a|s); eps = clip, lambda = gae_lambda
Every select_every updates the mean policy is scored on fixed episodes; policy.npz keeps the best one, and
fine-tuning stops after `patience` scorings without a better score.

    python ppo.py --task jump_in_place --robot springs --init results/jump_in_place_springs/seed1/stage1.npz

Run folder (default runs/<task>_<robot>_stage2_seed<seed>): config.json (with the --init file's SHA-256),
progress.csv, checkpoint.pt (--resume continues the run exactly) and policy.npz (what evaluate.py loads). Every
episode is seeded from (seed, update, index), so a run is the same for any number of workers.
"""
import copy
import functools
import io
import itertools
import math
import os
import time

import numpy as np
import torch
import torch.nn as nn

import common
import go1_env
import rewards
from go1_env import ACT_DIM, OBS_DIM_FLIGHT, Go1Env, Stage1Controller, mlp_forward

torch.set_num_threads(1)


# --- the recipe: one entry per task, the same for both robots and every seed --------------------
# Not in the paper: the cloning as the warm start, a small exploration std, the best-scored network kept, the early
# stop, the normaliser frozen after the cloning (moved, it lost the back-flip clone its flips); h_until_landing: r_h
# pays nothing after the first landing (else a second jump that crashed; NOTES: "Stage 2 (PPO)").
JUMP = dict(bc_steps=100_000, bc_rounds=5, bc_epochs=10, bc_noise=0.05, bc_select=False, log_std_init=-2.5,
            finetune_steps=2_000_000, rollout_steps=4096, lr=2e-4, select_every=10, select_episodes=8, patience=15,
            critic_privileged=False, critic_roll=False, h_until_landing=True, bc_decay=False)
# cloned without action noise, the best-scored round kept: stage 1 fails under noise, and its clone learnt it (NOTES)
NOISE_FREE = dict(bc_noise=0.0, bc_select=True)
RECIPES = {
    "jump_in_place": JUMP,
    # the critic sees the travel (r_d pays at the first touchdown); the score climbs slowly: 30 scorings (NOTES)
    "jump_forward": JUMP | NOISE_FREE | dict(critic_privileged=True, patience=30),
    # as jump forward, r_h pays every jump; the critic also sees the roll, which ends its falls; std 0.03; 1 M steps:
    # the best came by 0.45 M (NOTES: "Before the final retraining")
    "pronk": JUMP | NOISE_FREE | dict(critic_privileged=True, critic_roll=True, h_until_landing=False, patience=30,
                                      log_std_init=-3.5, finetune_steps=1_000_000),
    # 15 longer cloning rounds, each fit's lr falling from 1e-3 to 0, to learn the tuck's few steps; fine-tuned at std
    # 0.01 and lr 2e-5 (higher: no flips), on 16 k-step rollouts and 32 scoring episodes (NOTES: "Back-flip")
    "backflip": JUMP | NOISE_FREE | dict(bc_steps=450_000, bc_rounds=15, bc_epochs=40, bc_decay=True, patience=10,
                                         lr=2e-5, log_std_init=-4.6, rollout_steps=16384, finetune_steps=600_000,
                                         select_every=1, select_episodes=32, critic_privileged=True,
                                         h_until_landing=False),
}
# Not in the paper: critic_privileged also gives the value network the forward travel x - x0 [m], the forward
# velocity [m/s] and the elapsed fraction of the episode, because V depends on them where r_d pays a distance.
PRIVILEGED = 3
ROLL = 2  # critic_roll: the trunk's roll [rad] and its rate about the world x axis [rad/s], unseen by the actor


def critic_extra(c):  # the value network's inputs beyond the observation, for a config (dict) c
    return PRIVILEGED * c["critic_privileged"] + ROLL * c["critic_roll"]


# Not in the recipes: PPO's own settings (Sec. IV-A: gamma 0.999, clip 0.1, [64, 64] networks; its "batch size 4096"
# is the rollout, in minibatches of 128, as in the authors' configs, not SB3's minibatch size).
PPO = dict(minibatch=128, epochs=10, gamma=0.999, gae_lambda=0.95, clip=0.1, vf_coef=0.5, max_grad_norm=0.5)
DEFAULTS = common.RUN | dict(init="") | PPO
HELP = dict(init="the stage-1 policy file to start from (required)")
FLAGS = ("task", "robot", "init", *(k for k in common.RUN if k not in ("task", "robot")))  # the rest: --set
config = functools.partial(common.settings, DEFAULTS, RECIPES, FLAGS)  # e.g. config(task="pronk", init=...)


# --- networks (Sec. IV-A: [64, 64] tanh for both) ------------------------------------------------
class ActorCritic(nn.Module):
    """Eq. (2)'s policy: a Gaussian around NN(s) with a state-independent log std; and a value network."""

    def __init__(self, log_std_init=-1.0, critic_extra=0):
        def mlp(n_in, n_out):
            return nn.Sequential(nn.Linear(n_in, 64), nn.Tanh(), nn.Linear(64, 64), nn.Tanh(), nn.Linear(64, n_out))
        super().__init__()
        self.actor = mlp(OBS_DIM_FLIGHT, ACT_DIM)
        self.critic = mlp(OBS_DIM_FLIGHT + critic_extra, 1)
        self.log_std = nn.Parameter(torch.full((ACT_DIM,), float(log_std_init)))
        with torch.no_grad():  # small last layers: start near a = 0 and V = 0
            self.actor[-1].weight.mul_(0.01)
            self.actor[-1].bias.zero_()
            self.critic[-1].weight.mul_(0.1)


class RunningNorm:
    """Observation normaliser: running mean / variance merged batch by batch; output clipped at 10 std."""

    def __init__(self, dim):
        self.n, self.mean, self.m2 = 0, np.zeros(dim), np.zeros(dim)

    def update(self, x):  # Chan et al.'s merge of a non-empty batch (B, dim)'s mean and squared deviations
        n, b_mean = self.n + len(x), x.mean(0)
        delta = b_mean - self.mean
        self.m2 = self.m2 + ((x - b_mean) ** 2).sum(0) + delta ** 2 * self.n * len(x) / n
        self.mean, self.n = self.mean + delta * len(x) / n, n

    @property
    def std(self):
        return np.ones_like(self.mean) if self.n < 2 else np.maximum(np.sqrt(self.m2 / self.n), 1e-3)

    def __call__(self, x):
        return np.clip((x - self.mean) / self.std, -10.0, 10.0)


# --- the PPO pieces ------------------------------------------------------------------------------
def gae(rewards_, values, last_value, gamma, lam):
    """Advantages and returns of one whole episode (Schulman et al. 2016), arrays (T,). last_value
    is V(s_T) if the time limit truncated the episode, 0 if it ended early (a true end)."""
    adv, next_adv, next_v = np.zeros(len(rewards_)), 0.0, last_value
    for t in reversed(range(len(rewards_))):
        delta = rewards_[t] + gamma * next_v - values[t]  # TD error
        next_adv = delta + gamma * lam * next_adv
        adv[t], next_v = next_adv, values[t]
    return adv, adv + values


def last_value(task, truncated, v_T):
    """GAE's V(s_T): 0 after an early end; at the time limit V(s_T), unless the task pays its end bonus there
    (rewards.TIME_LIMIT_BONUS): V(s_T), learnt from states whose value holds the bonus, would count it twice."""
    return v_T if truncated and task not in rewards.TIME_LIMIT_BONUS else 0.0


def ppo_loss(new_logp, old_logp, adv, clip):
    """Clipped surrogate (Schulman et al. 2017): -mean(min(rho A, clip(rho, 1 - eps, 1 + eps) A))."""
    ratio = torch.exp(new_logp - old_logp)
    return -torch.min(ratio * adv, torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * adv).mean()


def minibatches(cfg, n, epochs, *index):
    """Index tensors of `epochs` passes over n samples in minibatches, each pass in a new order (seeded by index)."""
    rng = np.random.default_rng(common.train_seed(cfg.seed, "ppo_learner", *index))
    for _ in range(epochs):
        perm = rng.permutation(n)
        for i in range(0, n, cfg.minibatch):
            yield torch.as_tensor(perm[i:i + cfg.minibatch])


def early_stop(scores, patience):
    """The recipe's stopping rule: none of the last `patience` scores beats the best before them."""
    return bool(patience) and len(scores) > patience and max(scores[-patience:]) <= max(scores[:-patience])


# --- rollouts: one whole episode per job -----------------------------------------------------------
EPISODE_METRICS = ("max_height", "distance", "landing_force", "success")
REWARD_TERMS = ("r_h", "r_c", "r_d", "r_s", "r_theta", "r_p", "r_j", "r_bonus")  # each episode's sums, per update
PROGRESS_FIELDS = ["update", "env_steps", "sim_steps", "wall_time", "mean_return", *REWARD_TERMS,
                   "imitation_error", *EPISODE_METRICS, "episodes", "policy_std", "pg_loss", "v_loss", "select_return"]


class RolloutWorker:
    """The training world of a config dict c, on c's rewards, and its stage-1 controller (the cloning's teacher)."""

    def __init__(self, c, stage1_params, switches=None):
        springs = go1_env.SpringParams(**c["spring_params"]) if c["spring_params"] else None
        self.c, self.env = c, Go1Env(c["task"], springs=c["robot"] == "springs", obs_noise=c["obs_noise"],
                                     flight_flag=True, reward_stage=2, randomize=c["randomize"], spring_params=springs,
                                     h_until_landing=c["h_until_landing"], reward_c=c.get("rewards"))
        self.teacher = Stage1Controller(stage1_params, self.env.home_action, c["task"], **(switches or {}))

    def critic_input(self, s, info):  # critic_privileged: also x - x0, vx and t / T (PRIVILEGED); critic_roll: ROLL
        env, extra = self.env, []
        if self.c["critic_privileged"]:
            extra += [info["pos"][0] - env.x0, info["vel"][0], info["t"] / env.max_steps]
        if self.c["critic_roll"]:
            extra += [env.p.getEulerFromQuaternion(env.orn)[0], env.p.getBaseVelocity(env.robot_id)[1][0]]
        return np.concatenate([s, extra]) if extra else s

    def episode(self, job):
        """One episode. phase: finetune (the network acts), teacher (stage 1 acts), student (the network acts, stage 1
        labels: DAgger) or select (the network's mean action, as policy.npz acts)."""
        actor, critic, log_std, mean, std, phase, seed = job
        rng, std_a = np.random.default_rng([seed, 2]), np.exp(log_std)  # action noise, apart from the world's streams
        obs, info = self.env.reset(seed=seed)
        self.teacher.reset()
        keys = ("obs_raw", "obs", "critic_in", "actions", "a_ars", "logp", "values", "imit_err", "rewards")
        steps, ep_return, terms, terminated, truncated = [], 0.0, {}, False, False  # steps: a tuple of `keys` each
        while not (terminated or truncated):
            s = np.clip((obs - mean) / std, -10.0, 10.0)
            mu = mlp_forward(actor, s)
            a = mu + std_a * rng.standard_normal(ACT_DIM)
            logp = float(-0.5 * (((a - mu) / std_a) ** 2).sum() - np.log(std_a).sum()
                         - 0.5 * ACT_DIM * math.log(2 * math.pi))
            a_ars, landing = self.teacher.act(obs, info)  # what stage 1 would do here
            if phase in ("teacher", "student"):  # noise lets the data cover states just off the path (DART)
                a = (a_ars if phase == "teacher" else mu) + self.c["bc_noise"] * rng.standard_normal(ACT_DIM)
            a_env, c_in = np.clip(mu if phase == "select" else a, -1.0, 1.0), self.critic_input(s, info)
            obs_next, r, terminated, truncated, info = self.env.step(a_env, landing=landing and phase == "teacher")
            steps.append((obs, s, c_in, a, a_ars, logp, mlp_forward(critic, c_in)[0],
                          float(np.linalg.norm(np.clip(mu, -1, 1) - a_ars)), r))
            obs, ep_return = obs_next, ep_return + r
            for k, v in info["terms"].items():
                terms[k] = terms.get(k, 0.0) + v
        out = {k: np.array(v) for k, v in zip(keys, zip(*steps))}
        s = np.clip((obs - mean) / std, -10.0, 10.0)
        v_T = float(mlp_forward(critic, self.critic_input(s, info))[0])
        out["last_value"] = last_value(self.c["task"], truncated, v_T)
        out["episode"] = {"return": ep_return, **{k: info["metrics"][k] for k in EPISODE_METRICS},
                          **{k: terms.get(k, 0.0) for k in REWARD_TERMS}}
        return out


def collect(pool, model, norm, phase, seeds, n_steps=math.inf):
    """Whole episodes of the network and normaliser as they are now, one per seed, to n_steps transitions in all."""
    net = (numpy_weights(model.actor), numpy_weights(model.critic), model.log_std.detach().numpy().copy(),
           norm.mean.copy(), norm.std.copy(), phase)
    return pool.run((net + (seed,) for seed in seeds), lambda eps: sum(len(e["rewards"]) for e in eps) >= n_steps)


def episode_means(parts):  # the mean over a rollout's episodes of each of their figures
    return {k: float(np.mean([p["episode"][k] for p in parts])) for k in parts[0]["episode"]}


def select_score(pool, model, norm, cfg):
    """-> (the mean action's mean dense return on select_episodes fixed episodes, their env steps)."""
    seeds = [common.train_seed(cfg.seed, "ppo_select", e) for e in range(cfg.select_episodes)]
    parts = collect(pool, model, norm, "select", seeds)
    return episode_means(parts)["return"], sum(len(p["rewards"]) for p in parts)


def behaviour_cloning(cfg, model, norm, pool, bc, checkpoint):
    """Not in the paper: the actor's mean regressed onto the stage-1 actions in DAgger rounds, each refitting on all
    data so far. With bc_select the best-scored round's network and normaliser are kept and its score returned: a refit
    can lose what the round before learnt (NOTES: "Stage 2 (PPO)", DAgger rounds). bc: the cloning's state, which
    checkpoint() saves after each round; a resumed run goes on with the next one."""
    t0 = time.time()
    bc_opt = torch.optim.Adam(model.actor.parameters(), lr=1e-3)
    if "optimizer" in bc:
        bc_opt.load_state_dict(bc["optimizer"])
    for k in range(bc["round"], cfg.bc_rounds):
        seeds = (common.train_seed(cfg.seed, "ppo_rollout", 0, k, j) for j in itertools.count())
        parts = collect(pool, model, norm, "student" if k else "teacher", seeds,
                        math.ceil(cfg.bc_steps / cfg.bc_rounds))
        new = {key: torch.as_tensor(np.concatenate([p[key] for p in parts])) for key in ("obs_raw", "a_ars")}
        bc |= {key: torch.cat([bc[key], x]) if key in bc else x for key, x in new.items()}  # all data so far, float64
        norm.update(new["obs_raw"].numpy())
        bc["sim_steps"] = bc.get("sim_steps", 0) + len(new["obs_raw"])
        obs = torch.as_tensor(norm(bc["obs_raw"].numpy()), dtype=torch.float32)
        target = bc["a_ars"].float()
        n_batches = cfg.bc_epochs * math.ceil(len(obs) / cfg.minibatch)  # what minibatches() yields
        for i, idx in enumerate(minibatches(cfg, len(obs), cfg.bc_epochs, 0, k)):
            bc_opt.param_groups[0]["lr"] = 1e-3 * (1 - cfg.bc_decay * i / n_batches)  # bc_decay: 1e-3 to 0
            bc_opt.zero_grad()
            ((model.actor(obs[idx]) - target[idx]) ** 2).sum(-1).mean().backward()
            bc_opt.step()
        with torch.no_grad():
            err = (model.actor(obs).clamp(-1, 1) - target).norm(dim=-1).mean().item()
        drove = episode_means(parts)
        line = (f"behaviour cloning round {k + 1}/{cfg.bc_rounds}: {obs.shape[0]} steps, action error {err:.3f}, "
                f"{'stage 1' if k == 0 else 'network'} drove: h {drove['max_height']:.3f} m, ok {drove['success']:.0%}")
        if cfg.bc_select:
            s, steps = select_score(pool, model, norm, cfg)
            line += f", scored {s:.3f}"
            bc["sim_steps"] += steps
            if "best" not in bc or s > bc["best"]["score"]:
                bc["best"] = dict(score=s, round=k, actor=copy.deepcopy(model.actor.state_dict()), norm_n=norm.n,
                                  norm_mean=torch.tensor(norm.mean), norm_m2=torch.tensor(norm.m2))
        print(f"{line}, {time.time() - t0:.0f} s", flush=True)
        bc |= {"round": k + 1, "optimizer": bc_opt.state_dict()}
        if k + 1 < cfg.bc_rounds:  # the last round's state goes with the fine-tuning's first checkpoint
            checkpoint()
    if best := bc.get("best"):
        model.actor.load_state_dict(best["actor"])
        norm.n, norm.mean, norm.m2 = best["norm_n"], best["norm_mean"].numpy(), best["norm_m2"].numpy()
        print(f"behaviour cloning keeps round {best['round'] + 1}'s network (scored {best['score']:.3f})", flush=True)
        return best["score"]


def learn(cfg, model, opt, parts, update):
    """One PPO update on a rollout; -> (mean pg loss, mean value loss)."""
    for p in parts:  # each episode's own GAE, then normalised over the whole rollout
        p["adv"], p["ret"] = gae(p["rewards"], p["values"], p["last_value"], cfg.gamma, cfg.gae_lambda)
    cat = lambda k: torch.as_tensor(np.concatenate([p[k] for p in parts]), dtype=torch.float32)  # noqa: E731
    obs_b, crit_b, act_b, logp_b, adv_b, ret_b = map(cat, ("obs", "critic_in", "actions", "logp", "adv", "ret"))
    adv_b = (adv_b - adv_b.mean()) / (adv_b.std() + 1e-8)
    losses = []
    for idx in minibatches(cfg, len(obs_b), cfg.epochs, 1, update - 1):
        pi = torch.distributions.Normal(model.actor(obs_b[idx]), model.log_std.exp(), validate_args=False)  # Eq. (2)
        pg = ppo_loss(pi.log_prob(act_b[idx]).sum(-1), logp_b[idx], adv_b[idx], cfg.clip)
        v = ((model.critic(crit_b[idx]).squeeze(-1) - ret_b[idx]) ** 2).mean()
        opt.zero_grad()
        (pg + cfg.vf_coef * v).backward()  # L of the box above
        nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
        opt.step()
        losses.append((pg.item(), v.item()))
    # a non-finite loss (from the rollout or the network) leaves non-finite weights: one check, before any save
    if not all(torch.isfinite(p).all() for p in model.parameters()):
        raise RuntimeError(f"the update made the network non-finite at update {update}; the last checkpoint is kept")
    return tuple(float(np.mean(x)) for x in zip(*losses))


def numpy_weights(net):
    """Layers of a Sequential MLP as [(W, b), ...] numpy arrays, for the workers and the policy file."""
    return [(m.weight.detach().numpy().copy(), m.bias.detach().numpy().copy()) for m in net if isinstance(m, nn.Linear)]


def save_policy(path, model, norm, task, robot, config):
    """The actor's layers W0, b0, ..., its log std and the normaliser, in the format of stage 1's files."""
    arrays = {f"{n}{i}": a for i, layer in enumerate(numpy_weights(model.actor)) for n, a in zip("Wb", layer)}
    arrays |= {"log_std": model.log_std.detach().numpy().copy(), "obs_mean": norm.mean, "obs_std": norm.std}
    go1_env.save_policy(path, arrays, 2, task, robot, config)


def train(cfg):
    common.check_settings(
        cfg, ("rollout_steps", "minibatch", "epochs", "bc_rounds", "select_episodes", "lr", "clip", "finetune_steps"),
        ("bc_steps", "bc_epochs", "bc_noise", "select_every", "patience", "workers"), rules=(
            (not cfg.init, "--init STAGE1_POLICY is required: stage 2 starts from a stage-1 policy file"),
            (cfg.bc_select and not (cfg.select_every and cfg.bc_steps), "bc_select needs bc_steps and select_every "
             "(the fine-tuned networks must be scored too)"),
            (cfg.h_until_landing and cfg.task not in ("jump_in_place", "jump_forward"), "h_until_landing is for the "
             f"single jumps (jump_in_place, jump_forward), not {cfg.task}")))
    go1_env.robot_springs(cfg.robot, vars(cfg))  # the spring flags, checked before the stage-1 file is read
    stage1_params, stage1_meta = go1_env.load_policy(cfg.init, cfg.task, cfg.robot, stage=1)
    springs = go1_env.trained_springs(cfg.init, stage1_meta, vars(cfg))
    cfg = go1_env.with_springs(cfg, springs)
    run_dir, config, resuming = common.start_run(cfg, 2, "checkpoint.pt", spring_params=go1_env.robot_config(springs),
                                                 rewards=rewards.STAGE2[cfg.task], init_sha256=stage1_meta["sha256"])
    torch.manual_seed(cfg.seed)
    model = ActorCritic(log_std_init=cfg.log_std_init, critic_extra=critic_extra(vars(cfg)))
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr, eps=1e-5)
    norm = RunningNorm(OBS_DIM_FLIGHT)
    # checkpointed; env_steps: fine-tuning's (its budget), sim_steps: every simulated step, cloning and scoring too
    st = dict(update=0, env_steps=0, sim_steps=0, wall_time=0.0, best_score=-math.inf, best_update=0, scores=[])
    bc = dict(round=0)  # the cloning's state, checkpointed until the cloning is done
    path = functools.partial(os.path.join, run_dir)
    if resuming:
        ck = torch.load(path("checkpoint.pt"), map_location="cpu", weights_only=True)
        model.load_state_dict(ck.pop("model"))
        opt.load_state_dict(ck.pop("optimizer"))
        norm.n, norm.mean, norm.m2 = int(ck.pop("norm_n")), ck.pop("norm_mean").numpy(), ck.pop("norm_m2").numpy()
        bc = ck.pop("cloning", None) or dict(round=cfg.bc_rounds)  # none: the cloning was done
        st.update(ck)
        where = (f"cloning round {bc['round'] + 1}" if bc["round"] < cfg.bc_rounds and cfg.bc_steps else
                 f"update {st['update']}, {st['env_steps']} env steps")
        print(f"resuming {run_dir} at {where}", flush=True)
    rows = common.read_progress(path("progress.csv"), "update", st["update"])
    t_start = time.time() - st["wall_time"]

    def save_checkpoint(cloning=None):  # cloning: the cloning's state, while it runs
        st["wall_time"] = time.time() - t_start
        buf = io.BytesIO()  # serialised in memory first: a full disk fails in write_file, which names the file
        torch.save({"model": model.state_dict(), "optimizer": opt.state_dict(), "norm_n": norm.n,
                    "norm_mean": torch.tensor(norm.mean), "norm_m2": torch.tensor(norm.m2)} | st
                   | ({"cloning": cloning} if cloning else {}), buf)
        common.write_file(path("checkpoint.pt"), lambda f: f.write(buf.getvalue()))

    def keep(score):  # policy.npz: the best-scored network so far (the latest before any scoring)
        if score is not None:
            st["best_score"], st["best_update"] = score, st["update"]
        scored = {} if score is None else {"selected_update": st["update"], "selected_score": score}
        save_policy(path("policy.npz"), model, norm, cfg.task, cfg.robot, config | scored)

    worker = functools.partial(RolloutWorker, config, stage1_params, go1_env.stage1_switches(stage1_meta["config"]))
    with common.WorkerPool(cfg.workers, worker, RolloutWorker.episode) as pool:
        if cfg.bc_steps > 0 and bc["round"] < cfg.bc_rounds:
            clone_score = behaviour_cloning(cfg, model, norm, pool, bc, functools.partial(save_checkpoint, bc))
            st["sim_steps"] = bc["sim_steps"]
            if clone_score is not None:  # the first candidate: update 0
                st["scores"] = [clone_score]
                keep(clone_score)
            save_checkpoint()  # a kill from here on resumes after the cloning
        print(f"columns: err = action error against stage 1; R, height (standing {go1_env.STANDING_Z[cfg.robot]:.2f} "
              "m), d (travel), ok (success): the rollout's means; select = the mean action's score", flush=True)
        t_eta, n_eta = time.time(), st["env_steps"]  # the ETA of the PPO updates, not of the cloning
        while st["env_steps"] < cfg.finetune_steps and not early_stop(st["scores"], cfg.patience):
            seeds = (common.train_seed(cfg.seed, "ppo_rollout", 1, st["update"], j) for j in itertools.count())
            parts = collect(pool, model, norm, "finetune", seeds, cfg.rollout_steps)
            st["update"] += 1
            pg_loss, v_loss = learn(cfg, model, opt, parts, st["update"])
            obs_raw = np.concatenate([p["obs_raw"] for p in parts])
            if not cfg.bc_steps:  # after a cloning the normaliser stays the clone's (see RECIPES)
                norm.update(obs_raw)
            st["env_steps"] += len(obs_raw)
            st["sim_steps"] += len(obs_raw)
            means = episode_means(parts)  # the return (mean_return below), the metrics and the reward terms
            row = {"update": st["update"], "env_steps": st["env_steps"], "wall_time": round(time.time() - t_start, 2),
                   "mean_return": means.pop("return"), "episodes": len(parts), "pg_loss": pg_loss, "v_loss": v_loss,
                   "imitation_error": float(np.concatenate([p["imit_err"] for p in parts]).mean()),
                   "policy_std": float(model.log_std.detach().exp().mean()), **means}
            if cfg.select_every and (st["update"] % cfg.select_every == 0 or st["env_steps"] >= cfg.finetune_steps):
                row["select_return"], steps = select_score(pool, model, norm, cfg)
                st["scores"].append(row["select_return"])
                st["sim_steps"] += steps
            row["sim_steps"] = st["sim_steps"]
            if st["best_score"] == -math.inf or row.get("select_return", -math.inf) > st["best_score"]:
                keep(row.get("select_return"))  # before the first scoring: the latest network
            rows.append(row)
            common.write_progress(path("progress.csv"), PROGRESS_FIELDS, rows)
            save_checkpoint()
            eta = (time.time() - t_eta) / max(st["env_steps"] - n_eta, 1) * max(cfg.finetune_steps - st["env_steps"], 0)
            sel = (f" | select {row['select_return']:.3f} (best {st['best_score']:.3f} @ {st['best_update']})"
                   if "select_return" in row else "")
            print(f"upd {st['update']:4d} | steps {st['env_steps']:8d} | err {row['imitation_error']:.3f} | R "
                  f"{row['mean_return']:.3f} height {row['max_height']:.3f} m d {row['distance']:+.3f} m ok "
                  f"{row['success']:.0%} | std {row['policy_std']:.2f}{sel} | {st['wall_time'] / 60:5.1f} min, ETA "
                  f"{eta / 60:5.1f} min", flush=True)
        if early_stop(st["scores"], cfg.patience):
            print(f"early stop: no better score in the last {cfg.patience} scorings (best {st['best_score']:.3f} at "
                  f"update {st['best_update']})", flush=True)
    print(f"done: {run_dir}/policy.npz", flush=True)
    return run_dir


def main(argv=None):
    common.main("ppo.py", train, argv, __doc__.splitlines()[0], DEFAULTS, RECIPES, FLAGS, HELP)


if __name__ == "__main__":
    main()
