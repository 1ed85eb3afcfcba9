"""What ars.py and ppo.py share and neither is about: training seeds, run folders, files that
survive a kill or a full disk, the worker pool, and the config-to-flags helper. numpy only.
"""
import argparse
import contextlib
import csv
import errno
import io
import json
import multiprocessing as mp
import os
import signal
import sys
import traceback
from dataclasses import asdict, fields
from multiprocessing.connection import wait

import numpy as np

# --- training seeds -------------------------------------------------------------------------------
# Every seed a training run gives the world is a hash of (run seed, role, index, ...): 64 bits with
# the top bit set. evaluate.py seeds its episodes with small integers (1000-1019, 5000-5049), so no
# training or selection episode can ever replay an evaluation episode's noise or robot.
ROLES = ("ars_train", "ars_eval", "ars_select", "ppo_rollout", "ppo_select", "ppo_learner")


def train_seed(seed, role, *index):
    state = np.random.SeedSequence([seed, ROLES.index(role) + 1, *index]).generate_state(1, np.uint64)[0]
    return int(state) | (1 << 63)


# --- files that survive a kill and a full disk ----------------------------------------------------------
def write_file(path, write, kept="the last checkpoint is intact"):
    """write(f) into path + '.tmp', then rename: a kill leaves the old file or the new one. A
    failure (a full disk) removes the temporary file and becomes one line that names the file."""
    tmp = path + ".tmp"
    try:
        with open(tmp, "wb") as f:
            write(f)
        os.replace(tmp, path)
    except BaseException as e:  # a full disk, or a Ctrl-C half way: no temporary file stays behind
        with contextlib.suppress(OSError):
            os.remove(tmp)
        if isinstance(e, OSError):
            raise write_error(e, path, kept) from None
        raise


def write_error(e, path, kept="the last checkpoint is intact"):
    if e.errno == errno.ENOSPC:
        return RuntimeError(f"no space left on device while writing {path}" + (f"; {kept}" if kept else ""))
    return RuntimeError(f"cannot write {path}: {e.strerror}")


def write_json(path, obj, kept="the last checkpoint is intact"):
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
    write_file(path, lambda f: f.write(_csv_text(names, rows).encode()))


def _csv_text(names, rows):
    out = io.StringIO()
    w = csv.DictWriter(out, names)
    w.writeheader()
    w.writerows(rows)
    return out.getvalue()


# --- run folders ------------------------------------------------------------------------------------------
HOW_STARTED = ("resume", "overwrite", "workers", "out")  # not recorded with a run
NOT_SETTINGS = HOW_STARTED + ("run_dir",)  # may change on --resume
RUN_FILES = ("config.json", "progress.csv", "checkpoint.npz", "checkpoint.pt", "policy.npz", "policy.pt")


def prepare_run_dir(run_dir, config, checkpoint, resume, overwrite):
    """Make run_dir ready for a run of `config` (a dict). -> True if there is a checkpoint to resume.

    --resume continues the run in run_dir; if it was killed before its first checkpoint, or has
    never started, it starts from the beginning. Its settings must be the saved run's: the first
    difference is an error. Without --resume an existing run is refused unless --overwrite, which
    replaces this script's files in the folder and nothing else."""
    if os.path.exists(run_dir) and not os.path.isdir(run_dir):
        raise ValueError(f"run folder {run_dir} is a file")
    saved_path = os.path.join(run_dir, "config.json")
    started = os.path.isfile(saved_path)
    if resume and started:
        with open(saved_path) as f:
            saved = json.load(f)
        for key, value in config.items():
            if key not in NOT_SETTINGS and saved.get(key) != value:
                raise ValueError(f"--resume: the run in {run_dir} has {key}={saved.get(key)!r}, not {value!r}")
    elif not resume and os.path.isdir(run_dir) and os.listdir(run_dir) and not overwrite:
        raise ValueError(f"run folder {run_dir} exists; pass --resume to continue it or --overwrite to replace it")
    try:
        os.makedirs(run_dir, exist_ok=True)
        if not (resume and started):
            for name in RUN_FILES:
                with contextlib.suppress(FileNotFoundError):
                    os.remove(os.path.join(run_dir, name))
            write_json(saved_path, config, kept="")
        has_checkpoint = resume and os.path.isfile(os.path.join(run_dir, checkpoint))
        if resume and not has_checkpoint:
            print(f"{run_dir} has no checkpoint yet: starting from the beginning", flush=True)
    except OSError as e:
        raise write_error(e, run_dir, kept="") from None
    return has_checkpoint


def run_config(cfg, **extra):
    """What a run records of its config dataclass: its settings, without how it was started."""
    return {k: v for k, v in asdict(cfg).items() if k not in HOW_STARTED} | extra


# --- config <-> command line ------------------------------------------------------------------------------
def stop_on_term():
    """SIGTERM ends the script as Ctrl-C does: its `finally` blocks close the worker pool."""
    def interrupt(signum, frame):
        raise KeyboardInterrupt
    signal.signal(signal.SIGTERM, interrupt)


def parse_config(config_class, argv, description):
    """Every field of the config dataclass is a flag; a None default takes the field's type."""
    parser = argparse.ArgumentParser(description=description)
    for f in fields(config_class):
        flag = "--" + f.name.replace("_", "-")
        if isinstance(f.default, bool) or f.type is bool:
            parser.add_argument(flag, action=argparse.BooleanOptionalAction, default=f.default)
        else:
            parser.add_argument(flag, type=f.type if f.default is None else type(f.default), default=f.default)
    return config_class(**vars(parser.parse_args(argv)))


# --- the worker pool ----------------------------------------------------------------------------------------
def _worker(index, conn, make_env, work, parent_ends=()):
    for end in parent_ends:  # inherited by fork: closed, so that the parent's death reaches us as EOF
        end.close()
    env = None
    try:
        env = make_env(index)
        while True:
            msg = conn.recv()
            if msg is None:
                break
            conn.send(("ok", msg[0], work(env, msg[1])))
    except (EOFError, KeyboardInterrupt):
        pass
    except Exception as e:  # report, then die: the parent stops the run with this message
        conn.send(("error", index, f"{type(e).__name__}: {e}\n{traceback.format_exc()}"))
    finally:
        if env is not None:
            env.close()


class WorkerPool:
    """n processes, each with its own world make_env(index); a job is answered with work(env, job).

    run() hands jobs out in order to whichever worker is free and returns the results in job
    order, so a run gives the same results for any number of workers. A worker that dies or
    raises stops the run within seconds, with its index and error."""

    def __init__(self, n, make_env, work):
        fork = sys.platform.startswith("linux")
        ctx = mp.get_context("fork" if fork else "spawn")
        self.procs, self.conns = [], []
        for i in range(n):
            parent, child = ctx.Pipe()
            ends = self.conns + [parent] if fork else ()
            p = ctx.Process(target=_worker, args=(i, child, make_env, work, ends), daemon=True)
            p.start()
            child.close()
            self.procs.append(p)
            self.conns.append(parent)

    def _died(self, i):
        self.procs[i].join(timeout=1.0)
        return RuntimeError(f"worker {i} died (exit code {self.procs[i].exitcode})")

    def run(self, jobs, enough=None):
        """jobs: an iterable (it may be endless if enough is given). enough(results) -> True stops
        handing out jobs; the shortest prefix of results for which it holds is returned."""
        jobs, results, done, busy = iter(jobs), [], {}, {}
        next_id, exhausted, satisfied = 0, False, False

        def hand_out(i):
            nonlocal next_id, exhausted
            job = next(jobs, None)
            if job is None:
                exhausted = True
                return
            try:
                self.conns[i].send((next_id, job))
            except OSError:
                raise self._died(i) from None
            busy[i], next_id = next_id, next_id + 1

        for i in range(len(self.conns)):
            if not exhausted:
                hand_out(i)
        while busy:
            ready = wait([self.conns[i] for i in busy] + [self.procs[i].sentinel for i in busy], timeout=5.0)
            for i in list(busy):
                if self.conns[i] in ready or self.conns[i].poll():
                    try:
                        msg = self.conns[i].recv()
                    except (EOFError, OSError):
                        raise self._died(i) from None
                    if msg[0] == "error":
                        raise RuntimeError(f"worker {msg[1]} failed: {msg[2]}")
                    done[msg[1]] = msg[2]
                    del busy[i]
                    while not satisfied and len(results) in done:
                        results.append(done.pop(len(results)))
                        satisfied = enough is not None and enough(results)
                    if not (satisfied or exhausted):
                        hand_out(i)
                elif not self.procs[i].is_alive():
                    raise self._died(i)
        return results

    def close(self):
        for conn in self.conns:
            with contextlib.suppress(OSError):
                conn.send(None)
        for p in self.procs:
            p.join(timeout=2.0)
            if p.is_alive():
                p.terminate()
