"""Stage 1: Augmented Random Search (ARS V2-t, Mania et al. 2018) finds a linear policy that
makes the Go1 jump, from the sparse end-of-episode reward alone (paper Sec. II-B-1, II-C).

The algorithm, one iteration j:

    sample N directions delta_k ~ N(0, I), the shape of the policy parameters theta
    for each k, run one episode with theta + nu delta_k and one with theta - nu delta_k
        (every action goes through the stage-1 controller: 3 Hz filter + behaviour selector,
         observations through the normaliser (mu, sigma) frozen for this iteration)
    rank the directions by max(r_k+, r_k-), keep the top b
    sigma_R = std of the 2b returns kept
    theta <- theta + alpha / (b sigma_R) sum_top (r_k+ - r_k-) delta_k
    update (mu, sigma) with every state visited in the iteration

The ARS paper's symbols -> names here: N n_directions, b n_top, alpha step_size, nu delta_std,
theta (W, b) or (W1, b1, W2, b2) for --policy mlp, mu / sigma obs_mean / obs_std.

    python ars.py --task jump_in_place --robot springs --seed 1
    python ars.py --task jump_in_place --robot springs --seed 1 --resume    # continue a run

A run folder runs/<task>_<robot>_stage1_<policy>_seed<seed>/ holds config.json, progress.csv,
checkpoint.npz (for --resume) and policy.npz (W, b, normaliser, config: what evaluate.py and
ppo.py load): the best of the iterates scored every select_every iterations on select_episodes
fixed-seed episodes. Each episode is seeded from a hash of (seed, iteration, job), so a run is
deterministic for a given seed whatever the number of workers, and --resume continues it exactly
(a folder killed before its first checkpoint starts again from the beginning). On two cores a jump task takes
about 15-25 minutes for 2-3 M environment steps.
"""
import functools
import math
import os
import sys
import time
from dataclasses import asdict, dataclass, replace

import numpy as np

import common
import go1_env
import rewards
from go1_env import OBS_DIM, ACT_DIM, Go1Env, Stage1Controller, check_task


# --- the recipe: one entry per task, the same for both robots and every seed --------------------
# A setting left at None on the command line comes from the task's entry (as rl-zoo keeps one
# hyperparameter entry per environment). Not in the paper: a quick search (16 directions, top 8:
# more sample-efficient here than the authors' 40 / 30), the best scored iterate kept, and
# `restarts` short searches of restart_frac of the budget each, the best-scored one continued to
# the budget: one search's outcome depends much on its seed (jump forward with springs: 0.19 m to
# 0.86 m over seeds), and its score after 0.3 M steps already ranks the seeds as after 1.2 M.
SEARCH = dict(n_directions=16, n_top=8, step_size=0.03, delta_std=0.025, select_every=10, select_episodes=16,
              restarts=6, restart_frac=0.1)
RECIPES = {
    "jump_in_place": SEARCH | dict(max_env_steps=3_000_000),  # 3 restarts of 15 %: springs seeds 1-3 0.69 / 0.86 / 0.95 m
    "jump_forward": SEARCH | dict(max_env_steps=1_800_000),
    "pronk": SEARCH | dict(max_env_steps=2_400_000),
    "backflip": SEARCH | dict(max_env_steps=1_800_000),
}


@dataclass
class Config:
    """ARS stage-1 settings; every field is a command-line flag (None: the task's recipe)."""

    task: str = "jump_in_place"  # jump_in_place | jump_forward | pronk | backflip
    robot: str = "springs"  # springs | rigid
    policy: str = "linear"  # linear (the paper) | mlp (one hidden layer of 64 tanh units, Fig. 4)
    seed: int = 1  # seeds directions, initial weights and every episode's observation noise
    n_directions: int = None  # N: random directions per iteration
    n_top: int = None  # b: best directions used in the update
    step_size: float = None  # alpha
    delta_std: float = None  # nu: exploration noise std
    max_env_steps: int = None  # training budget in environment (policy) steps, restarts included
    restarts: int = None  # short searches from their own seeds; the best-scored one is continued
    restart_frac: float = None  # each restart's share of the budget
    workers: int = 0  # rollout processes; 0 = number of cores
    eval_episodes: int = 2  # episodes of the unperturbed policy per iteration (logged only)
    select_every: int = None  # every this many iterations, score the policy on select_episodes ...
    select_episodes: int = None  # ... fixed-seed episodes; policy.npz keeps the best scored so far
    obs_noise: bool = True  # white observation noise (Sec. III-A), training and evaluation
    randomize: bool = False  # domain randomisation (Table II) in every episode, training and scoring
    rand_level: float = 1.0  # scales the randomisation ranges, 0 = nominal robot
    reward: str = ""  # changes to rewards.py's STAGE1 constants for this run, e.g. "h_max=0.6,d_max=2.0"
    k_hip: float = None  # [N m/rad] spring stiffness (springs robot; None = springs.py's)
    k_thigh: float = None  # [N m/rad]
    k_calf: float = None  # [N m/rad]
    spring_damping: float = None  # [N m s/rad] c of every active spring
    out: str = "runs"  # parent folder of the run folder
    run_dir: str = ""  # run folder; empty = <out>/<task>_<robot>_stage1_<policy>_seed<seed>
    resume: bool = False  # continue the run folder's run (its settings must be the same)
    overwrite: bool = False  # write into an existing run folder, replacing its files


ROBOTS = ("springs", "rigid")
MLP_HIDDEN = 64


def with_recipe(cfg):
    """The config with every None setting taken from its task's recipe."""
    check_task(cfg.task)
    return replace(cfg, **{k: v for k, v in RECIPES[cfg.task].items() if getattr(cfg, k) is None})


def validate(cfg):
    """One clear sentence for each bad setting."""
    check_task(cfg.task)
    if cfg.robot not in ROBOTS:
        raise ValueError(f"unknown robot {cfg.robot!r}; choose one of {', '.join(ROBOTS)}")
    if cfg.policy not in go1_env.POLICY_KINDS:
        raise ValueError(f"unknown policy {cfg.policy!r}; choose one of {', '.join(go1_env.POLICY_KINDS)}")
    for name in ("n_directions", "n_top", "max_env_steps"):
        if getattr(cfg, name) <= 0:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {getattr(cfg, name)}")
    for name in ("step_size", "delta_std"):
        if not getattr(cfg, name) > 0:
            raise ValueError(f"--{name.replace('_', '-')} must be positive, got {getattr(cfg, name)}")
    if cfg.workers < 0:
        raise ValueError(f"--workers must be positive (or 0 for the number of cores), got {cfg.workers}")
    if cfg.eval_episodes < 0:
        raise ValueError(f"--eval-episodes must be zero or positive, got {cfg.eval_episodes}")
    if cfg.restarts < 1 or not 0.0 < cfg.restart_frac * cfg.restarts <= 1.0:
        raise ValueError("--restarts must be at least 1 and --restart-frac such that the restarts fit the budget")
    if cfg.select_every <= 0 or cfg.select_episodes <= 0:
        raise ValueError("--select-every and --select-episodes must be positive")
    if cfg.n_top > cfg.n_directions:
        raise ValueError(f"--n-top ({cfg.n_top}) cannot exceed --n-directions ({cfg.n_directions})")
    if not 0.0 <= cfg.rand_level <= 1.0:
        raise ValueError(f"--rand-level must be in [0, 1], got {cfg.rand_level}")
    rewards.constants(cfg.task, 1, cfg.reward)  # an unknown name or a bad value: one line that says so
    go1_env.check_spring_flags(cfg.robot, asdict(cfg))
    go1_env.spring_params(asdict(cfg))
    if cfg.resume and cfg.overwrite:
        raise ValueError("choose either --resume or --overwrite, not both")


# --- policy parameters as one flat vector theta ------------------------------------------------
def param_shapes(kind):
    if kind == "linear":
        return {"W": (ACT_DIM, OBS_DIM), "b": (ACT_DIM,)}
    return {"W1": (MLP_HIDDEN, OBS_DIM), "b1": (MLP_HIDDEN,), "W2": (ACT_DIM, MLP_HIDDEN), "b2": (ACT_DIM,)}


def initial_theta(kind, rng):
    """Linear: zeros, as in ARS. MLP: random first layer (zeros would be a saddle), zero output."""
    if kind == "linear":
        return np.zeros(sum(math.prod(s) for s in param_shapes(kind).values()))
    parts = {k: np.zeros(s) for k, s in param_shapes(kind).items()}
    parts["W1"] = rng.normal(0.0, 1.0 / math.sqrt(OBS_DIM), size=parts["W1"].shape)
    return np.concatenate([v.ravel() for v in parts.values()])


def unflatten(theta, kind):
    out, i = {}, 0
    for name, shape in param_shapes(kind).items():
        n = math.prod(shape)
        out[name] = theta[i:i + n].reshape(shape)
        i += n
    assert i == theta.size, (i, theta.size)
    return out


def policy_params(theta, kind, obs_mean, obs_std):
    params = unflatten(theta, kind)
    params.update(kind=kind, obs_mean=obs_mean, obs_std=obs_std)
    return params


# --- observation normaliser (running mean / variance, merged from workers) -----------------------
class Normalizer:
    """Running mean and variance of observations from (count, sum, sum of squares) batches."""

    def __init__(self, dim):
        self.n, self.mean, self.m2 = 0, np.zeros(dim), np.zeros(dim)

    def update(self, count, total, total_sq):
        """Merge a batch given by its count, sum and sum of squares (Chan et al.)."""
        if count == 0:
            return
        b_mean = total / count
        b_m2 = total_sq - count * b_mean ** 2
        n = self.n + count
        delta = b_mean - self.mean
        self.mean = self.mean + delta * count / n
        self.m2 = self.m2 + np.maximum(b_m2, 0.0) + delta ** 2 * self.n * count / n
        self.n = n

    @property
    def std(self):
        if self.n < 2:
            return np.ones_like(self.mean)
        std = np.sqrt(self.m2 / self.n)
        return np.where(std < 1e-8, 1.0, std)


def select_seeds(seed, n):
    """The fixed episodes every scored iterate is judged on: the same for every candidate."""
    return [common.train_seed(seed, "ars_select", e) for e in range(n)]


# --- the ARS update, Alg. 1 line 7 (V2-t) -------------------------------------------------------
def ars_update(theta, deltas, r_plus, r_minus, n_top, step_size):
    """theta + alpha / (b sigma_R) sum_{k in top b} (r_k+ - r_k-) delta_k.

    deltas (N, P); r_plus, r_minus (N,). Directions ranked by max(r+, r-); sigma_R is the std of
    the 2b returns used. Returns (new theta, indices of the top directions)."""
    assert deltas.shape[0] == r_plus.shape[0] == r_minus.shape[0]
    score = np.maximum(r_plus, r_minus)
    top = np.argsort(-score, kind="stable")[:n_top]
    used = np.concatenate([r_plus[top], r_minus[top]])
    sigma_r = used.std()
    if sigma_r < 1e-8:
        sigma_r = 1.0  # all returns equal: the step is zero anyway, avoid 0/0
    step = (r_plus[top] - r_minus[top]) @ deltas[top]
    return theta + step_size / (n_top * sigma_r) * step, top


# --- rollouts in worker processes ------------------------------------------------------------------
def rollout(env, job):
    """One episode of (params, seed); returns its return, steps, observation statistics and metrics."""
    params, seed = job
    controller = Stage1Controller(params, env.home_action, env.task_name)
    obs, info = env.reset(seed=seed)
    controller.reset()
    total, steps = 0.0, 0
    s_sum, s_sq = np.zeros(OBS_DIM), np.zeros(OBS_DIM)
    while True:
        s_sum += obs[:OBS_DIM]
        s_sq += obs[:OBS_DIM] ** 2
        action, landing = controller.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action, landing=landing)
        total += reward
        steps += 1
        if terminated or truncated:
            return {"return": total, "steps": steps, "obs_sum": s_sum, "obs_sq": s_sq,
                    "metrics": info["metrics"]}


def make_env(cfg, index):
    """The training world; every episode is reset with its own seed, so `index` seeds nothing."""
    return Go1Env(cfg.task, springs=cfg.robot == "springs", obs_noise=cfg.obs_noise, randomize=cfg.randomize,
                  rand_level=cfg.rand_level, reward=cfg.reward, spring_params=go1_env.spring_params(asdict(cfg)))


# --- files --------------------------------------------------------------------------------------------
PROGRESS_FIELDS = ["search", "iteration", "env_steps", "wall_time", "mean_return", "max_return", "eval_return",
                   "max_height", "distance", "success", "select_return", "select_success"]


def load_checkpoint(path, theta_size):
    try:
        with np.load(path, allow_pickle=False) as f:
            ck = {k: f[k] for k in f.files}
    except Exception as e:
        raise ValueError(f"checkpoint {path} cannot be read ({type(e).__name__}); start again with --overwrite") from None
    if ck["c0_theta"].shape != (theta_size,):
        raise ValueError(f"checkpoint {path} holds {ck['c0_theta'].size} parameters, this config needs {theta_size}")
    return ck


# --- main ----------------------------------------------------------------------------------------------
def parse_args(argv=None):
    return common.parse_config(Config, argv, "Stage 1: ARS for the Go1 jumps (see the module docstring).")


class Search:
    """One ARS search: its weights, normaliser, iteration count, own env steps and best score."""

    def __init__(self, theta):
        self.theta, self.norm = theta, Normalizer(OBS_DIM)
        self.iteration, self.steps, self.best_score = 0, 0, -np.inf

    def state(self, c):
        return {f"c{c}_theta": self.theta, f"c{c}_norm_n": np.array(self.norm.n), f"c{c}_norm_mean": self.norm.mean,
                f"c{c}_norm_m2": self.norm.m2, f"c{c}_iteration": np.array(self.iteration),
                f"c{c}_steps": np.array(self.steps), f"c{c}_best_score": np.array(self.best_score)}

    def load(self, ck, c):
        self.theta, self.norm.mean, self.norm.m2 = ck[f"c{c}_theta"], ck[f"c{c}_norm_mean"], ck[f"c{c}_norm_m2"]
        self.norm.n, self.iteration = int(ck[f"c{c}_norm_n"]), int(ck[f"c{c}_iteration"])
        self.steps, self.best_score = int(ck[f"c{c}_steps"]), float(ck[f"c{c}_best_score"])


def train(cfg):
    cfg = with_recipe(cfg)
    validate(cfg)
    cfg = go1_env.with_springs(cfg)
    run_dir = cfg.run_dir or os.path.join(cfg.out, f"{cfg.task}_{cfg.robot}_stage1_{cfg.policy}_seed{cfg.seed}")
    n_workers = cfg.workers or os.cpu_count() or 1
    config = common.run_config(cfg, run_dir=run_dir, stage=1,
                               spring_params=go1_env.robot_config(cfg.robot, go1_env.spring_params(asdict(cfg))))
    resuming = common.prepare_run_dir(run_dir, config, "checkpoint.npz", cfg.resume, cfg.overwrite)
    # K short searches from their own seeds, then the best-scored one continued (the recipe's
    # restarts: ARS's outcome depends much on its seed, and the early score already ranks them)
    searches = [Search(initial_theta(cfg.policy, np.random.default_rng([cfg.seed, c]))) for c in range(cfg.restarts)]
    restart_budget = int(cfg.restart_frac * cfg.max_env_steps) if cfg.restarts > 1 else cfg.max_env_steps
    env_steps, wall_offset, best_score, best_at = 0, 0.0, -np.inf, (0, 0)
    ckpt_path, progress_path = os.path.join(run_dir, "checkpoint.npz"), os.path.join(run_dir, "progress.csv")
    if resuming:
        ck = load_checkpoint(ckpt_path, searches[0].theta.size)
        for c, search in enumerate(searches):
            search.load(ck, c)
        env_steps, wall_offset, best_score = int(ck["env_steps"]), float(ck["wall_time"]), float(ck["best_score"])
        best_at = tuple(int(v) for v in ck["best_at"])
        print(f"resuming {run_dir} at {env_steps} env steps", flush=True)
    common.trim_progress(progress_path, PROGRESS_FIELDS, "env_steps", env_steps)
    print(f"columns: R = sparse return of the perturbed policies (mean, max); eval = the policy itself on "
          f"{cfg.eval_episodes} noisy episodes: height = highest trunk height (standing: "
          f"{go1_env.STANDING_Z[cfg.robot]:.2f} m), d = forward travel, ok = success; select = the score on "
          f"{cfg.select_episodes} fixed episodes, the best kept", flush=True)

    def current():  # the search to step next: the first unfinished restart, then the best one
        for c, search in enumerate(searches):
            if search.steps < restart_budget:
                return c
        return max(range(len(searches)), key=lambda c: (searches[c].best_score, -c))

    pool = common.WorkerPool(n_workers, functools.partial(make_env, cfg), rollout)
    t_start = time.time() - wall_offset
    try:
        while env_steps < cfg.max_env_steps:
            c = current()
            search = searches[c]
            theta, norm, iteration = search.theta, search.norm, search.iteration
            # directions for this iteration come from (seed, search, iteration): resume needs no RNG state
            it_rng = np.random.default_rng([cfg.seed, c, iteration])
            deltas = it_rng.standard_normal((cfg.n_directions, theta.size))  # (N, P)
            mean, std = norm.mean.copy(), norm.std.copy()  # frozen for this iteration
            jobs = []
            for k in range(cfg.n_directions):
                for sign in (+1.0, -1.0):
                    jobs.append((policy_params(theta + sign * cfg.delta_std * deltas[k], cfg.policy, mean, std),
                                 common.train_seed(cfg.seed, "ars_train", c, iteration, len(jobs))))
            for e in range(cfg.eval_episodes):
                jobs.append((policy_params(theta, cfg.policy, mean, std),
                             common.train_seed(cfg.seed, "ars_eval", c, iteration, e)))
            results = pool.run(jobs)
            train_res, eval_res = results[:2 * cfg.n_directions], results[2 * cfg.n_directions:]
            r_plus = np.array([r["return"] for r in train_res[0::2]])
            r_minus = np.array([r["return"] for r in train_res[1::2]])
            returns = np.concatenate([r_plus, r_minus])
            if not np.all(np.isfinite(returns)):
                raise RuntimeError(f"non-finite returns at iteration {iteration + 1}; the last good checkpoint is kept")
            with np.errstate(over="ignore", invalid="ignore"):
                theta, _ = ars_update(theta, deltas, r_plus, r_minus, cfg.n_top, cfg.step_size)
            if not np.all(np.isfinite(theta)):
                raise RuntimeError(f"the update made the weights non-finite at iteration {iteration + 1}; "
                                   "the last good checkpoint is kept")
            for r in train_res:  # merged in job order: deterministic whatever the worker count
                norm.update(r["steps"], r["obs_sum"], r["obs_sq"])
            steps = sum(r["steps"] for r in train_res)
            env_steps += steps
            search.theta, search.steps, search.iteration = theta, search.steps + steps, iteration + 1
            iteration += 1
            wall = time.time() - t_start

            row = {"search": c, "iteration": iteration, "env_steps": env_steps, "wall_time": round(wall, 2),
                   "mean_return": float(returns.mean()), "max_return": float(returns.max())}
            if eval_res:
                row.update(eval_return=float(np.mean([r["return"] for r in eval_res])),
                           max_height=float(np.mean([r["metrics"]["max_height"] for r in eval_res])),
                           distance=float(np.mean([r["metrics"]["distance"] for r in eval_res])),
                           success=float(np.mean([r["metrics"]["success"] for r in eval_res])))
            # not in the paper: keep the best of the scored iterates, not the last one. ARS scores each
            # direction on one noisy episode, and the last iterate can sit on the edge of a failure
            # (a knee touching the ground in 40 % of noise seeds, measured); the same fixed seeds
            # for every candidate make the scores comparable.
            last = env_steps >= cfg.max_env_steps or search.steps >= restart_budget > search.steps - steps
            if iteration % cfg.select_every == 0 or last:
                params = policy_params(theta, cfg.policy, norm.mean, norm.std)
                sel = pool.run([(params, s) for s in select_seeds(cfg.seed, cfg.select_episodes)])
                row["select_return"] = float(np.mean([r["return"] for r in sel]))
                row["select_success"] = float(np.mean([r["metrics"]["success"] for r in sel]))
                search.best_score = max(search.best_score, row["select_return"])
                if row["select_return"] > best_score:
                    best_score, best_at = row["select_return"], (c, iteration)
                    go1_env.save_stage1(os.path.join(run_dir, "policy.npz"), params, cfg.task, cfg.robot,
                                        config | {"selected_search": c, "selected_iteration": iteration,
                                                  "selected_score": best_score})
            common.append_row(progress_path, PROGRESS_FIELDS, row)
            arrays = {k: v for i, s_ in enumerate(searches) for k, v in s_.state(i).items()}
            common.write_file(ckpt_path, lambda f: np.savez(f, env_steps=np.array(env_steps), wall_time=np.array(wall),
                                                            best_score=np.array(best_score), best_at=np.array(best_at),
                                                            **arrays))
            eta = wall / max(env_steps, 1) * max(cfg.max_env_steps - env_steps, 0)
            ev = (f" | eval {row['eval_return']:.3f} height {row['max_height']:.3f} m d {row['distance']:+.3f} m "
                  f"ok {row['success']:.0%}") if eval_res else ""
            sel = f" | select {row['select_return']:.3f} (best {best_score:.3f} @ {best_at[0]}:{best_at[1]})" \
                if "select_return" in row else ""
            print(f"search {c} it {iteration:4d} | steps {env_steps:9d} | R mean {row['mean_return']:.3f} "
                  f"max {row['max_return']:.3f}{ev}{sel} | {wall / 60:5.1f} min, ETA {eta / 60:5.1f} min", flush=True)
    finally:
        pool.close()
    print(f"done: {run_dir}/policy.npz (search {best_at[0]}, iteration {best_at[1]}, score {best_score:.3f})",
          flush=True)
    return run_dir


def main(argv=None):
    common.stop_on_term()
    try:
        cfg = parse_args(argv)
        train(cfg)
    except (ValueError, RuntimeError, go1_env.PolicyFileError) as e:
        print(f"ars.py: error: {str(e).splitlines()[0]}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print("ars.py: interrupted; continue with --resume", file=sys.stderr)
        sys.exit(130)


if __name__ == "__main__":
    main()
