#!/usr/bin/env bash
# The chain: both stages of every motion from the recipes (RECIPES in ars.py and ppo.py), then the
# evaluations and the report.
#
#   bash run_all.sh                       # training seed 1, every motion
#   SEEDS="1 2 3" bash run_all.sh         # the same chain for each training seed
#   SMOKE=1 bash run_all.sh               # tiny budgets: the whole chain in a few minutes
#   DRY_RUN=1 bash run_all.sh             # print the training commands and run nothing
#   MOTIONS="jump_in_place_springs" ...   # only some motions (names as in results/)
#   STAGES="stage1 stage2 rand eval report" bash run_all.sh   # also the randomised retraining
#   RESULTS_DIR=results bash run_all.sh   # write over the committed results/
#
# Training runs go to $RUN/<motion>/seed<k>/stage<n> (RUN is runs/<date> by default). Policy files,
# configs, progress and evaluations are copied to $RESULTS_DIR/<motion>/seed<k>/ ($RUN/results by
# default). Every run starts with --resume, so the same command with the same RUN continues a killed
# chain where it stopped; a result already in $RESULTS_DIR is not trained again.
set -euo pipefail
cd "$(dirname "$0")"

SMOKE=${SMOKE:-0}
DRY_RUN=${DRY_RUN:-0}
set -f; seeds=(${SEEDS-1}); set +f  # split on spaces, no wildcards
if [ ${#seeds[@]} = 0 ]; then echo "run_all.sh: SEEDS is empty; give positive integers, e.g. SEEDS=\"1 2 3\"" >&2; exit 2; fi
for s in "${seeds[@]}"; do
  [[ "$s" =~ ^[1-9][0-9]*$ ]] || { echo "run_all.sh: SEEDS must be positive integers, got '$s'" >&2; exit 2; }
  [[ " ${seen-} " != *" $s "* ]] || { echo "run_all.sh: SEEDS names seed $s twice" >&2; exit 2; }
  seen="${seen-} $s"
done
SEEDS="${seeds[*]}"
RUN=${RUN:-runs/$(date +%Y%m%d_%H%M%S)}
RESULTS_DIR=${RESULTS_DIR:-$RUN/results}
STAGES=${STAGES:-"stage1 stage2 eval report"}
MOTIONS=${MOTIONS:-all}
ALL_MOTIONS="jump_in_place_springs jump_in_place_rigid jump_forward_springs jump_forward_rigid pronk_springs
  backflip_springs backflip_rigid"
for m in $MOTIONS; do
  [[ "$m" = all || " $(echo $ALL_MOTIONS) " == *" ${m%_rand} "* ]] || {
    echo "run_all.sh: unknown motion '$m' in MOTIONS; choose from: $(echo $ALL_MOTIONS)" >&2; exit 2; }
done
EVAL_EPISODES=20 EVAL_SEED=1000  # evaluation seeds 1000..1019 and 5000..5049: never used in training
RAND_EPISODES=50 RAND_SEED=5000
if [ "$SMOKE" = 1 ]; then EVAL_EPISODES=1 RAND_EPISODES=1; fi
if [ "$DRY_RUN" != 1 ]; then mkdir -p "$RUN" "$RESULTS_DIR"; fi

want() { [[ " $STAGES " == *" $1 "* ]]; }
motion() { [ "$MOTIONS" = all ] || [[ " $MOTIONS " == *" ${1%_rand} "* ]]; }  # _rand goes with its motion
section_t0=$SECONDS
section_took() {
  echo "== $1 took $((SECONDS - section_t0)) s (the chain so far: $SECONDS s)"
  section_t0=$SECONDS
}

# --- at most $SLOTS runs at a time, in the background, each with its log ----------------------------
SLOTS=${SLOTS:-$(nproc)}  # one run per core: a run is the same for any number of workers
failed_runs=0
pids=()  # the background runs; each is waited for by its pid, so that no failure goes unseen
reap() {
  local pid alive=()
  for pid in "${pids[@]}"; do
    if kill -0 "$pid" 2>/dev/null; then alive+=("$pid"); else wait "$pid" || failed_runs=1; fi
  done
  pids=("${alive[@]}")
}
free_slot() { reap; while [ ${#pids[@]} -ge "$SLOTS" ]; do sleep 1; reap; done; }
wait_runs() {
  local pid
  for pid in "${pids[@]}"; do wait "$pid" || failed_runs=1; done
  pids=()
  [ "$failed_runs" = 0 ] || { echo "a run failed (its log is named above)"; exit 1; }
}
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT  # an interrupted chain takes its runs with it
trap 'exit 130' INT
trap 'exit 143' TERM
logged() {  # logged LOG CMD...: CMD's output in LOG; a TERM to this background shell stops CMD
  local log=$1; shift
  "$@" > "$log" 2>&1 &
  local child=$!
  trap 'kill $child 2>/dev/null; exit 143' TERM
  wait $child
}
copy() { cp "$1" "$2.tmp" && mv "$2.tmp" "$2" || { rm -f "$2.tmp"; return 1; }; }  # never half a file
in_slot() {  # in_slot LOG CMD...: CMD in the background once a slot is free; its output printed after
  local log=$1; shift
  echo "+ $* > $log &"
  [ "$DRY_RUN" = 1 ] && return
  free_slot
  ( logged "$log" "$@" || { echo "! failed: $*"; tail -n 3 "$log"; exit 1; }; cat "$log" ) &
  pids+=($!)
}

# --- training: `train N MOTION TASK ROBOT [flags]` runs stage N for every seed in $SEEDS -----------
# A line names the task, the robot and nothing else: every setting comes from the task's recipe.
smoke_flags() {
  [ "$SMOKE" = 1 ] || return 0
  if [ "$1" = 1 ]; then echo "--set max_env_steps=600"
  else echo "--set bc_steps=400,bc_rounds=2,imitation_steps=512,finetune_steps=1024,rollout_steps=512,select_episodes=1"
  fi
}
train() {
  local n=$1 name=$2 task=$3 robot=$4; shift 4
  motion "$name" || return 0
  local seed ext=npz script=ars.py
  if [ "$n" = 2 ]; then ext=pt script=ppo.py; fi
  for seed in $SEEDS; do
    local out="$RESULTS_DIR/$name/seed$seed" dir="$RUN/$name/seed$seed"
    if [ -f "$out/stage$n.$ext" ]; then echo "= $out/stage$n.$ext exists, skipping"; continue; fi
    local cmd=(python "$script" --task "$task" --robot "$robot" --seed "$seed")
    if [ "$n" = 2 ]; then cmd+=(--init "$out/stage1.npz"); fi
    cmd+=(--workers 1 --run-dir "$dir/stage$n" --resume $(smoke_flags "$n") "$@")
    echo "+ ${cmd[*]} > $dir/stage$n.log &"
    [ "$DRY_RUN" = 1 ] && continue
    free_slot
    mkdir -p "$dir" "$out"
    (
      t0=$SECONDS
      logged "$dir/stage$n.log" "${cmd[@]}" || { echo "! $name seed $seed stage $n failed, see $dir/stage$n.log"
                                                tail -n 3 "$dir/stage$n.log"; exit 1; }
      copy "$dir/stage$n/progress.csv" "$out/stage${n}_progress.csv"
      copy "$dir/stage$n/config.json" "$out/stage${n}_config.json"
      copy "$dir/stage$n/policy.$ext" "$out/stage$n.$ext"  # last: its presence marks the run done
      echo "  $name seed $seed stage $n took $((SECONDS - t0)) s: $(tail -n 1 "$dir/stage$n.log")"
    ) &
    pids+=($!)
  done
}

# --- the lines: task_robot; the rigid back-flip is stage 1 only (the paper: "hardly realized") -------
STAGE1_LINES="jump_in_place_springs jump_in_place_rigid pronk_springs jump_forward_springs jump_forward_rigid
  backflip_springs backflip_rigid"  # the longest first
STAGE2_LINES="jump_forward_springs jump_forward_rigid jump_in_place_springs jump_in_place_rigid pronk_springs
  backflip_springs"
minutes() {  # minutes N LINES...: about how long the recipes' budgets of these runs take here
  if [ "$SMOKE" = 1 ] || [ $# -le 1 ]; then echo 0; return; fi
  python -c 'import sys, ars, ppo
slots, seeds, n, lines = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3], sys.argv[4:]
# measured here, two runs at a time: ARS about 1,300 environment steps/s per run, PPO about 950
secs = [ars.RECIPES[t]["max_env_steps"] / 1300 if n == "1" else
        sum(ppo.RECIPES[t][k] for k in ("bc_steps", "imitation_steps", "finetune_steps")) / 950
        for t in (line.rsplit("_", 1)[0] for line in lines)]
print(round(seeds * sum(secs) / min(slots, len(lines) * seeds) / 60))' "$SLOTS" "$(echo $SEEDS | wc -w)" "$@"
}
chosen() { local line; for line in "$@"; do if motion "$line"; then echo "$line"; fi; done; }  # what MOTIONS picks
train_lines() {  # train_lines N LINES...: stage N of every line MOTIONS selects, for every seed
  local n=$1 chosen now later=0 line; shift
  chosen=($(chosen "$@"))
  now=$(minutes "$n" "${chosen[@]}")
  if [ "$n" = 1 ] && want stage2; then later=$(minutes 2 $(chosen $STAGE2_LINES)); fi
  echo "== stage$n: ${#chosen[@]} lines x seeds $SEEDS, about $now min at the recipes' budgets" \
    "(the chain's training: about $((now + later)) min left)"
  for line in "${chosen[@]}"; do train "$n" "$line" "${line%_*}" "${line##*_}"; done
}
if want stage1; then  # ARS from the sparse reward
  train_lines 1 $STAGE1_LINES
  wait_runs
  section_took stage1
fi
if want stage2; then  # PPO warm-started from the stage-1 file
  train_lines 2 $STAGE2_LINES
  wait_runs
  section_took stage2
fi
if want rand; then  # domain randomisation (Sec. IV-F, Table II): the task's recipe on random robots
  for n in 1 2; do
    train "$n" jump_in_place_springs_rand jump_in_place springs --randomize
    train "$n" jump_forward_springs_rand jump_forward springs --randomize
    wait_runs
  done
  section_took rand
fi

# --- evaluation: 20 noisy episodes on unseen seeds; the springs jumps also on 50 random robots -------
evaluate() {  # evaluate POLICY JSON [flags]: skipped where the JSON is newer than the policy
  local f=$1 json=$2; shift 2
  if [ ! -f "$f" ] || [ "$json" -nt "$f" ]; then return 0; fi
  local rel=${json#"$RESULTS_DIR"/}
  local log="$RUN/eval/$(echo "${rel%.json}" | tr / _).log"
  in_slot "$log" python evaluate.py "$f" --json "$json" "$@"
}
if want eval; then
  [ "$DRY_RUN" = 1 ] || mkdir -p "$RUN/eval"
  for name in $(ls "$RESULTS_DIR" 2>/dev/null); do
    motion "$name" || continue
    for seed in $SEEDS; do
      d="$RESULTS_DIR/$name/seed$seed"
      for stage in stage1.npz stage2.pt; do
        evaluate "$d/$stage" "$d/eval_${stage%.*}.json" --episodes "$EVAL_EPISODES" --seed "$EVAL_SEED"
        if [[ "$name" == jump_*_springs* ]]; then
          evaluate "$d/$stage" "$d/eval_${stage%.*}_rand.json" --randomize --episodes "$RAND_EPISODES" \
            --seed "$RAND_SEED"
        fi
      done
    done
  done
  wait_runs
  section_took eval
fi

# --- report: RESULTS.md, figures, and a GIF per motion of its first seed's better stage ------------
if want report; then
  [ "$DRY_RUN" = 1 ] || mkdir -p "$RUN/eval" "$RESULTS_DIR/figures"
  first=${SEEDS%% *}
  for name in $(ls "$RESULTS_DIR" 2>/dev/null); do
    d="$RESULTS_DIR/$name/seed$first"
    if ! motion "$name" || [ ! -d "$d" ]; then continue; fi
    f=$(python report.py --better-stage "$d")
    if [ -n "$f" ]; then
      in_slot "$RUN/eval/${name}_gif.log" python evaluate.py "$f" --seed "$EVAL_SEED" \
        --gif "$RESULTS_DIR/figures/${name}.gif" --strip "$RESULTS_DIR/figures/${name}_strip.png"
    fi
  done
  wait_runs
  if [ "$DRY_RUN" != 1 ]; then python report.py "$RESULTS_DIR"; fi
  section_took report
fi
echo "done: $RESULTS_DIR"
