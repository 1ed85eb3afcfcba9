"""What ars.py and ppo.py share: settings and command line, training seeds, run folders, safe files, the worker pool."""
import argparse
import contextlib
import csv
import ctypes
import errno
import itertools
import json
import os
import signal
import sys
from concurrent.futures import ProcessPoolExecutor

import numpy as np

# --- settings: defaults, then the task's recipe, then the command line ----------------------------
RUN = dict(task="jump_in_place", robot="springs", seed=1, obs_noise=True, randomize=False, k_hip=None, k_thigh=None,
           k_calf=None, spring_damping=None, workers=0, out="runs", run_dir="", resume=False, overwrite=False)
HOW_STARTED = ("resume", "overwrite", "workers", "out")  # not recorded with a run; run_dir may change on --resume
HELP = dict(robot="springs | rigid", seed="seeds the whole run", obs_noise="white observation noise (Sec. III-A)",
            randomize="domain randomisation (Table II)", k_hip="[N m/rad] (springs robot; default: springs.py's)",
            k_thigh="[N m/rad]", k_calf="[N m/rad]", spring_damping="[N m s/rad]", workers="rollout processes (0: one "
            "per core)", out="parent of the default run folder", run_dir="default: <out>/<task>_<robot>_stage<n>_seed"
            "<seed>", resume="continue the run folder's run", overwrite="replace the run folder's files")


class OneLineParser(argparse.ArgumentParser):  # errors in one line (the usage block stays for --help)
    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (--help lists the flags)\n")


def set_value(key, text, kind):
    """--set's KEY=VALUE text as the setting's type, or a one-line error."""
    with contextlib.suppress(KeyError, ValueError):  # not true or false; not a number, or not a whole one
        return {"true": True, "false": False}[text.lower()] if kind is bool else kind(text)
    words = {bool: "true or false", int: "a whole number", float: "a number"}
    raise ValueError(f"--set {key} takes {words[kind]}, not {text!r}")


def settings(defaults, recipes, flags, argv=(), description="", help_=None, **given):
    """A run's settings: `defaults`, the task's recipe, argv's `flags` and --set KEY=VALUE,... (the rest), `given`."""
    first = defaults | recipes[defaults["task"]]
    keys = ", ".join(k for k in first if k not in flags)
    parser = OneLineParser(description=description)
    for name in flags:
        value, text = defaults[name], (HELP | dict(task=" | ".join(recipes)) | (help_ or {})).get(name, "")
        text += f" (default: {value})" if value not in (None, "") else ""
        kind = dict(action=argparse.BooleanOptionalAction) if isinstance(value, bool) else dict(
            type=float if value is None else type(value))
        parser.add_argument("--" + name.replace("_", "-"), default=value, help=text, **kind)
    parser.add_argument("--set", default="", metavar="KEY=VALUE,...", help=f"change settings of the task's recipe "
                        f"(RECIPES in the script) for this run, and config.json records them: {keys}")
    if unknown := sorted(set(given) - set(first)):  # config(...) called from code
        raise ValueError(f"unknown setting {unknown[0]!r}; the settings are {', '.join(first)}")
    args = vars(parser.parse_args(argv)) | given
    for item in filter(None, args.pop("set").split(",")):
        key, _, text = (s.strip() for s in item.partition("="))
        if key in flags:
            raise ValueError(f"--set {key}: {key} is a flag of its own, --{key.replace('_', '-')}")
        if key not in first or not text:
            raise ValueError(f"--set takes KEY=VALUE with KEY a recipe setting ({keys}), not {item!r}")
        args[key] = set_value(key, text, type(first[key]))  # every task's recipe has the same types
    if args["task"] not in recipes:
        raise ValueError(f"unknown task {args['task']!r}; choose one of {', '.join(recipes)}")
    return argparse.Namespace(**(defaults | recipes[args["task"]] | args))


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
    """train(the command line's settings), SIGTERM as Ctrl-C (train's `with` closes the pool), one line per error."""
    signal.signal(signal.SIGTERM, signal.default_int_handler)  # raises KeyboardInterrupt
    try:
        train(settings(defaults, recipes, flags, argv, description, help_))
    except (ValueError, RuntimeError, OSError) as e:  # OSError: a file it cannot read or write
        print(f"{script}: error: {str(e).splitlines()[0]}", file=sys.stderr)
        sys.exit(2)
    except KeyboardInterrupt:
        print(f"{script}: interrupted; continue with --resume", file=sys.stderr)
        sys.exit(130)


# --- training seeds: a hash of (run seed, role, index, ...), 64 bits with the top bit set ----------
# evaluate.py's episodes have small seeds (1000-1039, 5000-5099): no training or selection episode replays one.
ROLES = ("ars_train", "ars_select", "ppo_rollout", "ppo_select", "ppo_learner", "ars_init")


def train_seed(seed, role, *index):
    state = np.random.SeedSequence([seed, ROLES.index(role) + 1, *index]).generate_state(1, np.uint64)[0]
    return int(state) | (1 << 63)


# --- files that survive a kill and a full disk ----------------------------------------------------
def write_file(path, write, kept="the last checkpoint is intact"):  # kept: what a full-disk error adds
    """write(f) into path + '.tmp', then rename: a kill leaves the old file or the new one; an error is one line."""
    try:
        with open(path + ".tmp", "wb") as f:
            write(f)
        os.replace(path + ".tmp", path)
    except OSError as e:
        raise RuntimeError(f"no space left on device while writing {path}" + (f"; {kept}" if kept else "")
                           if e.errno == errno.ENOSPC else f"cannot write {path}: {e.strerror}") from None
    finally:  # after a full disk, or a Ctrl-C half way, no temporary file stays behind
        with contextlib.suppress(OSError):
            os.remove(path + ".tmp")


def write_json(path, obj, kept=""):
    write_file(path, lambda f: f.write(json.dumps(obj, indent=1).encode()), kept)


def read_progress(path, key, last):
    """progress.csv's whole rows up to the checkpoint's `last` (a kill can leave one past it)."""
    with contextlib.suppress(FileNotFoundError), open(path) as f:
        return [r for r in csv.DictReader(f) if None not in r.values() and int(r[key]) <= last]
    return []


def write_progress(path, names, rows):
    """progress.csv, the whole table in one safe write: a kill leaves the old table or the new one."""
    lines = [",".join(names)] + [",".join(str(row.get(k, "")) for k in names) for row in rows]
    write_file(path, lambda f: f.write("".join(line + "\n" for line in lines).encode()))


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
    """Ready the run folder (--run-dir or <out>/<task>_<robot>_stage<n>_seed<seed>) -> (it, its config: cfg less
    HOW_STARTED, plus extra; resuming?). An existing run needs --resume (same settings) or --overwrite (our files)."""
    run_dir = cfg.run_dir or os.path.join(cfg.out, f"{cfg.task}_{cfg.robot}_stage{stage}_seed{cfg.seed}")
    config = {k: v for k, v in vars(cfg).items() if k not in HOW_STARTED} | dict(run_dir=run_dir, stage=stage) | extra
    if os.path.isfile(run_dir):
        raise ValueError(f"run folder {run_dir} is a file")
    if resuming := cfg.resume and os.path.isfile(os.path.join(run_dir, checkpoint)):
        with open(os.path.join(run_dir, "config.json")) as f:
            saved = json.load(f) | dict(run_dir=run_dir)  # the folder may have moved
        if key := next((k for k, v in config.items() if saved.get(k) != v), None):
            raise ValueError(f"--resume: the run in {run_dir} has {key}={saved.get(key)!r}, not {config[key]!r}")
    elif not cfg.resume and os.path.isdir(run_dir) and os.listdir(run_dir) and not cfg.overwrite:
        raise ValueError(f"run folder {run_dir} exists; pass --resume to continue it or --overwrite to replace it")
    if not os.path.isdir(run_dir):  # made with out where out is missing
        check_output(cfg.out if not (cfg.run_dir or os.path.isdir(cfg.out)) else run_dir)
        os.makedirs(run_dir)
    if not resuming:  # an OSError here (a read-only run folder) is main()'s one line
        if cfg.resume:
            print(f"{run_dir} has no checkpoint yet: starting from the beginning", flush=True)
        for name in ("config.json", "progress.csv", checkpoint, "policy.npz"):
            with contextlib.suppress(FileNotFoundError):
                os.remove(os.path.join(run_dir, name))
        write_json(os.path.join(run_dir, "config.json"), config)
    return run_dir, config, resuming


# --- the worker pool ------------------------------------------------------------------------------
def _die_with_parent(parent):
    """A worker ends when its run does, even when the run is SIGKILLed and cannot close the pool: Linux's
    parent-death signal; elsewhere _job's check of the parent's id stops it at its next job."""
    with contextlib.suppress(OSError, AttributeError):  # not Linux: no prctl
        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG = 1
    if os.getppid() != parent:  # the parent died before the signal was armed
        os._exit(1)


def _start(make_env, work, parent):  # in each worker process: its world and the work function
    global _env, _work, _parent
    _die_with_parent(parent)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C stops the main process, which closes the pool
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    _env, _work, _parent = make_env(), work, parent


def _job(job):
    if os.getppid() != _parent:  # the run is gone: nobody reads this result
        os._exit(1)
    return _work(_env, job)


class WorkerPool(ProcessPoolExecutor):
    """n processes (0: one per core), each with its own world make_env(). run(jobs) answers each with work(env, job),
    n in flight, in job order (the same for any number of workers), or with enough(results) the shortest prefix for
    which it holds (jobs: endless); a worker's error, or its death (BrokenProcessPool), stops it. `with` closes it."""

    def __init__(self, n, make_env, work):
        self.n = n or os.cpu_count() or 1
        super().__init__(self.n, initializer=_start, initargs=(make_env, work, os.getpid()))

    def run(self, jobs, enough=None):
        jobs, results, flying = iter(jobs), [], []
        while not (enough and results and enough(results)):
            flying += [self.submit(_job, job) for job in itertools.islice(jobs, self.n - len(flying))]
            if not flying:
                break
            results.append(flying.pop(0).result())  # the oldest job's
        return results  # the jobs still in flight run on; their results are dropped
