"""Report: RESULTS.md and figures from a results folder written by run_all.sh.

    python report.py results     # reads results/<motion>/seed<k>/{eval_*.json, *_progress.csv, *_config.json}

RESULTS.md has the paper's Table I beside the median and [min, max] over training seeds, each seed's
figures (mean +- std over its evaluation episodes), the springs-over-rigid gain per seed, the
targets checked over seeds, the randomised robots (Fig. 7) and the training budgets. figures/ gets
learning curves (one line per seed), trunk trajectories (paper Fig. 5) and the pronk's limit cycle
(Fig. 6), all from the evaluation and progress files.
"""
import argparse
import csv
import glob
import json
import math
import os
import re
import sys

import matplotlib
import numpy as np

import common

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

# paper Table I, ARS+DRL: (mean, std)
PAPER = {
    ("jump_in_place", "springs"): {"max_height": (1.206, 0.010), "distance": (0.069, 0.015), "landing_force": (799, 189)},
    ("jump_in_place", "rigid"): {"max_height": (1.045, 0.003), "distance": (0.207, 0.024), "landing_force": (871, 228)},
    ("jump_forward", "springs"): {"max_height": (1.100, 0.014), "distance": (1.301, 0.073), "landing_force": (796, 211)},
    ("jump_forward", "rigid"): {"max_height": (0.995, 0.002), "distance": (1.057, 0.019), "landing_force": (800, 369)},
}
ORDER = ["jump_in_place_springs", "jump_in_place_rigid", "jump_forward_springs", "jump_forward_rigid",
         "pronk_springs", "backflip_springs", "backflip_rigid", "jump_in_place_springs_rand",
         "jump_forward_springs_rand"]
TARGET_SEEDS = (1, 2, 3)  # the targets hold over these training seeds


def load(path, empty=None):
    if not os.path.isfile(path):
        return empty
    with open(path) as f:
        return list(csv.DictReader(f)) if path.endswith(".csv") else json.load(f)


def collect(results_dir):
    """-> {motion: {seed: {"stage1": evaluation or None, "rand_stage1", "progress_stage1", "config_stage1", ...}}}"""
    out = {}
    for d in sorted(glob.glob(os.path.join(results_dir, "*", "seed*"))):
        m = re.fullmatch(r"seed(\d+)", os.path.basename(d))
        if not m or not os.path.isdir(d):
            continue
        entry = {}
        for stage in ("stage1", "stage2"):
            entry[stage] = load(os.path.join(d, f"eval_{stage}.json"))
            entry[f"rand_{stage}"] = load(os.path.join(d, f"eval_{stage}_rand.json"))  # on randomised robots
            entry[f"progress_{stage}"] = load(os.path.join(d, f"{stage}_progress.csv"), [])
            entry[f"config_{stage}"] = load(os.path.join(d, f"{stage}_config.json"), {})
        if any(entry.values()):
            out.setdefault(os.path.basename(os.path.dirname(d)), {})[int(m.group(1))] = entry
    return {name: dict(sorted(seeds.items())) for name, seeds in sorted(
        out.items(), key=lambda kv: ORDER.index(kv[0]) if kv[0] in ORDER else 99)}


def better_stage(seed_dir):
    """The policy file of the stage that succeeds more often (stage 2 on a tie), or ''."""
    best, rate = "", -1.0
    for name in ("stage2", "stage1"):
        ev = load(os.path.join(seed_dir, f"eval_{name}.json"))
        if ev and ev["summary"]["success"]["mean"] > rate:
            best, rate = os.path.join(seed_dir, f"{name}.npz"), ev["summary"]["success"]["mean"]
    return best


def pronk_stats(episodes):
    """Means over episodes of each episode's travel per jump and apex spread of jumps 3+ (None where
    no episode has them)."""
    travel = [e["distance"] / len(e["jump_distances"]) for e in episodes if e.get("jump_distances")]
    spread = [float(np.std(e["apex_heights"][2:])) for e in episodes if len(e.get("apex_heights") or []) >= 4]
    return {k: float(np.mean(v)) if v else None for k, v in (("travel", travel), ("apex_spread", spread))}


def per_seed(data, name, stage, key, rand=False):
    """-> {seed: mean of `key` over that seed's evaluation episodes} for the seeds evaluated."""
    out = {}
    for seed, entry in (data.get(name) or {}).items():
        rep = entry[("rand_" if rand else "") + stage]
        if rep and key in rep["summary"]:
            out[seed] = rep["summary"][key]["mean"]
        elif rep:  # a seed without the jumps to measure fails the check, it is not missing
            value = pronk_stats(rep["episodes"])[key]
            out[seed] = value if value is not None else math.inf if key == "apex_spread" else 0.0
    return out


def spread(values, shown=lambda v: f"{v:.3f}"):
    """'median [min, max]' over seeds, or '-'."""
    v = sorted(values)
    return "-" if not v else shown(float(np.median(v))) + (f" [{shown(v[0])}, {shown(v[-1])}]" if len(v) > 1 else "")


def acceptance(data):
    """The targets, checked over training seeds 1-3: rows (what, target, measured, met), met None
    where a seed's files are missing."""
    rows = []
    metres, rate = (lambda v: f"{v:.3f} m"), (lambda v: f"{v:.0%}")
    median, worst, largest = (lambda v: float(np.median(v))), min, max

    def check(what, target, values, ok, shown, combine):
        """values {seed: v}: the row checks combine(values) with ok; unchecked unless seeds 1-3 are there."""
        have = [values[s] for s in TARGET_SEEDS if values.get(s) is not None]
        value = combine(have) if have else None
        shown_value = "-" if value is None else shown(value) + ("" if len(have) == 3 else f" ({len(have)} of 3 seeds)")
        rows.append((what, target, shown_value, None if len(have) < 3 else bool(ok(value))))

    def gain(pairs):  # springs over rigid, the ratio of the medians over seeds
        a, b = (float(np.median([p[i] for p in pairs])) for i in (0, 1))
        return a / b - 1 if b > 0 else None
    for task, key, floors, least in (("jump_in_place", "max_height", (1.15, 1.00), 0.10),
                                     ("jump_forward", "distance", (1.20, 1.00), 0.15)):
        word, med = key.replace("_", " "), {}
        for robot, floor in zip(("springs", "rigid"), floors):
            name = f"{task}_{robot}"
            two, one = per_seed(data, name, "stage2", key), per_seed(data, name, "stage1", key)
            med[robot] = two
            check(f"{name}, stage 2 {word}: median over seeds", f">= {floor:.2f} m", two, lambda v, f=floor: v >= f,
                  metres, median)
            check(f"{name}, stage 2 {word}: worst seed", f">= {0.9 * floor:.3f} m", two,
                  lambda v, f=floor: v >= 0.9 * f, metres, worst)
            check(f"{name}, stage 2 success: worst seed", ">= 90 %", per_seed(data, name, "stage2", "success"),
                  lambda v: v >= 0.9, rate, worst)
            check(f"{name}: stage 2 beats stage 1 on every seed ({word})", "> 0",
                  {s: two[s] - one[s] for s in two if s in one}, lambda v: v > 0,
                  lambda v: f"{v:+.3f} m (the smallest gain)", worst)
            if task == "jump_in_place":
                drift = {s: abs(v) for s, v in per_seed(data, name, "stage2", "distance").items()}
                check(f"{name}, stage 2 abs(distance): worst seed", "<= 0.20 m", drift, lambda v: v <= 0.2, metres, largest)
        both = {s: (med["springs"][s], med["rigid"][s]) for s in med["springs"] if s in med["rigid"]}
        check(f"{task}: springs over rigid, medians of stage 2 {word}", f">= +{least:.0%}", both,
              lambda v, g=least: v is not None and v >= g, lambda v: "-" if v is None else f"{v:+.1%}", gain)
    for key, what, target, ok, shown, combine in (
            ("jumps", "jumps in 6 s", ">= 5", lambda v: v >= 5, lambda v: f"{v:.1f}", worst),
            ("travel", "travel per jump", ">= 0.25 m", lambda v: v >= 0.25, metres, worst),
            ("apex_spread", "apex spread, jumps 3+", "<= 0.03 m", lambda v: v <= 0.03, metres, largest),
            ("success", "success", ">= 90 %", lambda v: v >= 0.9, rate, worst)):
        check(f"pronk_springs, stage 2 {what}: worst seed", target, per_seed(data, "pronk_springs", "stage2", key),
              ok, shown, combine)
    flips = per_seed(data, "backflip_springs", "stage2", "success")
    check("backflip_springs, stage 2 flips landed: median seed", ">= 80 %", flips, lambda v: v >= 0.8, rate, median)
    check("backflip_springs, stage 2 flips landed: worst seed", ">= 60 %", flips, lambda v: v >= 0.6, rate, worst)
    for task, floor in (("jump_in_place", 0.9), ("jump_forward", 0.8)):  # randomised robots, seed 1 only
        r = per_seed(data, f"{task}_springs_rand", "stage2", "success", rand=True).get(1)
        nominal = per_seed(data, f"{task}_springs", "stage2", "success", rand=True).get(1)
        shown = "-" if r is None else f"{r:.0%}" + ("" if nominal is None else f" (ARS+DRL {nominal:.0%})")
        rows.append((f"{task}, seed 1, randomised robots: ARS+DRL-r success", f">= {floor:.0%}, above ARS+DRL",
                     shown, None if None in (r, nominal) else r >= floor and r > nominal))
    return rows


def acceptance_md(data):
    lines = ["", f"Targets, over training seeds {', '.join(map(str, TARGET_SEEDS))} (each seed's figure is the mean "
             "over its evaluation episodes):", "", "| | target | measured | |", "|---|---|---|---|"]
    for what, target, shown, met in acceptance(data):
        lines.append(f"| {what} | {target} | {shown} | {'-' if met is None else 'met' if met else '**not met**'} |")
    return lines


def results_md(data):
    def cell(stat, digits=3):
        return f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"

    lines = ["# Results", "", "Measured by `evaluate.py` on the policy files in this folder: 20 episodes with "
             "observation noise on seeds 1000-1019, never used in training. Over training seeds: the median "
             "and [min, max] of the seeds' episode means. Paper: Table I, ARS+DRL.", "",
             "| motion | stage | seeds | max height [m] | distance [m] | landing force [N] | success | "
             "paper height | paper distance |", "|---|---|---|---|---|---|---|---|---|"]
    each = []
    for name, seeds in data.items():
        for stage in ("stage1", "stage2"):
            reps = [e[stage] for e in seeds.values() if e[stage]]
            if reps:
                paper = PAPER.get((reps[0]["task"], reps[0]["robot"]), {})
                cols = [spread([r["summary"][k]["mean"] for r in reps], f.format) for k, f in
                        (("max_height", "{:.3f}"), ("distance", "{:.3f}"), ("landing_force", "{:.0f}"), ("success", "{:.0%}"))]
                cols += [f"{paper[k][0]:.3f}" if k in paper else "-" for k in ("max_height", "distance")]
                lines.append(f"| {name} | {stage[-1]} | {len(reps)} | {' | '.join(cols)} |")
        for seed, entry in seeds.items():
            for stage in ("stage1", "stage2"):
                if entry[stage]:
                    s, p = entry[stage]["summary"], pronk_stats(entry[stage]["episodes"])
                    extra = [f"{p[k]:.3f}" if p[k] is not None and name.startswith(("pronk", "backflip")) else "-"
                             for k in ("travel", "apex_spread")]
                    each.append(f"| {name} | {seed} | {stage[-1]} | {cell(s['max_height'])} | {cell(s['distance'])} "
                                f"| {cell(s['landing_force'], 0)} | {s['jumps']['mean']:.1f} | {' | '.join(extra)} "
                                f"| {s['success']['mean']:.0%} |")
    lines += ["", "Each seed (mean ± std over its evaluation episodes; for the pronk and the back-flip also the "
              "travel per jump and the apex spread of jumps 3+):", "",
              "| motion | seed | stage | max height [m] | distance [m] | landing force [N] | jumps | "
              "travel per jump [m] | apex spread [m] | success |", "|---|---|---|---|---|---|---|---|---|---|", *each]
    lines += ["", "Springs over rigid, stage 2, seed by seed:", "", "| task | seed | springs [m] | rigid [m] | gain |",
              "|---|---|---|---|---|"]
    for task, key in (("jump_in_place", "max_height"), ("jump_forward", "distance")):
        s, r = (per_seed(data, f"{task}_{robot}", "stage2", key) for robot in ("springs", "rigid"))
        for seed in sorted(set(s) & set(r)):
            gain = f"{s[seed] / r[seed] - 1:+.1%}" if r[seed] > 0 else "-"
            lines.append(f"| {task} ({key.replace('_', ' ')}) | {seed} | {s[seed]:.3f} | {r[seed]:.3f} | {gain} |")
    lines += acceptance_md(data) + randomised_md(data)
    lines += ["", "Training budget (environment steps and wall time of each run on a 2-core machine, one worker "
              "per run, two runs at a time; stage 2's steps leave out its behaviour cloning):", "",
              "| motion | seed | stage 1 | stage 2 |", "|---|---|---|---|"]
    for name, seeds in data.items():
        for seed, entry in seeds.items():
            cols = [f"{int(float(rows[-1]['env_steps'])) / 1e6:.2f} M steps, {float(rows[-1]['wall_time']) / 60:.1f} min"
                    if rows else "-" for rows in (entry["progress_stage1"], entry["progress_stage2"])]
            lines.append(f"| {name} | {seed} | {' | '.join(cols)} |")
    return "\n".join(lines) + "\n"


def randomised_md(data, seed=1):
    """The paper's Fig. 7 policies of one training seed on randomised robots."""
    lines = []
    for task in ("jump_in_place", "jump_forward"):
        for label, suffix, key in (("ARS", "", "rand_stage1"), ("ARS+DRL", "", "rand_stage2"),
                                   ("ARS-r", "_rand", "rand_stage1"), ("ARS+DRL-r", "_rand", "rand_stage2")):
            rep = ((data.get(f"{task}_springs{suffix}") or {}).get(seed) or {}).get(key)
            if rep:
                s = rep["summary"]
                lines.append(f"| {task} | {label} | {s['success']['mean']:.0%} | {s['max_height']['mean']:.3f} | "
                             f"{s['distance']['mean']:.3f} |")
    return lines and ["", "Randomised robots (paper Table II ranges, a new robot every episode, 50 episodes on seeds "
                      f"5000-5049; Fig. 7), training seed {seed}: ARS and ARS+DRL were trained on the nominal robot, "
                      "ARS-r and ARS+DRL-r on randomised ones.", "",
                      "| motion | policy | success | max height [m] | distance [m] |", "|---|---|---|---|---|", *lines]


def save_figure(fig, fig_dir, name):
    path = os.path.join(fig_dir, name)
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_learning_curves(data, fig_dir):
    paths = []
    for name, seeds in data.items():
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        for seed, entry in seeds.items():
            for ax, rows in zip(axes, (entry["progress_stage1"], entry["progress_stage2"])):
                rows = [r for r in rows if r.get("mean_return")]
                ax.plot([float(r["env_steps"]) / 1e6 for r in rows], [float(r["mean_return"]) for r in rows],
                        label=f"seed {seed}")
        axes[0].set(title=f"{name}: stage 1 (ARS, mean of perturbations)", xlabel="env steps [M]",
                    ylabel="sparse return")
        axes[1].set(title="stage 2 (PPO)", xlabel="env steps [M]", ylabel="episode return")
        for ax in axes:
            if ax.lines:
                ax.legend(fontsize=7)
        paths.append(save_figure(fig, fig_dir, f"learning_{name}.png"))
    return paths


def plot_trajectories(data, fig_dir):
    paths = []
    for task in ("jump_in_place", "jump_forward"):
        fig, ax = plt.subplots(figsize=(6, 3.2))
        for robot, color in (("springs", "tab:orange"), ("rigid", "tab:blue")):
            seeds = data.get(f"{task}_{robot}") or {}
            for stage, style in (("stage1", "--"), ("stage2", "-")):
                rep = seeds[min(seeds)][stage] if seeds else None
                if rep:
                    traj = rep["episodes"][0]["trajectory"]
                    ax.plot([r[1] for r in traj], [r[2] for r in traj], style, color=color,
                            label=f"{robot}, stage {stage[-1]}")
        if not ax.lines:
            plt.close(fig)
            continue
        ax.set(title=f"{task}: trunk trajectory (first seed, first episode)", xlabel="x [m]", ylabel="z [m]")
        ax.legend(fontsize=7)
        paths.append(save_figure(fig, fig_dir, f"trajectory_{task}.png"))
    return paths


def plot_pronk_cycle(data, fig_dir):
    """Paper Fig. 6: trunk height and pitch against their rates, one colour per second, converging."""
    seeds = data.get("pronk_springs") or {}
    entry = seeds[min(seeds)] if seeds else {}
    rep = entry.get("stage2") or entry.get("stage1")
    if not rep:
        return []
    traj = np.array(rep["episodes"][0]["trajectory"])
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, y, label in ((axes[0], traj[:, 2], "height z [m]"), (axes[1], traj[:, 3], "pitch [rad]")):
        sc = ax.scatter(y, np.gradient(y, traj[:, 0]), c=traj[:, 0], s=3, cmap="viridis")
        ax.set(xlabel=label, ylabel="rate", title=f"pronk, stage {rep['stage']}, first seed: {label.split()[0]}")
    fig.colorbar(sc, ax=axes, label="t [s]")
    return [save_figure(fig, fig_dir, "pronk_limit_cycle.png")]


def main(argv=None):
    parser = argparse.ArgumentParser(description="Write RESULTS.md and figures from a results folder.")
    parser.add_argument("results_dir")
    parser.add_argument("--better-stage", action="store_true",
                        help="print the policy file of RESULTS_DIR (one seed's folder) that succeeds more often")
    args = parser.parse_args(argv)
    data = collect(args.results_dir) if os.path.isdir(args.results_dir) and not args.better_stage else None
    if not os.path.isdir(args.results_dir) or data == {}:
        what = "is not a folder" if data is None else "has no results (*/seed*/eval_stage*.json)"
        print(f"report.py: error: {args.results_dir} {what}", file=sys.stderr)
        sys.exit(2)
    if args.better_stage:
        return print(better_stage(args.results_dir))
    fig_dir = os.path.join(args.results_dir, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    figs = plot_learning_curves(data, fig_dir) + plot_trajectories(data, fig_dir) + plot_pronk_cycle(data, fig_dir)
    figs += sorted(glob.glob(os.path.join(fig_dir, "*.gif"))) + sorted(glob.glob(os.path.join(fig_dir, "*_strip.png")))
    md = results_md(data) + "\n## Figures\n\n" + "\n".join(
        f"![{os.path.basename(p)}](figures/{os.path.basename(p)})" for p in figs) + "\n"
    common.write_file(os.path.join(args.results_dir, "RESULTS.md"), lambda f: f.write(md.encode()), kept="")
    print(f"wrote {args.results_dir}/RESULTS.md and {len(figs)} figures")


if __name__ == "__main__":
    main()
