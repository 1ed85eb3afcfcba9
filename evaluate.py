"""Evaluate a policy file of either stage: episode metrics and a JSON report (see evaluate()), a GIF, a live view,
or groups of files compared over training seeds. The metrics (Table I's, Sec. IV) are defined in go1_env.py.

    python evaluate.py results/jump_in_place_springs/seed1/stage2.npz --episodes 20 --seed 1000 --json e.json
    python evaluate.py results/jump_in_place_springs/seed1/stage2.npz --gif jump.gif   # or --gui: live
    python evaluate.py --compare A1,A2,A3 B1,B2,B3    # two settings, three training seeds each
"""
import contextlib
import json
import os
import sys
import time

import numpy as np

import common
import go1_env

SUMMARY_METRICS = ("max_height", "distance", "landing_force", "rotation", "jumps", "hops", "success", "return")
COMPARED = (("max_height", " [m]", 3), ("distance", " [m]", 3), ("landing_force", " [N]", 0), ("jumps", "", 1),
            ("success", "", 2))
GIF_FPS, GIF_SIZE = 25, (320, 240)
TRAJECTORIES = 5  # the first episodes of a report keep their trajectory (the figures draw the first): files stay small


def spread(values, shown):
    """'median [min, max]' of values, each shown by shown(v); the median alone for one value."""
    v = sorted(values)
    return shown(float(np.median(v))) + (f" [{shown(v[0])}, {shown(v[-1])}]" if len(v) > 1 else "")


def policy_env(path, springs=None, **kw):
    """-> (meta, env, controller) of a policy file, on the robot it was trained on with the flags `springs` on top."""
    arrays, meta = go1_env.load_policy(path)
    params = go1_env.trained_springs(path, meta, springs or {})
    stage, until_landing = meta["stage"], bool(meta["config"].get("h_until_landing"))
    env = go1_env.Go1Env(meta["task"], springs=params is not None, spring_params=params, flight_flag=stage == 2,
                         reward_stage=stage, h_until_landing=stage == 2 and until_landing,
                         reward_c=meta["config"].get("rewards"), **kw)  # the return: its recorded rewards, or today's
    return meta, env, go1_env.policy_controller(arrays, meta, env)


def evaluate(path, episodes=20, seed=1000, randomize=False, springs=None):
    """Episodes with observation noise as in training, on seeds seed, seed+1, ... (never training's) -> the JSON
    report: {"task", ..., "episodes": [metrics (+ "trajectory": rows (t, x, z, pitch) at 100 Hz, in the first
    TRAJECTORIES)], "summary"}."""
    meta, env, controller = policy_env(path, springs, randomize=randomize)
    eps = []
    for i in range(episodes):
        total, info, traj = go1_env.run_episode(env, controller, seed=seed + i, record=i < TRAJECTORIES)
        drawn = {"randomization": info["randomization"]} if info.get("randomization") else {}  # the random robot
        kept = {"trajectory": [[round(v, 5) for v in row] for row in traj]} if i < TRAJECTORIES else {}
        eps.append(info["metrics"] | {"return": total, "reason": info["reason"]} | kept | drawn)
    env.close()
    values = {k: [float(e[k]) for e in eps] for k in SUMMARY_METRICS}
    summary = {k: {"mean": float(np.mean(v)), "std": float(np.std(v))} for k, v in values.items()}
    springs_used = go1_env.robot_config(env.spring_params if env.springs_on else None)
    return {"task": meta["task"], "robot": meta["robot"], "stage": meta["stage"], "policy": path, "seed": seed,
            "randomize": randomize, "spring_params": springs_used, "episodes": eps, "summary": summary}


def compare(groups, episodes=20, seed=1000, labels=None, **kw):
    """Groups of policy files, a setting each on one file per training seed -> (lines: each group's median [min, max]
    of the files' episode means, then each later group's paired difference from the first; the summaries; labels)."""
    if len(groups) < 2 or any(not g for g in groups):
        raise ValueError("--compare needs two or more groups of policy files, each a comma-separated list")
    if any(len(g) != len(groups[0]) for g in groups):
        raise ValueError(f"the groups have {', '.join(str(len(g)) for g in groups)} files: a paired difference "
                         "needs one file per training seed in each")
    labels = labels or [f"group {i + 1}" for i in range(len(groups))]
    if len(labels) != len(groups):
        raise ValueError(f"--labels names {len(labels)} groups, --compare gives {len(groups)}")
    means = [[evaluate(path, episodes, seed, **kw)["summary"] for path in group] for group in groups]
    tables = [np.array([[m[k]["mean"] for k, _, _ in COMPARED] for m in group]) for group in means]  # files x metrics
    rows = [(f"{label} ({len(t)})", t) for label, t in zip(labels, tables)]
    rows += [(f"{label} - {labels[0]}", t - tables[0]) for label, t in zip(labels[1:], tables[1:])]  # files paired
    cells = [("", [k.replace("_", " ") + unit for k, unit, _ in COMPARED])] + [  # a header, then the rows
        (label, [spread(v, f"{{:+.{d}f}}".format) for v, (_, _, d) in zip(t.T, COMPARED)]) for label, t in rows]
    width = max(len(label) for label in labels) * 2 + 4  # "B - A" fits
    return [f"{label:{width}s}" + "".join(f"{c:>26s}" for c in row) for label, row in cells], means, labels


def plot_compare(path, labels, means):
    """Each compared metric over the groups: a dot per policy file (training seed), a line through the medians."""
    from matplotlib.figure import Figure
    fig = Figure(figsize=(3.2 * len(COMPARED), 3))
    for ax, (key, unit, _) in zip(fig.subplots(1, len(COMPARED)), COMPARED):
        values = np.array([[m[key]["mean"] for m in group] for group in means])  # groups x files
        ax.plot(np.repeat(range(len(values)), values.shape[1]), values.ravel(), "o", color="tab:blue", alpha=0.6)
        ax.plot(range(len(values)), np.median(values, axis=1), "-", color="tab:orange", label="median")
        ax.set(xticks=range(len(labels)), title=key.replace("_", " ") + unit)
        ax.set_xticklabels(labels, fontsize=7)
    fig.axes[0].legend(fontsize=7)
    common.write_file(path, lambda f: fig.savefig(f, dpi=90, bbox_inches="tight"), kept="")


def render_gif(path, policy_path, seed=1000, springs=None):
    """One episode rendered headless (PyBullet's CPU renderer) to a GIF, and beside it <name>_strip.png, six
    snapshots of its first 1.6 s (as the paper's Figs. 1-2)."""
    from PIL import Image
    _, env, controller = policy_env(policy_path, springs)
    p, (width, height), frames = env.p, GIF_SIZE, []
    every = max(1, int(round(1.0 / (GIF_FPS * go1_env.POLICY_DT))))
    proj = p.computeProjectionMatrixFOV(fov=50, aspect=width / height, nearVal=0.05, farVal=10.0)

    def snap(info):
        if env.t % every == 0:
            view = p.computeViewMatrixFromYawPitchRoll(cameraTargetPosition=[info["pos"][0], 0, 0.45], distance=1.7,
                                                       yaw=0, pitch=-8, roll=0, upAxisIndex=2)
            img = p.getCameraImage(width, height, view, proj, renderer=go1_env.pybullet.ER_TINY_RENDERER)[2]
            frames.append(Image.fromarray(np.reshape(np.asarray(img, dtype=np.uint8), (height, width, 4))[:, :, :3]))
    go1_env.run_episode(env, controller, seed=seed, on_step=snap)
    env.close()
    common.write_file(path, lambda f: frames[0].save(f, format="GIF", save_all=True, append_images=frames[1:],
                                                     duration=int(1000 / GIF_FPS), loop=0), kept="")
    six = np.linspace(0, min(len(frames) - 1, int(1.6 * GIF_FPS)), 6)
    sheet = Image.fromarray(np.hstack([np.asarray(frames[int(k)]) for k in six]))
    strip = os.path.splitext(path)[0] + "_strip.png"
    common.write_file(strip, lambda f: sheet.save(f, format="PNG"), kept="")
    return f"{path} ({len(frames)} frames) and {strip}"


def watch(policy_path, seed=1000, springs=None):
    """Episodes (seeds seed, seed+1, ...) in the PyBullet window in real time until it is closed or Ctrl-C."""
    if sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
        raise RuntimeError("--gui needs a display (DISPLAY is not set); without one, use --gif instead")
    _, env, controller = policy_env(policy_path, springs, render=True)
    (p := env.p).configureDebugVisualizer(p.COV_ENABLE_GUI, 0)

    def follow(info):  # a closed window: the next call raises pybullet.error
        p.resetDebugVisualizerCamera(cameraDistance=1.8, cameraYaw=20, cameraPitch=-12,
                                     cameraTargetPosition=[info["pos"][0], 0, max(info["pos"][2], 0.3)])
        time.sleep(max(0.0, start + env.t * go1_env.POLICY_DT - time.time()))  # real time
    with contextlib.suppress(KeyboardInterrupt, go1_env.pybullet.error):  # Ctrl-C, or the window was closed
        while True:
            start = time.time()
            m = go1_env.run_episode(env, controller, seed=seed, on_step=follow)[1]["metrics"]
            print(f"episode seed {seed}: height {m['max_height']:.3f} m, distance {m['distance']:+.3f} m, "
                  f"success {bool(m['success'])}", flush=True)
            seed += 1
    env.close()


def run(args):
    kw = dict(randomize=args.randomize, springs={flag: getattr(args, flag) for flag in go1_env.SPRING_FLAGS})
    if args.episodes <= 0:
        raise ValueError(f"--episodes must be positive, got {args.episodes}")
    if not args.compare and not args.policy:
        raise ValueError("give a policy file (or --compare GROUP GROUP ...)")
    if not args.compare and (args.labels or args.plot):
        raise ValueError("--labels and --plot come with --compare")
    for path in filter(None, (args.json, args.plot) if args.compare else (args.json, args.gif)):
        common.check_output(path)  # before the episodes run
    if args.compare:
        groups = [[p for p in g.split(",") if p] for g in args.compare]
        lines, means, labels = compare(groups, args.episodes, args.seed, args.labels and args.labels.split(","), **kw)
        print(f"{args.episodes} episodes per file from seed {args.seed}; median [min, max] over files")
        print("\n".join(lines))
        if args.json:
            common.write_json(args.json, {"episodes": args.episodes, "seed": args.seed, "randomize": args.randomize,
                                          "groups": [{"label": lb, "files": g, "summaries": m}
                                                     for lb, g, m in zip(labels, groups, means)]})
        if args.plot:
            plot_compare(args.plot, labels, means)
        return
    if args.gui:
        return watch(args.policy, seed=args.seed, springs=kw["springs"])
    if args.gif:
        return print("wrote", render_gif(args.gif, args.policy, seed=args.seed, springs=kw["springs"]))
    report = evaluate(args.policy, args.episodes, args.seed, **kw)
    s, standing = report["summary"], go1_env.STANDING_Z[report["robot"]]
    print(f"{report['task']} / {report['robot']} / stage {report['stage']}: {len(report['episodes'])} episodes\n"
          f"max_height: trunk height [m] (standing {standing:.2f} m); distance: take-off to touchdown [m] (pronk: "
          "all); jumps: flights >= 50 ms rising 2 cm; success: no fall, upright, a jump (or flip); std: over episodes")
    print("\n".join([f"{'metric':15s} {'mean':>10s} {'std':>10s}"]
                    + [f"{k:15s} {s[k]['mean']:10.3f} {s[k]['std']:10.3f}" for k in SUMMARY_METRICS]))
    if args.json:
        common.write_file(args.json, lambda f: f.write(json.dumps(report).encode()), kept="")
        print(f"wrote {args.json}")


def main(argv=None):
    parser = common.OneLineParser(description="Evaluate a policy file of stage 1 or 2 (stage1.npz, stage2.npz).")
    parser.add_argument("policy", nargs="?", help="policy file")
    parser.add_argument("--compare", nargs="+", metavar="A,B,...", help="groups of policy files (comma-separated, "
                        "one per training seed): medians over each group and the paired differences from the first")
    parser.add_argument("--labels", default="", help="with --compare: the groups' names, comma-separated")
    parser.add_argument("--plot", default="", help="with --compare: a PNG of each metric over the groups")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--seed", type=int, default=1000, help="first evaluation seed")
    parser.add_argument("--json", default="", help="write the report here")
    parser.add_argument("--randomize", action="store_true", help="a randomised robot every episode (Table II)")
    parser.add_argument("--gif", default="", help="one episode to this GIF, six snapshots to <name>_strip.png")
    parser.add_argument("--gui", action="store_true", help="live in PyBullet's window, looping until closed or Ctrl-C")
    for flag in go1_env.SPRING_FLAGS:
        parser.add_argument("--" + flag.replace("_", "-"), type=float, help="this spring constant, not the file's")
    args = parser.parse_args(argv)
    try:
        run(args)
    except (ValueError, RuntimeError) as e:
        parser.exit(2, f"evaluate.py: error: {str(e).splitlines()[0]}\n")


if __name__ == "__main__":
    main()
