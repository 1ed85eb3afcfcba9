"""Report: RESULTS.md and figures from a results folder written by run_all.sh.

    python report.py results            # reads results/<task>_<robot>/{eval_*.json, *_progress.csv}

Writes RESULTS.md (the paper's Table I beside this run's figures, mean +- std over the evaluated
episodes, success rates, env steps and wall time per stage) and figures/: learning curves per
task, trunk x-z trajectories rigid vs springs and stage 1 vs stage 2 (paper Fig. 4), linear vs
MLP ARS (Fig. 6) where both curves exist. Every number comes from the evaluation JSON files.
"""
import argparse
import csv
import glob
import json
import os
import sys

import matplotlib
import numpy as np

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


def read_csv(path):
    if not os.path.isfile(path):
        return []
    with open(path) as f:
        return list(csv.DictReader(f))


def fmt(stat, digits=3):
    return f"{stat['mean']:.{digits}f} ± {stat['std']:.{digits}f}"


def collect(results_dir):
    """-> {folder name: {"stage1": report or None, "stage2": ..., "progress1": rows, "progress2": rows}}"""
    out = {}
    for d in sorted(glob.glob(os.path.join(results_dir, "*"))):
        if not os.path.isdir(d) or os.path.basename(d) == "figures":
            continue
        entry = {}
        for stage in ("stage1", "stage2"):
            path = os.path.join(d, f"eval_{stage}.json")
            entry[stage] = json.load(open(path)) if os.path.isfile(path) else None
            path = os.path.join(d, f"eval_{stage}_rand.json")  # on randomised robots
            entry[f"rand_{stage}"] = json.load(open(path)) if os.path.isfile(path) else None
            entry[f"progress_{stage}"] = read_csv(os.path.join(d, f"{stage}_progress.csv"))
            path = os.path.join(d, f"{stage}_config.json")
            entry[f"config_{stage}"] = json.load(open(path)) if os.path.isfile(path) else {}
        entry["progress_mlp"] = read_csv(os.path.join(d, "stage1_mlp_progress.csv"))
        if entry["stage1"] or entry["stage2"] or entry["progress_stage1"] or entry["rand_stage1"]:
            out[os.path.basename(d)] = entry
    return out


def budget(rows, config):
    if not rows:
        return "-"
    last = rows[-1]
    n = config.get("workers")
    workers = "" if n is None else " (1 worker)" if n == 1 else f" ({n} workers)"
    return f"{int(float(last['env_steps'])) / 1e6:.2f} M steps, {float(last['wall_time']) / 60:.1f} min{workers}"


def time_to_90(rows, key="mean_return", window=5):
    """First (env steps, minutes) where the running mean of `key` over `window` rows reaches 90 %
    of its final value (the mean of the last `window` rows). None if no rows."""
    vals = [float(r[key]) for r in rows if r.get(key) not in (None, "")]
    if len(vals) < window:
        return None
    final = sum(vals[-window:]) / window
    for i in range(window - 1, len(vals)):
        if sum(vals[i - window + 1:i + 1]) / window >= 0.9 * final:
            r = [r for r in rows if r.get(key) not in (None, "")][i]
            return int(float(r["env_steps"])), float(r["wall_time"]) / 60
    return None


def pronk_stats(episodes, numbers=False):
    """Per-episode jump figures, as 'mean ± std' over episodes ('-' where no episode has them);
    with numbers, the means (None where no episode has them)."""
    flight, travel, spread = [], [], []
    for e in episodes:
        d, apex = e.get("jump_distances") or [], e.get("apex_heights") or []
        if d:
            flight.append(sum(d) / len(d))
            travel.append(e["distance"] / len(d))
        if len(apex) >= 4:
            spread.append(float(np.std(apex[2:])))
    if numbers:
        mean = lambda v: float(np.mean(v)) if v else None  # noqa: E731
        return {"flight_distance": mean(flight), "travel": mean(travel), "apex_spread": mean(spread)}
    stat = lambda v: fmt({"mean": float(np.mean(v)), "std": float(np.std(v))}) if v else "-"  # noqa: E731
    return {"flight_distance": stat(flight), "travel": stat(travel), "apex_spread": stat(spread)}


def _mean(data, name, stage, key):
    rep = (data.get(name) or {}).get(stage)
    return rep["summary"][key]["mean"] if rep else None


def acceptance(data):
    """The figures the project set out to reach (paper Table I and Appendix B, see the README),
    each as (what, target, measured, met); met is None where the files to check it are missing."""
    rows = []

    def check(what, target, value, ok, shown):
        rows.append((what, target, "-" if value is None else shown(value), None if value is None else ok(value)))

    metres = lambda v: f"{v:.3f} m"  # noqa: E731
    percent = lambda v: f"{v:+.1%}"  # noqa: E731
    for task, key, word, floors in (("jump_in_place", "max_height", "max height", (1.15, 1.00)),
                                    ("jump_forward", "distance", "distance", (1.20, 1.00))):
        s, r = (_mean(data, f"{task}_{robot}", "stage2", key) for robot in ("springs", "rigid"))
        for robot, value, floor in (("springs", s, floors[0]), ("rigid", r, floors[1])):
            check(f"{task}, {robot}, stage 2: {word}", f">= {floor:.2f} m", value, lambda v, f=floor: v >= f, metres)
        gain = 0.10 if task == "jump_in_place" else 0.15
        ratio = None if None in (s, r) or r <= 0 else s / r - 1
        check(f"{task}: springs over rigid, stage 2 {word}", f">= +{gain * 100:.0f} %", ratio,
              lambda v, g=gain: v >= g, percent)
    for task in ("jump_in_place", "jump_forward"):
        key = "max_height" if task == "jump_in_place" else "distance"
        for robot in ("springs", "rigid"):
            name = f"{task}_{robot}"
            one, two = _mean(data, name, "stage1", key), _mean(data, name, "stage2", key)
            check(f"{name}: stage 2 beats stage 1 ({key.replace('_', ' ')})", "stage 2 > stage 1",
                  None if None in (one, two) else (one, two), lambda v: v[1] > v[0],
                  lambda v: f"{v[0]:.3f} -> {v[1]:.3f} m")
            check(f"{name}, stage 2: success", ">= 90 %", _mean(data, name, "stage2", "success"),
                  lambda v: v >= 0.9, lambda v: f"{v:.0%}")
    pronk = (data.get("pronk_springs") or {}).get("stage2")
    if pronk:
        p = pronk_stats(pronk["episodes"], numbers=True)
        check("pronk, springs, stage 2: jumps in 6 s", ">= 5", pronk["summary"]["jumps"]["mean"], lambda v: v >= 5,
              lambda v: f"{v:.1f}")
        check("pronk: travel per jump", ">= 0.25 m", p["travel"], lambda v: v >= 0.25, metres)
        check("pronk: apex spread, jumps 3+", "<= 0.03 m", p["apex_spread"], lambda v: v <= 0.03, metres)
        check("pronk: success", ">= 90 %", pronk["summary"]["success"]["mean"], lambda v: v >= 0.9,
              lambda v: f"{v:.0%}")
    check("backflip, springs, stage 2: flips landed", ">= 80 %", _mean(data, "backflip_springs", "stage2", "success"),
          lambda v: v >= 0.8, lambda v: f"{v:.0%}")
    return rows


def acceptance_md(data):
    lines = ["", "Targets (stage 2, the same evaluation episodes; the springs-over-rigid gains compare the "
             "two stage-2 means):", "", "| | target | measured | |", "|---|---|---|---|"]
    for what, target, shown, met in acceptance(data):
        lines.append(f"| {what} | {target} | {shown} | {'-' if met is None else 'met' if met else '**not met**'} |")
    return lines


def results_md(data):
    lines = ["# Results", "",
             "Measured by `evaluate.py` on the policy files in this folder: mean ± std over "
             "the evaluated episodes (20 unless stated), with observation noise, on seeds never used in training. "
             "Paper: Table I, ARS+DRL.", "",
             "| motion | robot | stage | episodes | max height [m] | distance [m] | landing force [N] | "
             "success | paper height | paper distance | paper force |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for name in sorted(data, key=lambda n: ORDER.index(n) if n in ORDER else 99):
        for stage in ("stage1", "stage2"):
            rep = data[name][stage]
            if rep is None:
                continue
            s = rep["summary"]
            paper = PAPER.get((rep["task"], rep["robot"]), {})
            pcol = [f"{paper[k][0]:.3f} ± {paper[k][1]:.3f}" if k in paper else "-" for k in ("max_height", "distance")]
            pcol.append(f"{paper['landing_force'][0]} ± {paper['landing_force'][1]}" if paper else "-")
            motion = rep["task"] + (" (trained on randomised robots)" if name.endswith("_rand") else "")
            lines.append(f"| {motion} | {rep['robot']} | {stage[-1]} | {len(rep['episodes'])} | "
                         f"{fmt(s['max_height'])} | {fmt(s['distance'])} | {fmt(s['landing_force'], 0)} | "
                         f"{s['success']['mean']:.0%} | {' | '.join(pcol)} |")
    extra = [n for n in data if n.startswith(("pronk", "backflip"))]
    if extra:
        lines += ["", "Pronk and back-flip: flight distance is the mean over an episode's jumps of the travel "
                  "from take-off to touchdown; travel per jump is the episode's forward distance over its "
                  "jumps; apex spread is the standard deviation of the apex heights of the third and later "
                  "jumps (the limit cycle); rotation is the total pitch change (a back-flip turns it towards "
                  "-2 pi).", "",
                  "| motion | stage | episodes | jumps | flight distance [m] | travel per jump [m] | "
                  "apex spread [m] | rotation [rad] | success |", "|---|---|---|---|---|---|---|---|---|"]
        for name in extra:
            for stage in ("stage1", "stage2"):
                rep = data[name][stage]
                if rep:
                    s, p = rep["summary"], pronk_stats(rep["episodes"])
                    lines.append(f"| {name} | {stage[-1]} | {len(rep['episodes'])} | {fmt(s['jumps'], 1)} | "
                                 f"{p['flight_distance']} | {p['travel']} | {p['apex_spread']} | "
                                 f"{fmt(s['rotation'])} | {s['success']['mean']:.0%} |")
    lines += acceptance_md(data)
    lines += randomised_md(data)
    lines += ["", "Training budget (environment steps, wall time on a 2-core machine, and the rollout workers "
              "where known: an ARS run's learning curve is the same for any number of workers, only its wall "
              "time changes; one-worker runs shared the machine with a second run; stage 2's steps leave "
              "out its behaviour-cloning steps):", "",
              "| motion | stage 1 | stage 1 reaches 90 % of its final return | stage 2 |", "|---|---|---|---|"]
    for name in sorted(data, key=lambda n: ORDER.index(n) if n in ORDER else 99):
        t90 = time_to_90(data[name]["progress_stage1"])
        t90 = f"{t90[0] / 1e6:.2f} M steps, {t90[1]:.1f} min" if t90 else "-"
        lines.append(f"| {name} | {budget(data[name]['progress_stage1'], data[name]['config_stage1'])} | {t90} | "
                     f"{budget(data[name]['progress_stage2'], data[name]['config_stage2'])} |")
    return "\n".join(lines) + "\n"


RAND_ROWS = (("ARS", "", "rand_stage1"), ("ARS+DRL", "", "rand_stage2"),
             ("ARS-r", "_rand", "rand_stage1"), ("ARS+DRL-r", "_rand", "rand_stage2"))


def randomised(data):
    """-> {task: [(label, report)]}: the paper's Fig. 7 policies evaluated on randomised robots."""
    out = {}
    for task in ("jump_in_place", "jump_forward"):
        rows = [(label, data.get(f"{task}_springs{suffix}", {}).get(key)) for label, suffix, key in RAND_ROWS]
        rows = [(label, rep) for label, rep in rows if rep]
        if rows:
            out[task] = rows
    return out


def randomised_md(data):
    table = randomised(data)
    if not table:
        return []
    lines = ["", "Randomised robots (paper Table II ranges, a new robot every episode; paper Fig. 7): ARS and "
             "ARS+DRL were trained on the nominal robot, ARS-r and ARS+DRL-r on randomised ones.", "",
             "| motion | policy | episodes | success | max height [m] | distance [m] |", "|---|---|---|---|---|---|"]
    for task, rows in table.items():
        for label, rep in rows:
            s = rep["summary"]
            lines.append(f"| {task} | {label} | {len(rep['episodes'])} | {s['success']['mean']:.0%} | "
                         f"{fmt(s['max_height'])} | {fmt(s['distance'])} |")
    return lines


def plot_randomised(data, fig_dir):
    table = randomised(data)
    if not table:
        return []
    fig, axes = plt.subplots(1, 2 * len(table), figsize=(5.6 * len(table), 3.4))
    axes = np.atleast_1d(axes)
    for i, (task, rows) in enumerate(table.items()):
        labels = [label for label, _ in rows]
        metric = "max_height" if task == "jump_in_place" else "distance"
        axes[2 * i].bar(labels, [rep["summary"]["success"]["mean"] for _, rep in rows], color="tab:green")
        axes[2 * i].set(title=f"{task.replace('_', ' ')}\nsuccess", ylim=(0, 1))
        axes[2 * i + 1].bar(labels, [rep["summary"][metric]["mean"] for _, rep in rows],
                            yerr=[rep["summary"][metric]["std"] for _, rep in rows], color="tab:orange")
        axes[2 * i + 1].set(title=f"{task.replace('_', ' ')}\n{metric.replace('_', ' ')} [m]")
        for ax in axes[2 * i:2 * i + 2]:
            ax.tick_params(axis="x", labelsize=7, labelrotation=30)
    return [save_figure(fig, fig_dir, "randomisation.png")]


def save_figure(fig, fig_dir, name):
    path = os.path.join(fig_dir, name)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_learning_curves(data, fig_dir):
    paths = []
    for name, entry in data.items():
        rows1, rows2 = entry["progress_stage1"], entry["progress_stage2"]
        if not rows1 and not rows2:
            continue
        fig, axes = plt.subplots(1, 2, figsize=(9, 3.2))
        if rows1:
            x = [float(r["env_steps"]) / 1e6 for r in rows1]
            axes[0].plot(x, [float(r["mean_return"]) for r in rows1], label="mean of perturbations")
            ev = [(xi, float(r["eval_return"])) for xi, r in zip(x, rows1) if r.get("eval_return")]
            if ev:
                axes[0].plot(*zip(*ev), label="unperturbed policy", alpha=0.8)
            axes[0].set(title=f"{name}: stage 1 (ARS)", xlabel="env steps [M]", ylabel="sparse return")
            axes[0].legend(fontsize=7)
        if rows2:
            x = [float(r["env_steps"]) / 1e6 for r in rows2 if r.get("mean_return")]
            y = [float(r["mean_return"]) for r in rows2 if r.get("mean_return")]
            axes[1].plot(x, y)
            axes[1].set(title="stage 2 (PPO: imitation, then dense)", xlabel="env steps [M]", ylabel="episode return")
        else:
            axes[1].axis("off")
        paths.append(save_figure(fig, fig_dir, f"learning_{name}.png"))
    return paths


def plot_trajectories(data, fig_dir):
    paths = []
    for task in ("jump_in_place", "jump_forward"):
        fig, ax = plt.subplots(figsize=(6, 3.2))
        drawn = False
        for robot, color in (("springs", "tab:orange"), ("rigid", "tab:blue")):
            entry = data.get(f"{task}_{robot}")
            if not entry:
                continue
            for stage, style in (("stage1", "--"), ("stage2", "-")):
                rep = entry[stage]
                if rep:
                    traj = rep["episodes"][0]["trajectory"]
                    ax.plot([r[1] for r in traj], [r[2] for r in traj], style, color=color,
                            label=f"{robot}, stage {stage[-1]}")
                    drawn = True
        if not drawn:
            plt.close(fig)
            continue
        ax.set(title=f"{task}: trunk trajectory (first evaluation episode)", xlabel="x [m]", ylabel="z [m]")
        ax.legend(fontsize=7)
        paths.append(save_figure(fig, fig_dir, f"trajectory_{task}.png"))
    return paths


def plot_linear_vs_mlp(data, fig_dir):
    entry = data.get("jump_in_place_springs")
    if not entry or not entry["progress_mlp"] or not entry["progress_stage1"]:
        return []
    fig, ax = plt.subplots(figsize=(6, 3.2))
    for rows, label in ((entry["progress_stage1"], "linear"), (entry["progress_mlp"], "MLP (64 tanh)")):
        ax.plot([float(r["env_steps"]) / 1e6 for r in rows], [float(r["mean_return"]) for r in rows], label=label)
    ax.set(title="ARS on jump in place, springs: policy class (paper Fig. 6)", xlabel="env steps [M]",
           ylabel="mean perturbation return")
    ax.legend()
    return [save_figure(fig, fig_dir, "ars_linear_vs_mlp.png")]


def plot_pronk_cycle(data, fig_dir):
    """Paper Fig. 5: trunk height and pitch against their rates, one colour per second, converging."""
    entry = data.get("pronk_springs")
    rep = entry and (entry["stage2"] or entry["stage1"])
    if not rep:
        return []
    traj = np.array(rep["episodes"][0]["trajectory"])
    t, z, pitch = traj[:, 0], traj[:, 2], traj[:, 3]
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
    for ax, y, label in ((axes[0], z, "height z [m]"), (axes[1], pitch, "pitch [rad]")):
        rate = np.gradient(y, t)
        sc = ax.scatter(y, rate, c=t, s=3, cmap="viridis")
        ax.set(xlabel=label, ylabel="rate [1/s]" if ax is axes[1] else "rate [m/s]")
    fig.colorbar(sc, ax=axes, label="t [s]")
    axes[0].set_title(f"pronk, stage {rep['stage']}: height", fontsize=9)
    axes[1].set_title("pitch (first evaluation episode)", fontsize=9)
    path = os.path.join(fig_dir, "pronk_limit_cycle.png")
    fig.savefig(path, dpi=90, bbox_inches="tight")
    plt.close(fig)
    return [path]


def main(argv=None):
    parser = argparse.ArgumentParser(description="Write RESULTS.md and figures from a results folder.")
    parser.add_argument("results_dir")
    args = parser.parse_args(argv)
    if not os.path.isdir(args.results_dir):
        print(f"report.py: error: {args.results_dir} is not a folder", file=sys.stderr)
        sys.exit(2)
    data = collect(args.results_dir)
    if not data:
        print(f"report.py: error: no evaluation files (*/eval_stage*.json) in {args.results_dir}", file=sys.stderr)
        sys.exit(2)
    fig_dir = os.path.join(args.results_dir, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    figs = plot_learning_curves(data, fig_dir) + plot_trajectories(data, fig_dir) + plot_linear_vs_mlp(data, fig_dir)
    figs += plot_pronk_cycle(data, fig_dir) + plot_randomised(data, fig_dir)
    figs += sorted(glob.glob(os.path.join(fig_dir, "*.gif"))) + sorted(glob.glob(os.path.join(fig_dir, "*_strip.png")))
    md = results_md(data)
    if figs:
        md += "\n## Figures\n\n" + "\n".join(f"![{os.path.basename(p)}](figures/{os.path.basename(p)})" for p in figs) + "\n"
    tmp = os.path.join(args.results_dir, "RESULTS.md.tmp")
    with open(tmp, "w") as f:
        f.write(md)
    os.replace(tmp, os.path.join(args.results_dir, "RESULTS.md"))
    print(f"wrote {args.results_dir}/RESULTS.md and {len(figs)} figures")


if __name__ == "__main__":
    main()
