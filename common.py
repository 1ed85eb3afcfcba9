"""What ars.py and ppo.py share and neither is about: settings and the command line, training seeds,
run folders, files that survive a kill or a full disk, and the worker pool. numpy only."""
import argparse
import contextlib
import csv
import errno
import io
import itertools
import json
import multiprocessing as mp
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from types import SimpleNamespace

import numpy as np

# --- settings: defaults, then the task's recipe, then the command line ----------------------------
RUN = dict(task="jump_in_place", robot="springs", seed=1, obs_noise=True, randomize=False, k_hip=None, k_thigh=None,
           k_calf=None, spring_damping=None, workers=0, out="runs", run_dir="", resume=False, overwrite=False)
HOW_STARTED = ("resume", "overwrite", "workers", "out")  # not recorded with a run; run_dir may change on --resume
HELP = dict(run_dir="the run folder (default: <out>/<task>_<robot>_stage<n>_seed<seed>)", robot="springs | rigid",
            seed="seeds every episode, direction and weight of the run", randomize="domain randomisation (Table II)",
            obs_noise="white observation noise (Sec. III-A)", k_hip="[N m/rad] spring stiffness (springs robot; "
            "default: springs.py's)", k_thigh="[N m/rad]", k_calf="[N m/rad]", spring_damping="[N m s/rad] c of every "
            "active spring", workers="rollout processes (0: one per core)", out="parent of the default run folder",
            resume="continue the run folder's run (the same settings)", overwrite="replace the run folder's files")


def settings(defaults, recipes, **given):
    """A run's settings: `defaults`, then the task's entry of `recipes`, then `given`."""
    task = given.get("task", defaults["task"])
    if task not in recipes:
        raise ValueError(f"unknown task {task!r}; choose one of {', '.join(recipes)}")
    s = defaults | recipes[task]
    if unknown := sorted(set(given) - set(s)):
        raise ValueError(f"unknown setting {unknown[0]!r}; the settings are {', '.join(s)}")
    return SimpleNamespace(**(s | given))


class OneLineParser(argparse.ArgumentParser):
    """argparse whose errors are one line (the usage block stays for --help)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (--help lists the flags)\n")


def set_value(key, text, kind):
    """--set's KEY=VALUE text as the setting's type, or a one-line error."""
    if kind is bool:
        if text.lower() in ("true", "false", "1", "0"):
            return text.lower() in ("true", "1")
        raise ValueError(f"--set {key} takes true or false, not {text!r}")
    with contextlib.suppress(ValueError, OverflowError):  # not a number, or int("inf")
        if kind is float or float(text) == int(float(text)):
            return kind(float(text))
    raise ValueError(f"--set {key} takes {'a whole number' if kind is int else 'a number'}, not {text!r}")


def parse_args(argv, description, defaults, recipes, flags, help_=None):
    """The names in `flags` are flags; --set KEY=VALUE,... changes any other setting (the recipe's)."""
    keys = [k for k in defaults | recipes[next(iter(recipes))] if k not in flags]
    values = {k: {t: str((defaults | r)[k]) for t, r in recipes.items()} for k in keys}
    epilog = "settings for --set (the recipe's values): " + "; ".join(
        f"{k}={', '.join(set(v.values()) if len(set(v.values())) == 1 else (f'{t} {x}' for t, x in v.items()))}"
        for k, v in values.items())
    parser = OneLineParser(description=description, epilog=epilog)
    for name in flags:
        value, text = defaults[name], (HELP | dict(task=" | ".join(recipes)) | (help_ or {})).get(name, "")
        text += f" (default: {value})" if value not in (None, "") else ""
        kind = dict(action=argparse.BooleanOptionalAction) if isinstance(value, bool) else dict(
            type=float if value is None else type(value))
        parser.add_argument("--" + name.replace("_", "-"), default=value, help=text, **kind)
    parser.add_argument("--set", default="", metavar="KEY=VALUE,...",
                        help="change settings of the task's recipe for this run (config.json records them)")
    args = vars(parser.parse_args(argv))
    base = vars(settings(defaults, recipes, task=args["task"]))
    for item in filter(None, args.pop("set").split(",")):
        key, _, text = (s.strip() for s in item.partition("="))
        if key in flags:
            raise ValueError(f"--set {key}: {key} is a flag of its own, --{key.replace('_', '-')}")
        if key not in base or not text:
            raise ValueError(f"--set takes KEY=VALUE with KEY a recipe setting ({', '.join(sorted(keys))}), "
                             f"not {item!r}")
        args[key] = set_value(key, text, type(base[key]))
    return settings(defaults, recipes, **args)


def check_settings(cfg, positive, not_negative, rules=()):
    """One sentence for the first setting out of its range, or for the first of the (bad, message) rules that holds."""
    for name in positive + not_negative:
        value = getattr(cfg, name)
        if not (value > 0 or (name in not_negative and value == 0)):
            raise ValueError(f"{name} must be {'positive' if name in positive else 'zero or positive'}, got {value}")
    for bad, message in ((cfg.resume and cfg.overwrite, "choose either --resume or --overwrite, not both"), *rules):
        if bad:
            raise ValueError(message)


def main(script, train, argv, description, defaults, recipes, flags, help_=None):
    """train(the command line's settings), SIGTERM as Ctrl-C (train's `finally` closes the pool), one line per error."""
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # raises KeyboardInterrupt
    try:
        train(parse_args(argv, description, defaults, recipes, flags, help_))
    except (ValueError, RuntimeError) as e:
        print(f"{script}: error: {str(e).splitlines()[0]}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"{script}: interrupted; continue with --resume", file=sys.stderr)
        sys.exit(130)


# --- training seeds: a hash of (run seed, role, index, ...), 64 bits with the top bit set ----------
# evaluate.py's episodes have small seeds (1000-1019, 5000-5049): no training or selection episode replays one.
ROLES = ("ars_train", "ars_eval", "ars_select", "ppo_rollout", "ppo_select", "ppo_learner", "ars_init")


def train_seed(seed, role, *index):
    state = np.random.SeedSequence([seed, ROLES.index(role) + 1, *index]).generate_state(1, np.uint64)[0]
    return int(state) | (1 << 63)


# --- files that survive a kill and a full disk ----------------------------------------------------
KEPT = "the last checkpoint is intact"  # what a learner's full-disk error adds


def write_error(e, path, kept=KEPT):
    if e.errno == errno.ENOSPC:
        return RuntimeError(f"no space left on device while writing {path}" + (f"; {kept}" if kept else ""))
    return RuntimeError(f"cannot write {path}: {e.strerror}")


def write_file(path, write, kept=KEPT):
    """write(f) into path + '.tmp', then rename: a kill leaves the old file or the new one; a failure
    removes the temporary file and becomes one line that names the file."""
    try:
        with open(path + ".tmp", "wb") as f:
            write(f)
        os.replace(path + ".tmp", path)
    except BaseException as e:  # a full disk, or a Ctrl-C half way: no temporary file stays behind
        with contextlib.suppress(OSError):
            os.remove(path + ".tmp")
        if isinstance(e, OSError):
            raise write_error(e, path, kept) from None
        raise


def write_json(path, obj, kept=KEPT):
    write_file(path, lambda f: f.write(json.dumps(obj, indent=1).encode()), kept)


def append_row(path, names, row):
    try:
        with open(path, "a", newline="") as f:
            csv.DictWriter(f, names).writerow(row)
    except OSError as e:
        raise write_error(e, path) from None


def trim_progress(path, names, key, last):
    """Keep the whole rows up to `last` (a kill can leave rows past the checkpoint, or half a row)."""
    rows = []
    if os.path.isfile(path):
        with open(path) as f:
            rows = [r for r in csv.DictReader(f)
                    if r.get(key, "").isdigit() and None not in r.values() and int(r[key]) <= last]
    out = io.StringIO()
    writer = csv.DictWriter(out, names)
    writer.writeheader()
    writer.writerows(rows)
    write_file(path, lambda f: f.write(out.getvalue().encode()))


def check_output(path):
    """An output's path, before any work: its folder exists and is writable, and it is no folder."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        state = "is not a folder" if os.path.exists(folder) else "does not exist"
        raise ValueError(f"cannot write {path}: {folder} {state}")
    if os.path.isdir(path) or not os.access(folder, os.W_OK):
        state = "it is a folder" if os.path.isdir(path) else "the folder is read-only"
        raise ValueError(f"cannot write {path}: {state}")


def start_run(cfg, stage, checkpoint, **extra):
    """The run folder (--run-dir, or <out>/<task>_<robot>_stage<n>_seed<seed>; out is made if its parent exists)
    ready for cfg's run -> (folder, the config it records: cfg but HOW_STARTED, then extra; True if there is a
    checkpoint to resume). --resume continues the run (from the start without a checkpoint) under the same settings;
    else an existing run is refused unless --overwrite, which replaces this script's files and nothing else."""
    run_dir = cfg.run_dir or os.path.join(cfg.out, f"{cfg.task}_{cfg.robot}_stage{stage}_seed{cfg.seed}")
    config = {k: v for k, v in vars(cfg).items() if k not in HOW_STARTED} | dict(run_dir=run_dir, stage=stage) | extra
    if not cfg.run_dir and not os.path.isdir(cfg.out):
        check_output(cfg.out)
        os.makedirs(cfg.out)
    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        raise ValueError(f"run folder {run_dir} is a file")
    if not os.path.isdir(run_dir):
        check_output(run_dir)
    saved_path = os.path.join(run_dir, "config.json")
    if started := cfg.resume and os.path.isfile(saved_path):
        with open(saved_path) as f:
            saved = json.load(f)
        for key, value in config.items():
            if key != "run_dir" and saved.get(key) != value:
                raise ValueError(f"--resume: the run in {run_dir} has {key}={saved.get(key)!r}, not {value!r}")
    elif not cfg.resume and os.path.isdir(run_dir) and os.listdir(run_dir) and not cfg.overwrite:
        raise ValueError(f"run folder {run_dir} exists; pass --resume to continue it or --overwrite to replace it")
    try:
        os.makedirs(run_dir, exist_ok=True)
        if not started:
            for name in ("config.json", "progress.csv", checkpoint, "policy.npz"):
                with contextlib.suppress(FileNotFoundError):
                    os.remove(os.path.join(run_dir, name))
            write_json(saved_path, config, kept="")
    except OSError as e:
        raise write_error(e, run_dir, kept="") from None
    has_checkpoint = cfg.resume and os.path.isfile(os.path.join(run_dir, checkpoint))
    if cfg.resume and not has_checkpoint:
        print(f"{run_dir} has no checkpoint yet: starting from the beginning", flush=True)
    return run_dir, config, has_checkpoint


# --- the worker pool ------------------------------------------------------------------------------
_world = {}  # in a worker process: its world ("env") and the work function


def _start(make_env, work, counter):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the main process, which closes the pool
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    with counter.get_lock():
        index, counter.value = counter.value, counter.value + 1
    _world.update(env=make_env(index), work=work)


def _job(job):
    return _world["work"](_world["env"], job)


class WorkerPool:
    """n processes (0: one per core), each with its own world make_env(index); a job is answered with
    work(env, job). run() keeps n jobs in flight and returns the results in job order, so a run gives the
    same results for any number of workers. A worker that raises or dies stops the run with its error."""

    def __init__(self, n, make_env, work):
        ctx = mp.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        self.n = n or os.cpu_count() or 1
        self.pool = ProcessPoolExecutor(self.n, ctx, _start, (make_env, work, ctx.Value("i", 0)))

    def run(self, jobs, enough=None):
        """jobs: an iterable (endless if enough is given). enough(results) -> True stops handing out jobs;
        the shortest prefix of results for which it holds is returned (the jobs handed out past it dropped)."""
        jobs, results, flying = iter(jobs), [], []
        try:
            while not (enough and results and enough(results)):
                flying += [self.pool.submit(_job, job) for job in itertools.islice(jobs, self.n - len(flying))]
                if not flying:
                    break
                error = flying[0].exception()  # waits for the oldest job
                if error is not None and not isinstance(error, BrokenProcessPool):  # raised in the worker
                    raise RuntimeError(f"a worker failed: {type(error).__name__}: {error}")
                results.append(flying.pop(0).result())
        except BrokenProcessPool:
            raise RuntimeError("a worker died; the run stops") from None
        for f in flying:
            f.cancel()
        return results

    def close(self):
        self.pool.shutdown(cancel_futures=True)
