#!/usr/bin/env bash
# The lab notebook: every training and evaluation command of this repository, in order.
#
#   bash run_all.sh                      # the full chain (hours on a 2-core machine)
#   SMOKE=1 bash run_all.sh              # the same chain with tiny budgets (a few minutes)
#   RESULTS_DIR=results bash run_all.sh  # write the final policies over the committed results/
#   STAGES="stage1" bash run_all.sh      # only some sections: stage1 stage2 rand eval report
#   STAGES="stage1 stage2 rand eval report" bash run_all.sh   # also the randomised retraining
#                                        # (paper Sec. IV-E, about 50 min more; not by default)
#
# Training runs go to $RUN (runs/<date>/ by default); the final policy files and evaluation
# reports are copied to $RESULTS_DIR ($RUN/results by default, never the committed results/
# unless asked). A section that finds its output already there skips it, so a killed chain is
# continued by running the same command again with the same RUN.
set -euo pipefail
cd "$(dirname "$0")"

SMOKE=${SMOKE:-0}
RUN=${RUN:-runs/$(date +%Y%m%d_%H%M%S)}
RESULTS_DIR=${RESULTS_DIR:-$RUN/results}
STAGES=${STAGES:-"stage1 stage2 eval report"}
EVAL_EPISODES=20
EVAL_SEED=1000  # evaluation seeds 1000..1019: never used in training
RAND_EPISODES=50
RAND_SEED=5000  # randomised-robot evaluation seeds 5000..5049
if [ "$SMOKE" = "1" ]; then EVAL_EPISODES=1; RAND_EPISODES=1; fi
mkdir -p "$RUN" "$RESULTS_DIR"

# run CMD...: print it, run it, print how long it took
run() {
  echo "+ $*"
  local t0=$SECONDS
  "$@"
  echo "  took $((SECONDS - t0)) s"
}
want() { [[ " $STAGES " == *" $1 "* ]]; }
MOTIONS=${MOTIONS:-all}  # or some of: jump_in_place_springs jump_in_place_rigid ... backflip_rigid
motion() { [ "$MOTIONS" = all ] || [[ " $MOTIONS " == *" ${1%_rand} "* ]]; }  # the _rand runs go with theirs
section_t0=$SECONDS
section_took() {  # section_took NAME: print the wall time of the section that just ended
  echo "== $1 took $((SECONDS - section_t0)) s (the chain so far: $SECONDS s)"
  section_t0=$SECONDS
}

# --- running several at once ---------------------------------------------------------------------
# Training runs, evaluations and renders go to the background, at most $SLOTS at a time (one per
# core), each with its own log; a section waits for its runs before the next one starts.
SLOTS=${SLOTS:-$(nproc)}  # parallel runs: one per core
failed_runs=0
free_slot() {  # wait until fewer than $SLOTS background runs are going
  while [ "$(jobs -rp | wc -l)" -ge "$SLOTS" ]; do wait -n || failed_runs=1; done
}
wait_runs() {  # wait for the background runs; fail if any of them failed
  local pid
  for pid in $(jobs -p); do wait "$pid" || failed_runs=1; done
  [ "$failed_runs" = 0 ] || { echo "a run failed (its log is named above)"; exit 1; }
}
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT  # an interrupted chain takes its runs with it
trap 'exit 130' INT
trap 'exit 143' TERM
logged() {  # logged LOG CMD...: run CMD, its output in LOG; a TERM to this (background) shell stops CMD
  local log=$1; shift
  "$@" > "$log" 2>&1 &
  local child=$!
  trap 'kill $child 2>/dev/null; exit 143' TERM
  wait $child
}

copy() { cp "$1" "$2.tmp" && mv "$2.tmp" "$2" || { rm -f "$2.tmp"; return 1; }; }  # never half a file
# Every run is started with --resume: it continues its run folder from the last checkpoint, or
# starts from the beginning if the folder has none (killed before it, or new). So running the same
# command again, with the same RUN, continues a killed chain wherever it was killed.

# start_run NAME N EXT PREFIX CMD...: run CMD, a stage-N training run into $RUN/NAME/stageN, in the
# background with its log beside it; when it ends, copy its policy.EXT, progress.csv and config.json
# to $RESULTS_DIR/NAME and print the log's last PREFIX line
start_run() {
  local name=$1 n=$2 ext=$3 prefix=$4; shift 4
  local dir="$RUN/$name/stage$n" log="$RUN/$name/stage$n.log"
  mkdir -p "$RUN/$name"
  echo "+ $* > $log &"
  (
    t0=$SECONDS
    logged "$log" "$@" || { echo "! $name: stage $n failed, see $log"; tail -n 3 "$log"; exit 1; }
    mkdir -p "$RESULTS_DIR/$name"
    copy "$dir/progress.csv" "$RESULTS_DIR/$name/stage${n}_progress.csv"
    copy "$dir/config.json" "$RESULTS_DIR/$name/stage${n}_config.json"
    copy "$dir/policy.$ext" "$RESULTS_DIR/$name/stage$n.$ext"  # last: its presence marks the run done
    echo "  $name stage $n took $((SECONDS - t0)) s: $(grep "^$prefix" "$log" | tail -n 1)"
  ) &
}

# --- stage 1: ARS from the sparse reward (ars.py) -----------------------------------------------
# Every setting comes from the task's recipe (RECIPES in ars.py and ppo.py): a line names the task,
# the robot and the seed, nothing else. One worker per run, $SLOTS runs at a time: a run is the
# same for any number of workers, and one-worker runs keep every core busy.
SEED=1
smoke1() { if [ "$SMOKE" = "1" ]; then echo "--max-env-steps 600"; fi; }
smoke2() {
  if [ "$SMOKE" = "1" ]; then
    echo "--bc-steps 400 --bc-rounds 2 --imitation-steps 512 --finetune-steps 1024 --rollout-steps 512"
    echo "--select-episodes 1"
  fi
}
stage1_as() {  # stage1_as NAME TASK ROBOT [flags]: results in $RESULTS_DIR/NAME
  local name=$1 task=$2 robot=$3; shift 3
  motion "$name" || return 0
  if [ -f "$RESULTS_DIR/$name/stage1.npz" ]; then
    echo "= $RESULTS_DIR/$name/stage1.npz exists, skipping"; return; fi
  free_slot
  start_run "$name" 1 npz search python ars.py --task "$task" --robot "$robot" --seed "$SEED" --workers 1 \
    --run-dir "$RUN/$name/stage1" --resume $(smoke1) "$@"
}
stage1() { stage1_as "${1}_${2}" "$@"; }  # stage1 TASK ROBOT

if want stage1; then
  stage1 pronk springs  # the longest first
  stage1 jump_forward springs
  stage1 jump_forward rigid
  stage1 jump_in_place springs
  stage1 jump_in_place rigid
  stage1 backflip springs
  stage1 backflip rigid  # the paper found it hardly possible: stage 1 only, as the comparison
  # policy class, paper Fig. 6: the jump-in-place recipe over a 64-tanh hidden layer
  mlp_dir="$RUN/jump_in_place_springs/stage1_mlp"
  if motion jump_in_place_springs && [ ! -f "$RESULTS_DIR/jump_in_place_springs/stage1_mlp_progress.csv" ]; then
    free_slot
    cmd=(python ars.py --task jump_in_place --robot springs --policy mlp --seed "$SEED" --workers 1
         --run-dir "$mlp_dir" --resume $(smoke1))
    mkdir -p "$RUN/jump_in_place_springs"
    echo "+ ${cmd[*]} > $mlp_dir.log &"
    (
      logged "$mlp_dir.log" "${cmd[@]}" || { echo "! the MLP run failed, see $mlp_dir.log"; exit 1; }
      mkdir -p "$RESULTS_DIR/jump_in_place_springs"
      copy "$mlp_dir/progress.csv" "$RESULTS_DIR/jump_in_place_springs/stage1_mlp_progress.csv"
      echo "  the MLP run: $(grep '^search' "$mlp_dir.log" | tail -n 1)"
    ) &
  fi
  wait_runs
  section_took stage1
fi

# --- stage 2: PPO warm-started from the stage-1 file (ppo.py) --------------------------------------
stage2_as() {  # stage2_as NAME TASK ROBOT [flags]: from $RESULTS_DIR/NAME/stage1.npz
  local name=$1 task=$2 robot=$3; shift 3
  motion "$name" || return 0
  if [ -f "$RESULTS_DIR/$name/stage2.pt" ]; then
    echo "= $RESULTS_DIR/$name/stage2.pt exists, skipping"; return; fi
  free_slot
  start_run "$name" 2 pt upd python ppo.py --task "$task" --robot "$robot" --init "$RESULTS_DIR/$name/stage1.npz" \
    --seed "$SEED" --workers 1 --run-dir "$RUN/$name/stage2" --resume $(smoke2) "$@"
}
stage2() { stage2_as "${1}_${2}" "$@"; }  # stage2 TASK ROBOT

if want stage2; then
  stage2 jump_forward springs  # the longest first
  stage2 jump_forward rigid
  stage2 jump_in_place springs
  stage2 jump_in_place rigid
  stage2 pronk springs
  stage2 backflip springs
  wait_runs
  section_took stage2
fi

# --- domain randomisation (paper Sec. IV-E, Table II): the task's recipe on random robots --------
if want rand; then
  stage1_as jump_in_place_springs_rand jump_in_place springs --randomize
  stage1_as jump_forward_springs_rand jump_forward springs --randomize
  wait_runs
  stage2_as jump_in_place_springs_rand jump_in_place springs --randomize
  stage2_as jump_forward_springs_rand jump_forward springs --randomize
  wait_runs
  section_took rand
fi

# --- evaluation: 20 noisy episodes on unseen seeds (evaluate.py) ----------------------------------
in_slot() {  # in_slot LOG CMD...: run CMD in the background once a slot is free; print its output
  local log=$1; shift
  free_slot
  echo "+ $* > $log &"
  ( logged "$log" "$@" || { echo "! failed: $*"; tail -n 3 "$log"; exit 1; }; cat "$log" ) &
}
if want eval; then
  mkdir -p "$RUN/eval"
  for f in "$RESULTS_DIR"/*/stage1.npz "$RESULTS_DIR"/*/stage2.pt; do
    [ -f "$f" ] || continue
    name=$(basename "$f"); name=${name%.*}; motion=$(basename "$(dirname "$f")")
    in_slot "$RUN/eval/${motion}_$name.log" python evaluate.py "$f" --episodes "$EVAL_EPISODES" \
      --seed "$EVAL_SEED" --json "$(dirname "$f")/eval_${name}.json"
  done
  # paper Fig. 7: the springs jumps, nominal and randomised training, on 50 randomised robots
  for f in "$RESULTS_DIR"/jump_*_springs*/stage1.npz "$RESULTS_DIR"/jump_*_springs*/stage2.pt; do
    [ -f "$f" ] || continue
    name=$(basename "$f"); name=${name%.*}; motion=$(basename "$(dirname "$f")")
    in_slot "$RUN/eval/${motion}_${name}_rand.log" python evaluate.py "$f" --randomize \
      --episodes "$RAND_EPISODES" --seed "$RAND_SEED" --json "$(dirname "$f")/eval_${name}_rand.json"
  done
  wait_runs
  section_took eval
fi
# --- report: RESULTS.md, figures, a GIF and a snapshot strip per motion (report.py, evaluate.py) -----
if want report; then
  mkdir -p "$RUN/eval" "$RESULTS_DIR/figures"
  for d in "$RESULTS_DIR"/*/; do
    name=$(basename "$d")
    [ "$name" = "figures" ] && continue
    # the stage that succeeds more often (stage 2 on a tie)
    f=$(python -c 'import json, os, sys
best, rate = "", -1.0
for name in ("stage2", "stage1"):
    ev = os.path.join(sys.argv[1], f"eval_{name}.json")
    if os.path.isfile(ev):
        r = json.load(open(ev))["summary"]["success"]["mean"]
        if r > rate:
            best, rate = os.path.join(sys.argv[1], name + (".pt" if name == "stage2" else ".npz")), r
print(best)' "$d")
    if [ -n "$f" ]; then
      in_slot "$RUN/eval/${name}_gif.log" python evaluate.py "$f" --seed "$EVAL_SEED" \
        --gif "$RESULTS_DIR/figures/${name}.gif" --strip "$RESULTS_DIR/figures/${name}_strip.png"
    fi
  done
  wait_runs
  run python report.py "$RESULTS_DIR"
  section_took report
fi
echo "done: $RESULTS_DIR"
