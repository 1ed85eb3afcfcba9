"""RESULTS.md and figures/ from a results folder of run_all.sh: Table I beside the median [min, max] over training
seeds, each seed, the springs-over-rigid gains, the targets, the randomised robots (Fig. 7), the budgets; learning
curves, trunk trajectories (Fig. 5) and the pronk's limit cycle (Fig. 6).

    python report.py results     # reads results/<motion>/seed<k>/{eval_*.json, *_progress.csv}
"""
import argparse
import contextlib
import csv
import glob
import json
import os

import numpy as np
from matplotlib.figure import Figure

import common
from evaluate import spread

# paper Table I, ARS+DRL: the means of max height [m], distance [m] and largest landing force [N]
PAPER = {("jump_in_place", "springs"): (1.206, 0.069, 799), ("jump_in_place", "rigid"): (1.045, 0.207, 871),
         ("jump_forward", "springs"): (1.100, 1.301, 796), ("jump_forward", "rigid"): (0.995, 1.057, 800)}
ORDER = ["jump_in_place_springs", "jump_in_place_rigid", "jump_forward_springs", "jump_forward_rigid", "pronk_springs",
         "backflip_springs", "backflip_rigid", "jump_in_place_springs_rand", "jump_forward_springs_rand"]
JUMPS = (("jump_in_place", "max_height"), ("jump_forward", "distance"))  # each jump and the figure it is judged by
TARGET_SEEDS = (1, 2, 3)  # the targets hold over these training seeds
SEED_FILES = {"": "eval_{}.json", "rand_": "eval_{}_rand.json", "progress_": "{}_progress.csv"}
STAGES = ("stage1", "stage2")
TABLE_I = {"max_height": "{:.3f}", "distance": "{:.3f}", "landing_force": "{:.0f}", "hops": "{:.1f}",
           "success": "{:.0%}"}  # its columns; hops: the counted flights after the first one


def load(path):
    """A CSV file's rows or a JSON file's content; [] (CSV) or None (JSON) where the file is missing."""
    if not os.path.isfile(path):
        return [] if path.endswith(".csv") else None
    with open(path) as f:
        return list(csv.DictReader(f)) if path.endswith(".csv") else json.load(f)


def collect(results_dir):
    """-> {motion: {seed: {"stage1": evaluation or None, "rand_stage1", "progress_stage1", ...}}} (SEED_FILES)."""
    out = {}
    for d in sorted(glob.glob(os.path.join(results_dir, "*", "seed*", ""))):  # the seed folders
        motion, seed = d.split(os.sep)[-3], os.path.basename(d[:-1])[4:]
        entry = {prefix + stage: load(os.path.join(d, name.format(stage)))
                 for stage in STAGES for prefix, name in SEED_FILES.items()}
        with contextlib.suppress(OSError, KeyError, ValueError):  # the kept update, from the stage-2 file's header
            with np.load(os.path.join(d, "stage2.npz"), allow_pickle=False) as f:
                entry["kept_update"] = json.loads(str(f["meta"]))["config"].get("selected_update")
        if seed.isdecimal() and any(entry.values()):
            out.setdefault(motion, {})[int(seed)] = entry
    return {name: dict(sorted(seeds.items())) for name, seeds in sorted(
        out.items(), key=lambda kv: ORDER.index(kv[0]) if kv[0] in ORDER else 99)}


def pronk_stats(episodes):
    """The travel per jump (all episodes' travel over all their counted jumps), and the means over episodes of
    the apex and apex spread of jumps 3+ (None where there are no jumps, or no episode has four)."""
    n_jumps = sum(len(e.get("jump_distances") or []) for e in episodes)
    later = [e["apex_heights"][2:] for e in episodes if len(e.get("apex_heights") or []) >= 4]
    apex, apex_spread = [float(np.mean(a)) for a in later], [float(np.std(a)) for a in later]
    return {"travel": float(sum(e["distance"] for e in episodes) / n_jumps) if n_jumps else None,
            **{k: float(np.mean(v)) if v else None for k, v in (("apex", apex), ("apex_spread", apex_spread))}}


def rate(v):  # a success rate, '-' where there is none
    return "-" if v is None else f"{v:.0%}"


def run_steps(rows):  # every step a run simulated: stage 1's env_steps, stage 2's sim_steps (older: env_steps)
    return int(float(rows[-1].get("sim_steps") or rows[-1]["env_steps"]))


def per_seed(data, name, key, stage="stage2"):
    """-> {seed: mean of `key` over the seed's evaluation episodes of `stage` ("stage2", "rand_stage2", ...)}."""
    out = {}
    for seed, entry in (data.get(name) or {}).items():
        if rep := entry[stage]:  # a seed without the jumps to measure fails the check, it is not missing
            value = (rep["summary"][key]["mean"] if key in rep["summary"] else
                     float(np.mean([e[key] for e in rep["episodes"]])) if key in rep["episodes"][0] else
                     pronk_stats(rep["episodes"])[key])
            out[seed] = value if value is not None else float("inf") if key == "apex_spread" else 0.0
    return out


def acceptance(data):
    """The targets over seeds 1-3: rows (what, target, measured, met); met None where a seed's files are missing."""
    rows, metres, median = [], (lambda v: f"{v:.3f} m"), (lambda v: float(np.median(v)))

    def check(what, target, values, limit, shown=metres, combine=min):  # combine(values) against limit; 3 seeds
        have = [values[s] for s in TARGET_SEEDS if values.get(s) is not None]
        value = combine(have) if have else None
        met = value is not None and {">=": value >= limit, "<=": value <= limit, ">": value > limit}[target.split()[0]]
        shown_value = "-" if value is None else shown(value) + ("" if len(have) == 3 else f" ({len(have)} of 3 seeds)")
        rows.append((what, target, shown_value, None if len(have) < 3 else met))

    def gain(pairs):  # springs over rigid, the ratio of the medians over seeds
        springs, rigid = (median([p[i] for p in pairs]) for i in (0, 1))
        return springs / rigid - 1 if rigid > 0 else None
    for (task, key), floors, least in zip(JUMPS, ((1.15, 1.00), (1.20, 1.00)), (0.10, 0.15)):
        word, stage2 = key.replace("_", " "), {}
        for robot, floor in zip(("springs", "rigid"), floors):
            name = f"{task}_{robot}"
            two, one = per_seed(data, name, key), per_seed(data, name, key, "stage1")
            stage2[robot], what = two, f"{name}, stage 2 {word}"
            check(f"{what}: median over seeds", f">= {floor:.2f} m", two, floor, combine=median)
            check(f"{what}: worst seed", f">= {0.9 * floor:.3f} m", two, 0.9 * floor)
            check(f"{name}, stage 2 success: worst seed", ">= 90 %", per_seed(data, name, "success"), 0.9, rate)
            check(f"{name}: stage 2 beats stage 1 on every seed ({word})", "> 0",
                  {s: v - one[s] for s, v in two.items() if s in one}, 0, lambda v: f"{v:+.3f} m (the smallest gain)")
            if task == "jump_in_place":
                drift = {s: abs(v) for s, v in per_seed(data, name, "distance").items()}
                check(f"{name}, stage 2 abs(distance): worst seed", "<= 0.20 m", drift, 0.2, combine=max)
        both = {s: (v, stage2["rigid"][s]) for s, v in stage2["springs"].items() if s in stage2["rigid"]}
        check(f"{task}: springs over rigid, medians of stage 2 {word}", f">= +{least:.0%}", both, least,
              lambda v: f"{v:+.1%}", gain)
        force = {s: (v, r) for s, v in per_seed(data, f"{task}_springs", "landing_force").items()
                 if (r := per_seed(data, f"{task}_rigid", "landing_force").get(s)) is not None}
        check(f"{task}: springs' landing force over rigid's, medians of stage 2", "<= +0%", force, 0.0,
              lambda v: f"{v:+.1%}", gain)
    count, two_places = (lambda v: f"{v:.1f}"), (lambda v: f"{v:.2f}")
    for name, key, what, target, limit, shown, combine in (  # stage 2 of the pronk and the back-flip
            ("pronk", "jumps", "jumps 0.10 m high in 6 s: worst", ">= 5", 5, count, min),
            ("pronk", "apex", "mean apex of jumps 3+: worst", ">= 0.45 m", 0.45, metres, min),
            ("pronk", "travel", "travel per jump: shortest", ">= 0.25 m", 0.25, metres, min),
            ("pronk", "travel", "travel per jump: longest", "<= 0.8 m", 0.8, metres, max),
            ("pronk", "apex_spread", "apex spread, jumps 3+: worst", "<= 0.03 m", 0.03, metres, max),
            ("pronk", "success", "success: worst", ">= 90 %", 0.9, rate, min),
            ("backflip", "success", "flips landed: median", ">= 85 %", 0.85, rate, median),
            ("backflip", "success", "flips landed: worst", ">= 70 %", 0.7, rate, min)):
        check(f"{name}_springs, stage 2 {what} seed", target, per_seed(data, f"{name}_springs", key), limit, shown,
              combine)
    flips = data.get("backflip_springs") or {}
    check("backflip_springs: stage 2's kept update (0: the clone): the earliest seed", ">= 5",
          {s: e.get("kept_update") or 0 for s, e in flips.items() if e["stage2"]}, 5, count, min)
    one, two = (per_seed(data, "backflip_springs", "success", stage) for stage in STAGES)
    check("backflip_springs: stage 2 lands at least stage 1's flips on every seed", ">= 0",
          {s: v - one[s] for s, v in two.items() if s in one}, 0.0, lambda v: f"{v:+.0%} (the smallest change)")
    v_loss = {s: max([float(r["v_loss"]) for name in data for r in (data[name].get(s) or {}).get("progress_stage2")
                      or [] if r.get("v_loss")], default=None) for s in TARGET_SEEDS}
    check("every stage-2 run: the largest value loss over its updates, the worst seed", "<= 5", v_loss, 5.0, two_places,
          max)
    for task, floor in (("jump_in_place", 0.9), ("jump_forward", 0.8)):  # randomised robots, seed 1 only
        r, nominal = (per_seed(data, f"{task}_springs{x}", "success", "rand_stage2").get(1) for x in ("_rand", ""))
        shown = "-" if r is None else f"{r:.0%}" + ("" if nominal is None else f" (ARS+DRL {nominal:.0%})")
        rows.append((f"{task}, seed 1, randomised robots: ARS+DRL-r success", f">= {floor:.0%}, above ARS+DRL",
                     shown, None if None in (r, nominal) else r >= floor and r > nominal))
    return rows


# --- the chain's own time (run_all.sh): wall time against the ideal, steps / (slots x one Go1Env's rate) -------
CHAIN_TIME = "chain_time.csv"  # in the results folder: a row per stage the chain ran (stage, wall_s, steps, rate,
# slots, seeds); a chain continued after a kill adds rows, and its time is their sum
REFERENCE_RATE = 2000.0  # [policy steps/s] times are also given scaled to a machine where one Go1Env runs this fast


def simulated_steps(run_dir, results_dir):
    """Every environment step the chain's files record so far: each run's last env_steps (stage 1: every step) or
    sim_steps (stage 2: the cloning's and the scoring's too), and each evaluation's episodes."""
    total = 0
    for path in glob.glob(os.path.join(run_dir, "*", "seed*", "stage[12]", "progress.csv")):
        if rows := load(path):
            total += run_steps(rows)
    for path in glob.glob(os.path.join(results_dir, "*", "seed*", "eval_*.json")):
        total += sum(e["steps"] for e in load(path)["episodes"])
    return total


def of_seeds(seeds):  # the label's end for a chain of these seeds ("" for a row without seeds)
    return f", seeds {seeds}" if seeds else ""


def chain_stage(stage, wall_s, steps, rate, slots, results_dir, seeds=""):
    """One stage of the chain of these seeds: a row of CHAIN_TIME; its wall time, steps and ideal time, and the
    chain's so far."""
    ideal = steps / (slots * rate)
    with open(os.path.join(results_dir, CHAIN_TIME), "a") as f:
        header = "" if f.tell() else "stage,wall_s,steps,rate,slots,seeds\n"
        f.write(header + f"{stage},{wall_s},{steps},{rate},{slots},{seeds}\n")
    ratio = f", wall / ideal {wall_s / ideal:.2f}" if ideal else ""
    chain = next(row for row in chain_table(results_dir) if row[0] == "the chain" + of_seeds(seeds))
    print(f"== {stage}: {wall_s / 60:.1f} min, {steps / 1e6:.2f} M environment steps, ideal {ideal / 60:.1f} min "
          f"({slots} x {rate:.0f} steps/s){ratio}\n== the chain so far (its rows of {CHAIN_TIME}): "
          + ", ".join(chain[1:5]), flush=True)


def chain_table(results_dir):
    """CHAIN_TIME's rows summed per stage and per chain (the seeds it trained), then all chains: the report's rows."""
    rows, out = load(os.path.join(results_dir, CHAIN_TIME)), []
    def of(seeds, stage=None):  # the rows of one chain, or of one of its stages
        return [r for r in rows if (r.get("seeds") or "") == seeds and stage in (None, r["stage"])]
    groups, chains = [], list(dict.fromkeys(r.get("seeds") or "" for r in rows))
    for seeds in chains:
        name = of_seeds(seeds)
        groups += [(stage + name, of(seeds, stage)) for stage in dict.fromkeys(r["stage"] for r in of(seeds))]
        groups.append(("the chain" + name, of(seeds)))
    for label, mine in groups + ([("all chains", rows)] if len(chains) > 1 else []):
        wall, steps = sum(float(r["wall_s"]) for r in mine), sum(int(r["steps"]) for r in mine)
        ideal = sum(int(r["steps"]) / (int(r["slots"]) * float(r["rate"])) for r in mine)
        scaled = sum(float(r["wall_s"]) * float(r["rate"]) / REFERENCE_RATE for r in mine)
        rates = sorted({f"{float(r['rate']):.0f}" for r in mine})
        out.append([label, f"{wall / 60:.1f} min", f"{steps / 1e6:.2f} M", f"{ideal / 60:.1f} min",
                    f"{wall / ideal:.2f}" if ideal else "-", f"{scaled / 60:.1f} min", " / ".join(rates)])
    return out


def summary_rows(data):
    """One row per motion and robot, stage 2 where it was trained (the rigid back-flip: stage 1), medians over seeds:
    its figure after each stage, the paper's, the springs' gain over rigid, the landing force and success."""
    rows, med = [], (lambda v: float(np.median(v)) if v else None)
    figure = {"jump_in_place": "max_height", "jump_forward": "distance", "pronk": "jumps", "backflip": "success"}
    for name in ORDER:
        if name not in data or name.endswith("_rand"):
            continue
        task, robot = name.rsplit("_", 1)
        key, last = figure[task], "stage2" if any(e["stage2"] for e in data[name].values()) else "stage1"
        value = {st: med(list(per_seed(data, name, key, st).values())) for st in STAGES}
        shown = {"max_height": "{:.3f} m", "distance": "{:.3f} m", "jumps": "{:.1f} jumps", "success": "{:.0%}"}[key]
        cells = [shown.format(value[st]) if value[st] is not None else "-" for st in STAGES]
        for i, st in enumerate(STAGES):  # the pronk: also the apex of its jumps 3+, where it has them
            if task == "pronk" and value[st] and (apex := med(list(per_seed(data, name, "apex", st).values()))):
                cells[i] += f", apex {apex:.2f} m"
        paper = PAPER.get((task, robot))
        other = f"{task}_{'rigid' if robot == 'springs' else 'springs'}"
        gain = "-"
        if task in ("jump_in_place", "jump_forward") and robot == "springs" and other in data:
            mine, theirs = value["stage2"], med(list(per_seed(data, other, key).values()))
            gain = f"{mine / theirs - 1:+.1%}" if mine and theirs else "-"
        force = med(list(per_seed(data, name, "landing_force", last).values()))
        rows.append([task.replace("_", " "), robot, *cells,
                     shown.format(paper[0 if key == "max_height" else 1]) if paper else "-", gain,
                     f"{force:.0f} N" + (f" ({paper[2]} N)" if paper else "") if force is not None else "-",
                     rate(med(list(per_seed(data, name, "success", last).values())))])
    return rows


def results_md(data, results_dir=""):
    """RESULTS.md's tables (the chain's time from results_dir's CHAIN_TIME)."""
    def table(caption, header, rows):  # header: the column names joined by " | "; rows: lists of cells
        return ["", caption, "", f"| {header} |", "|---" * (header.count("|") + 1) + "|",
                *(f"| {' | '.join(map(str, row))} |" for row in rows)]

    def evaluated(reports):  # 'N episodes on seeds S-(S+N-1)', each way the evaluation files were run
        runs = {}
        for r in filter(None, reports):
            runs.setdefault((len(r["episodes"]), r["seed"]), set()).add(r["task"])
        ways = sorted(runs.items(), key=lambda kv: -len(kv[1]))  # the most common first, the others by their tasks
        return ", ".join(f"{n} episodes on seeds {first}-{first + n - 1}" + (f" ({', '.join(sorted(tasks))})" if i
                                                                             else "")
                         for i, ((n, first), tasks) in enumerate(ways))
    motions, each, budget, gains, rand, rand_reps = [], [], [], [], [], []  # the tables' rows
    for name, seeds in data.items():
        for stage in STAGES:
            if reps := [e[stage] for e in seeds.values() if e[stage]]:
                paper = [f"{v:.3f}" if v < 10 else f"{v:.0f}" for v in PAPER.get((reps[0]["task"], reps[0]["robot"]),
                                                                                 ())] or ["-", "-", "-"]
                motions.append([name, stage[-1], len(reps), *(spread([r["summary"][k]["mean"] for r in reps], f.format)
                                                               if all(k in r["summary"] for r in reps) else "-"
                                                               for k, f in TABLE_I.items()), *paper])
        for seed, entry in seeds.items():
            for stage in [stage for stage in STAGES if entry[stage]]:  # the stages evaluated
                s, p = entry[stage]["summary"], pronk_stats(entry[stage]["episodes"])
                cols = [f"{s[k]['mean']:.{d}f} ± {s[k]['std']:.{d}f}" for k, d in
                        (("max_height", 3), ("distance", 3), ("landing_force", 0))] + [f"{s['jumps']['mean']:.1f}"]
                cols += [f"{p[k]:.3f}" if p[k] is not None and name.startswith("pronk") else "-"
                         for k in ("travel", "apex_spread")]
                each.append([name, seed, stage[-1], *cols, f"{s['success']['mean']:.0%}"])
            one, two = entry["progress_stage1"], entry["progress_stage2"]
            ppo_only = " (PPO only)" if two and "sim_steps" not in two[-1] else ""  # a stage 2 from before sim_steps
            budget.append([name, seed, *(f"{run_steps(run) / 1e6:.2f} M steps{mark}, "
                                         f"{float(run[-1]['wall_time']) / 60:.1f} min" if run else "-"
                                         for run, mark in ((one, ""), (two, ppo_only)))])
    for task, key in JUMPS:
        s, r = (per_seed(data, f"{task}_{robot}", key) for robot in ("springs", "rigid"))
        gains += [[f"{task} ({key.replace('_', ' ')})", seed, f"{s[seed]:.3f}", f"{r[seed]:.3f}",
                   f"{s[seed] / r[seed] - 1:+.1%}" if r[seed] > 0 else "-"] for seed in sorted(set(s) & set(r))]
        for label, suffix, stage in (("ARS", "", "rand_stage1"), ("ARS+DRL", "", "rand_stage2"),  # Fig. 7, seed 1
                                     ("ARS-r", "_rand", "rand_stage1"), ("ARS+DRL-r", "_rand", "rand_stage2")):
            if rep := ((data.get(f"{task}_springs{suffix}") or {}).get(1) or {}).get(stage):
                rand_reps.append(rep)
                rand.append([task, label, *(TABLE_I[k].format(rep["summary"][k]["mean"])
                                            for k in ("success", "max_height", "distance"))])
    nominal = evaluated([e[k] for seeds in data.values() for e in seeds.values() for k in STAGES])
    lines = ["# Results", *table(
        "Summary: medians over training seeds of stage 2 (the rigid back-flip: stage 1 only); jump in place by its "
        "height, jump forward by its distance, the pronk by its jumps 0.10 m high in 6 s, the back-flip by its "
        "landed flips. Landing force: the paper's in brackets.", "motion | robot | stage 1 | stage 2 | paper | "
        "springs over rigid | landing force | success", summary_rows(data)), *table(
        f"Measured by `evaluate.py` on the policy files in this folder, with observation noise: {nominal}, seeds "
        "that training never uses. Over training seeds: the median and [min, max] of the seeds' episode means. "
        "Paper: Table I, ARS+DRL. Landing force: the peak per foot in contact after a touchdown; hops: the counted "
        "flights after the first.", "motion | stage | seeds | max height [m] | distance [m] | landing force [N] | "
        "hops | success | paper height | paper distance | paper force", motions)]
    lines += table("Each seed (mean ± std over its evaluation episodes; for the pronk also the "
                   "travel per jump and the apex spread of jumps 3+):", "motion | seed | stage | max height [m] | "
                   "distance [m] | landing force [N] | jumps | travel per jump [m] | apex spread [m] | success", each)
    lines += table("Springs over rigid, stage 2, seed by seed:", "task | seed | springs [m] | rigid [m] | gain", gains)
    lines += table(f"Targets, over training seeds {', '.join(map(str, TARGET_SEEDS))} (each seed's figure is the "
                   "mean over its evaluation episodes):", "| target | measured |",
                   ([what, target, shown, "-" if met is None else "met" if met else "**not met**"]
                    for what, target, shown, met in acceptance(data)))
    if rand:
        lines += table(f"Randomised robots (paper Table II ranges, a new robot every episode, {evaluated(rand_reps)}; "
                       "Fig. 7), training seed 1: ARS and ARS+DRL were trained on the nominal robot, ARS-r and "
                       "ARS+DRL-r on randomised ones.", "motion | policy | success | max height [m] | distance [m]",
                       rand)
    lines += table("Training budget (every simulated step, the scoring's and the cloning's too, and the wall time of "
                   "each run on 2 cores: one worker a run, most of them two runs at a time):",
                   "motion | seed | stage 1 | stage 2", budget)
    if chain := chain_table(results_dir):
        lines += table("The chain's time (run_all.sh's own measure, each stage on 2 cores with nothing else running), "
                       "stage by stage for each chain (the seeds it trained): its wall time against the ideal, its "
                       "environment steps / (slots x the policy steps/s of one Go1Env, timed at the chain's start), "
                       "and scaled to a machine where one Go1Env runs "
                       f"{REFERENCE_RATE:,.0f} steps/s:", "stage | wall time | env steps | ideal | wall / ideal | "
                       "scaled | Go1Env [steps/s]", chain)
    return "\n".join(lines) + "\n"


def figures(data):
    """Learning curves, the trunk trajectories of Fig. 5 and the pronk's limit cycle of Fig. 6 -> (name, figure)."""
    for name, seeds in data.items():  # learning curves: each stage's return over environment steps, a line per seed
        fig, titles = Figure(figsize=(9, 3.2)), (f"{name}: stage 1 (ARS, mean of perturbations)", "stage 2 (PPO)")
        for ax, stage, title, ylabel in zip(fig.subplots(1, 2), STAGES, titles, ("sparse return", "episode return")):
            for seed, entry in seeds.items():
                rows = [r for r in entry["progress_" + stage] if r.get("mean_return")]
                ax.plot([float(r["env_steps"]) / 1e6 for r in rows], [float(r["mean_return"]) for r in rows],
                        label=f"seed {seed}")
            ax.set(title=title, xlabel="env steps [M]", ylabel=ylabel)
            ax.legend(fontsize=7)
        yield f"learning_{name}.png", fig
    first = {name: seeds[min(seeds)] for name, seeds in data.items() if seeds}  # each motion's first seed
    for task, _ in JUMPS:  # Fig. 5: the trunk's path in the x-z plane
        curves = [(robot, color, stage, style) for robot, color in (("springs", "tab:orange"), ("rigid", "tab:blue"))
                  for stage, style in zip(STAGES, ("--", "-")) if first.get(f"{task}_{robot}", {}).get(stage)]
        if curves:  # either robot has an evaluation of this task
            ax = Figure(figsize=(6, 3.2)).subplots()
            for robot, color, stage, style in curves:
                traj = np.array(first[f"{task}_{robot}"][stage]["episodes"][0]["trajectory"])
                ax.plot(traj[:, 1], traj[:, 2], style, color=color, label=f"{robot}, stage {stage[-1]}")
            ax.set(title=f"{task}: trunk trajectory (first seed, first episode)", xlabel="x [m]", ylabel="z [m]")
            ax.legend(fontsize=7)
            yield f"trajectory_{task}.png", ax.figure
    rep = first.get("pronk_springs", {}).get("stage2") or first.get("pronk_springs", {}).get("stage1")
    if rep:  # Fig. 6: trunk height and pitch against their rates, one colour per second, converging
        traj, fig = np.array(rep["episodes"][0]["trajectory"]), Figure(figsize=(9, 3.4))
        axes = fig.subplots(1, 2)
        for ax, y, label in zip(axes, (traj[:, 2], traj[:, 3]), ("height z [m]", "pitch [rad]")):
            sc = ax.scatter(y, np.gradient(y, traj[:, 0]), c=traj[:, 0], s=3, cmap="viridis")
            ax.set(xlabel=label, ylabel="rate", title=f"pronk, stage {rep['stage']}, first seed: {label.split()[0]}")
        fig.colorbar(sc, ax=axes, label="t [s]")
        yield "pronk_limit_cycle.png", fig


def main(argv=None):
    parser = argparse.ArgumentParser(description="Write RESULTS.md and figures from a results folder.")
    parser.add_argument("results_dir", nargs="+", help="the results folder (with --better-stage: seed folders)")
    parser.add_argument("--better-stage", action="store_true", help="print each seed folder's more successful policy")
    args = parser.parse_args(argv)
    if args.better_stage:  # stage 2 on a tie (max keeps the first of equals), '' where neither is evaluated
        for folder in args.results_dir:
            rates = {name: ev["summary"]["success"]["mean"] for name in ("stage2", "stage1")
                     if (ev := load(os.path.join(folder, f"eval_{name}.json")))}
            print(os.path.join(folder, f"{max(rates, key=rates.get)}.npz") if rates else "")
        return
    if len(args.results_dir) > 1:
        parser.exit(2, "report.py: error: give one results folder (several seed folders only with --better-stage)\n")
    args.results_dir = args.results_dir[0]
    if not (data := collect(args.results_dir)):
        parser.exit(2, f"report.py: error: {args.results_dir} has no results (*/seed*/eval_stage*.json)\n")
    fig_dir = os.path.join(args.results_dir, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    figs = dict(figures(data))  # name: figure
    for name, fig in figs.items():  # each written whole or not at all
        common.write_file(os.path.join(fig_dir, name), lambda f: fig.savefig(f, dpi=90, bbox_inches="tight"), kept="")
    names = [*figs] + sorted(glob.glob("*.gif", root_dir=fig_dir)) + sorted(glob.glob("*_strip.png", root_dir=fig_dir))
    md = results_md(data, args.results_dir) + "\n## Figures\n\n" + "".join(f"![{n}](figures/{n})\n" for n in names)
    common.write_file(os.path.join(args.results_dir, "RESULTS.md"), lambda f: f.write(md.encode()), kept="")
    print(next(block for block in md.split("\n\n") if block.startswith("| motion | stage |")))  # the side-by-side table
    print(f"wrote {args.results_dir}/RESULTS.md and {len(names)} figures")


if __name__ == "__main__":
    main()
