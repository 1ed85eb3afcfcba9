"""Stage 1: Augmented Random Search finds a linear policy for a Go1 jump (paper Sec. II-B-1, Eq. (1)).
It learns from the sparse end-of-episode reward alone, through the stage-1 controller of Sec. II-C. ARS V2-t
(Mania et al. 2018): the states normalised, the update from the top b directions only.

The algorithm, one iteration:

    sample N directions delta_k ~ N(0, I), the shape of the policy parameters theta = (W, b)
    for each k, run one episode with theta + nu delta_k and one with theta - nu delta_k
        (actions a = W s_n + b, Eq. (1), through the stage-1 controller: 3 Hz filter + behaviour
         selector; observations s_n normalised by (mu, sigma), frozen for the iteration)
    rank the directions by max(r_k+, r_k-), keep the top b
    sigma_R = std of the 2b returns kept
    theta <- theta + alpha / (b sigma_R) sum_top (r_k+ - r_k-) delta_k
    update (mu, sigma) with every state of the 2N perturbed episodes

The ARS paper's symbols -> names here: N n_directions, b n_top (not Eq. (1)'s bias b), alpha step_size,
nu delta_std.

    python ars.py --task jump_in_place --robot springs --seed 1
    python ars.py --task jump_in_place --robot springs --seed 1 --resume    # continue a killed run

Run folder (default runs/<task>_<robot>_stage1_seed<seed>): config.json, progress.csv, checkpoint.npz
(--resume continues the run exactly) and policy.npz (W, b, normaliser and config: what evaluate.py and ppo.py
load), the best of the iterates scored every select_every iterations. Every episode is seeded from
(seed, search, iteration, job): a run is the same for any number of workers.
"""
import functools
import os
import time

import numpy as np

import common
import go1_env
import rewards
from go1_env import ACT_DIM, OBS_DIM, Go1Env, Stage1Controller


# --- the recipe: one entry per task, the same for both robots and every seed --------------------
# Not in the paper: a quick search (16 directions, top 8, where the authors used 40 / 30), the best-scored iterate
# kept (select_every, select_episodes), and `restarts` short searches of restart_frac of the budget each, the
# best-scored one continued to the budget max_env_steps [env steps, the scoring's included]: one search depends much
# on its seed, and its early score already ranks the seeds (NOTES: "Recipes", the stage-1 restarts).
SEARCH = dict(n_directions=16, n_top=8, step_size=0.03, delta_std=0.025, select_every=10, select_episodes=16,
              restarts=6, restart_frac=0.1, low_pass=True, selector=True, hidden=0)  # low_pass, selector: Sec. II-C's
# filter and behaviour selector; hidden 0: Eq. (1)'s linear policy (n > 0: a tanh layer of n units, Sec. IV-B)
RECIPES = {
    # one budget for both jumps, jump in place's (NOTES: "Recipes", jump forward's stage 1 on 3 M steps)
    "jump_in_place": SEARCH | dict(max_env_steps=3_000_000),
    "jump_forward": SEARCH | dict(max_env_steps=3_000_000),
    "pronk": SEARCH | dict(max_env_steps=2_400_000),
    "backflip": SEARCH | dict(max_env_steps=1_800_000),
}
DEFAULTS = common.RUN
FLAGS = tuple(common.RUN)  # the run's settings are flags; the recipe's are set with --set
config = functools.partial(common.settings, DEFAULTS, RECIPES, FLAGS)  # e.g. config(task="pronk", seed=2)


def shapes(hidden):
    """The stage-1 policy's arrays: W, b of Eq. (1), or W0, b0, W1, b1 with a hidden layer."""
    return ({"W": (ACT_DIM, OBS_DIM), "b": (ACT_DIM,)} if not hidden else
            {"W0": (hidden, OBS_DIM), "b0": (hidden,), "W1": (ACT_DIM, hidden), "b1": (ACT_DIM,)})


def policy_params(theta, obs_mean, obs_std, hidden=0):
    """theta, the policy's arrays as one flat vector -> the parameters of a stage-1 policy."""
    sizes = np.cumsum([0] + [int(np.prod(s)) for s in shapes(hidden).values()])
    return {k: theta[i:j].reshape(s) for (k, s), i, j in zip(shapes(hidden).items(), sizes, sizes[1:])} | {
        "obs_mean": obs_mean, "obs_std": obs_std}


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
        std = np.sqrt(self.m2 / max(self.n, 1))
        return np.ones_like(self.mean) if self.n < 2 else np.where(std < 1e-8, 1.0, std)


def ars_update(theta, deltas, r_plus, r_minus, n_top, step_size):
    """theta + alpha / (b sigma_R) sum_{k in top b} (r_k+ - r_k-) delta_k (the ARS update step).

    deltas (N, P); r_plus, r_minus (N,). Directions ranked by max(r+, r-); sigma_R is the std of
    the 2b returns used. Returns (new theta, indices of the top directions)."""
    score = np.maximum(r_plus, r_minus)
    top = np.argsort(-score, kind="stable")[:n_top]
    sigma_r = np.concatenate([r_plus[top], r_minus[top]]).std()
    if sigma_r < 1e-8:
        sigma_r = 1.0  # all returns equal: the step is zero anyway, avoid 0/0
    step = (r_plus[top] - r_minus[top]) @ deltas[top]
    return theta + step_size / (n_top * sigma_r) * step, top


# --- rollouts in the worker processes --------------------------------------------------------------
def rollout(env, job, switches=None):
    """One episode of (params, seed); its return, steps, observation statistics and metrics."""
    params, seed = job
    controller = Stage1Controller(params, env.home_action, env.task_name, **(switches or {}))
    obs, info = env.reset(seed=seed)
    controller.reset()
    total, steps, s_sum, s_sq = 0.0, 0, np.zeros(OBS_DIM), np.zeros(OBS_DIM)
    while True:
        s_sum += obs[:OBS_DIM]
        s_sq += obs[:OBS_DIM] ** 2
        action, landing = controller.act(obs, info)
        obs, reward, terminated, truncated, info = env.step(action, landing=landing)
        total += reward
        steps += 1
        if terminated or truncated:
            return {"return": total, "steps": steps, "obs_sum": s_sum, "obs_sq": s_sq, "metrics": info["metrics"]}


def make_env(cfg, reward_c=None):
    """The training world on the config's rewards; each episode is reset with its own seed."""
    return Go1Env(cfg.task, springs=cfg.robot == "springs", obs_noise=cfg.obs_noise, randomize=cfg.randomize,
                  spring_params=go1_env.robot_springs(cfg.robot, vars(cfg)), reward_c=reward_c)


def select_seeds(seed, n):
    """The fixed episodes every scored iterate is judged on: the same for every candidate."""
    return [common.train_seed(seed, "ars_select", e) for e in range(n)]


class Search:
    """One ARS search: its weights, normaliser, iteration count, own env steps and best score."""

    def __init__(self, cfg, c):  # zero as in ARS; a hidden layer's W0 at random (W0 = W1 = 0: +delta, -delta act alike)
        n, k = sum(int(np.prod(s)) for s in shapes(cfg.hidden).values()), cfg.hidden * OBS_DIM
        self.theta, self.norm = np.zeros(n), Normalizer(OBS_DIM)
        self.theta[:k] = np.random.default_rng(common.train_seed(cfg.seed, "ars_init", c)).normal(0, OBS_DIM ** -0.5, k)
        self.iteration, self.steps, self.best_score = 0, 0, -np.inf

    def state(self, c):
        return {f"c{c}_theta": self.theta, f"c{c}_norm_n": np.array(self.norm.n), f"c{c}_norm_mean": self.norm.mean,
                f"c{c}_norm_m2": self.norm.m2, f"c{c}_iteration": np.array(self.iteration),
                f"c{c}_steps": np.array(self.steps), f"c{c}_best_score": np.array(self.best_score)}

    def load(self, ck, c):
        self.theta, self.norm.mean, self.norm.m2 = ck[f"c{c}_theta"], ck[f"c{c}_norm_mean"], ck[f"c{c}_norm_m2"]
        self.norm.n, self.iteration = int(ck[f"c{c}_norm_n"]), int(ck[f"c{c}_iteration"])
        self.steps, self.best_score = int(ck[f"c{c}_steps"]), float(ck[f"c{c}_best_score"])


def iterate(cfg, pool, search, c):
    """One ARS iteration of search c (the algorithm above); -> (the 2N returns, their episodes' metrics, env steps)."""
    theta, norm = search.theta, search.norm
    # the directions come from (seed, search, iteration): a resumed run needs no RNG state
    deltas = np.random.default_rng([cfg.seed, c, search.iteration]).standard_normal((cfg.n_directions, theta.size))
    mean, std = norm.mean.copy(), norm.std.copy()  # frozen for this iteration
    jobs = [(policy_params(theta + sign * cfg.delta_std * deltas[k], mean, std, cfg.hidden),
             common.train_seed(cfg.seed, "ars_train", c, search.iteration, 2 * k + i))
            for k in range(cfg.n_directions) for i, sign in enumerate((+1.0, -1.0))]
    train_res = pool.run(jobs)
    returns = np.array([r["return"] for r in train_res])  # (2N,) r_1+, r_1-, r_2+, ...
    bad = f"at iteration {search.iteration + 1}; the last good checkpoint is kept"
    if not np.all(np.isfinite(returns)):
        raise RuntimeError(f"non-finite returns {bad}")
    with np.errstate(over="ignore", invalid="ignore"):
        theta, _ = ars_update(theta, deltas, returns[0::2], returns[1::2], cfg.n_top, cfg.step_size)
    if not np.all(np.isfinite(theta)):
        raise RuntimeError(f"the update made the weights non-finite {bad}")
    for r in train_res:  # merged in job order: the same whatever the worker count
        norm.update(r["steps"], r["obs_sum"], r["obs_sq"])
    search.theta, search.iteration = theta, search.iteration + 1
    steps = sum(r["steps"] for r in train_res)
    search.steps += steps
    return returns, [r["metrics"] for r in train_res], steps


PROGRESS_FIELDS = ["search", "iteration", "env_steps", "wall_time", "mean_return", "max_return", "max_height",
                   "distance", "success", "select_return", "select_success"]


def train(cfg):
    common.check_settings(
        cfg, ("n_directions", "n_top", "max_env_steps", "step_size", "delta_std", "restarts", "select_every",
              "select_episodes"), ("workers",), rules=(
            (not 0.0 < cfg.restart_frac * cfg.restarts <= 1.0, "the restarts must fit the budget: restarts x "
             f"restart_frac = {cfg.restarts} x {cfg.restart_frac} = {cfg.restarts * cfg.restart_frac:g}, at most 1"),
            (cfg.n_top > cfg.n_directions, f"n_top ({cfg.n_top}) cannot exceed n_directions ({cfg.n_directions})")))
    springs = go1_env.robot_springs(cfg.robot, vars(cfg))
    cfg = go1_env.with_springs(cfg, springs)
    run_dir, config, resuming = common.start_run(cfg, 1, "checkpoint.npz", spring_params=go1_env.robot_config(springs),
                                                 rewards=rewards.STAGE1[cfg.task])
    path = functools.partial(os.path.join, run_dir)
    # the recipe's restarts: short searches from their own seeds, then the best-scored one continued
    searches = [Search(cfg, c) for c in range(cfg.restarts)]
    restart_budget = int(cfg.restart_frac * cfg.max_env_steps) if cfg.restarts > 1 else cfg.max_env_steps
    env_steps, wall_offset, best_score, best_at = 0, 0.0, -np.inf, (0, 0)
    if resuming:
        try:
            with np.load(path("checkpoint.npz"), allow_pickle=False) as f:
                ck = {k: f[k] for k in f.files}
        except Exception as e:
            raise ValueError(f"checkpoint {path('checkpoint.npz')} cannot be read ({type(e).__name__}); start again "
                             "with --overwrite") from None
        for c, search in enumerate(searches):
            search.load(ck, c)
        env_steps, wall_offset, best_score = int(ck["env_steps"]), float(ck["wall_time"]), float(ck["best_score"])
        best_at = tuple(int(v) for v in ck["best_at"])
        print(f"resuming {run_dir} at {env_steps} env steps", flush=True)
    rows = common.read_progress(path("progress.csv"), "env_steps", env_steps)
    print(f"columns: R = sparse return of the perturbed policies (mean, max), height = their highest trunk height "
          f"(standing: {go1_env.STANDING_Z[cfg.robot]:.2f} m), d = forward travel, ok = success, means; select = the "
          f"policy's score on {cfg.select_episodes} fixed episodes, the best kept; steps: every simulated step, "
          f"the scoring's too", flush=True)
    work = functools.partial(rollout, switches=go1_env.stage1_switches(vars(cfg)))
    make = functools.partial(make_env, cfg, reward_c=config["rewards"])
    t_start = time.time() - wall_offset
    with common.WorkerPool(cfg.workers, make, work) as pool:
        while env_steps < cfg.max_env_steps:
            # the search to step: the first unfinished restart, then the best-scored one
            c = next((c for c, s in enumerate(searches) if s.steps < restart_budget),
                     max(range(len(searches)), key=lambda c: (searches[c].best_score, -c)))
            search = searches[c]
            returns, metrics, steps = iterate(cfg, pool, search, c)
            env_steps += steps
            row = {"search": c, "iteration": search.iteration, "mean_return": float(returns.mean()),
                   "max_return": float(returns.max()),
                   **{k: float(np.mean([m[k] for m in metrics])) for k in ("max_height", "distance", "success")}}
            # not in the paper: keep the best of the scored iterates, not the last one. ARS scores each
            # direction on a single noisy episode, and the last iterate can sit on the edge of a failure, a knee
            # touching the ground in some noise seeds (NOTES: "Stage 1 (ARS)").
            last = env_steps >= cfg.max_env_steps or search.steps >= restart_budget > search.steps - steps
            if search.iteration % cfg.select_every == 0 or last:
                params = policy_params(search.theta, search.norm.mean, search.norm.std, cfg.hidden)
                sel = pool.run([(params, s) for s in select_seeds(cfg.seed, cfg.select_episodes)])
                scored = sum(r["steps"] for r in sel)  # counted in the budget, and in the search's share of it
                env_steps, search.steps = env_steps + scored, search.steps + scored
                row["select_return"] = float(np.mean([r["return"] for r in sel]))
                row["select_success"] = float(np.mean([r["metrics"]["success"] for r in sel]))
                search.best_score = max(search.best_score, row["select_return"])
                if row["select_return"] > best_score:
                    best_score, best_at = row["select_return"], (c, search.iteration)
                    go1_env.save_policy(path("policy.npz"), params, 1, cfg.task, cfg.robot, config | {
                        "selected_search": c, "selected_iteration": search.iteration, "selected_score": best_score})
            row |= {"env_steps": env_steps, "wall_time": round(time.time() - t_start, 2)}
            rows.append(row)
            common.write_progress(path("progress.csv"), PROGRESS_FIELDS, rows)
            arrays = {k: v for i, s in enumerate(searches) for k, v in s.state(i).items()}
            wall = row["wall_time"]
            common.write_file(path("checkpoint.npz"), lambda f: np.savez(
                f, env_steps=np.array(env_steps), wall_time=np.array(wall), best_score=np.array(best_score),
                best_at=np.array(best_at), **arrays))
            eta = wall / max(env_steps, 1) * max(cfg.max_env_steps - env_steps, 0)
            ev = f" height {row['max_height']:.3f} m d {row['distance']:+.3f} m ok {row['success']:.0%}"
            sel = (f" | select {row['select_return']:.3f} (best {best_score:.3f} @ {best_at[0]}:{best_at[1]})"
                   if "select_return" in row else "")
            print(f"search {c} it {search.iteration:4d} | steps {env_steps:9d} | R mean {row['mean_return']:.3f} "
                  f"max {row['max_return']:.3f}{ev}{sel} | {wall / 60:5.1f} min, ETA {eta / 60:5.1f} min", flush=True)
    print(f"done: {run_dir}/policy.npz (search {best_at[0]}, iteration {best_at[1]}, score {best_score:.3f})",
          flush=True)
    return run_dir


def main(argv=None):
    common.main("ars.py", train, argv, __doc__.splitlines()[0], DEFAULTS, RECIPES, FLAGS)


if __name__ == "__main__":
    main()
