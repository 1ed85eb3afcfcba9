#!/usr/bin/env bash
# The chain: both stages of every motion from the recipes (RECIPES in ars.py and ppo.py), then the
# evaluations and the report. `bash run_all.sh quick` (or QUICK=1): the classroom run, jump in place
# with both robots on smaller budgets; `bash run_all.sh exercises`: exercises.sh. Variables (README):
# SEEDS="1 2 3", MOTIONS (names as in results/), STAGES="stage1 stage2 rand eval report", SMOKE=1 (tiny
# budgets), DRY_RUN=1 (print the training commands only), RUN (runs/<date>_<time> by default), RESULTS_DIR
# ($RUN/results), SLOTS (runs at a time, one per core). The same RUN continues a killed chain.
set -euo pipefail
cd "$(dirname "$0")"
die() { echo "run_all.sh: $*" >&2; exit 2; }
SMOKE=${SMOKE:-0} DRY_RUN=${DRY_RUN:-0} QUICK=${QUICK:-0}
case "${1-}" in quick) QUICK=1 ;; exercises) exec bash exercises.sh ;; "") ;;
  *) die "unknown section '$1'; the sections are quick and exercises (EXERCISES.md)" ;; esac
Q="0 0"  # the classroom run's budgets: stage 1's max_env_steps, stage 2's finetune_steps
[ "$QUICK" != 1 ] || Q="600000 600000" MOTIONS=${MOTIONS:-"jump_in_place_springs jump_in_place_rigid"}
set -f; seeds=(${SEEDS-1}); set +f  # split on spaces, no wildcards
[ ${#seeds[@]} -gt 0 ] || die "SEEDS is empty; give positive integers, e.g. SEEDS=\"1 2 3\""
for s in "${seeds[@]}"; do [[ "$s" =~ ^[1-9][0-9]*$ ]] || die "SEEDS must be positive integers, got '$s'"
  [[ " ${seen-} " != *" $s "* ]] || die "SEEDS names seed $s twice"; seen="${seen-} $s"; done
SEEDS="${seeds[*]}" RUN=${RUN:-runs/$(date +%Y%m%d_%H%M%S)}
RESULTS_DIR=${RESULTS_DIR:-$RUN/results} STAGES=${STAGES:-"stage1 stage2 eval report"} MOTIONS=${MOTIONS:-all}
# the lines: task_robot, the longest first; the rigid back-flip is stage 1 only (the paper: "hardly realized")
LINES1="jump_in_place_springs jump_in_place_rigid pronk_springs jump_forward_springs jump_forward_rigid backflip_springs
  backflip_rigid" LINES2="jump_forward_springs jump_forward_rigid jump_in_place_springs jump_in_place_rigid pronk_springs
  backflip_springs"
for m in $MOTIONS; do
  [[ "$m" = all || " $(echo $LINES1) " == *" ${m%_rand} "* ]] ||
    die "unknown motion '$m' in MOTIONS; choose from: $(echo $LINES1)"
done
# seeds training never uses; the back-flip, a success rate, on 40 episodes
EVAL="--episodes 20 --seed 1000" FLIP="--episodes 40 --seed 1000" RAND="--randomize --episodes 100 --seed 5000"
if [ "$SMOKE" = 1 ]; then EVAL="--episodes 1 --seed 1000" FLIP=$EVAL RAND="--randomize --episodes 1 --seed 5000"; fi
[ "$QUICK" != 1 ] || RAND=""  # the classroom run: the nominal robot only
if [ "$DRY_RUN" != 1 ]; then mkdir -p "$RUN/eval" "$RESULTS_DIR"; fi
for s in $STAGES; do
  [[ " stage1 stage2 rand eval report " == *" $s "* ]] || die "unknown stage '$s'; choose from: stage1 stage2 rand eval report"
done
want() { [[ " $STAGES " == *" $1 "* ]]; }
motion() { [ "$MOTIONS" = all ] || [[ " $MOTIONS " == *" ${1%_rand} "* ]]; }  # _rand goes with its motion
# --- at most $SLOTS runs at a time in the background, each waited for by its pid -----------------------
SLOTS=${SLOTS:-$(nproc)} failed=0 pids=()
# --- the chain times itself: one Go1Env's speed here, then each stage's wall time against its ideal --------
RATE=0
if [ "$DRY_RUN" != 1 ] && [ "$SMOKE" != 1 ]; then
  RATE=$(python -c 'import go1_env; print(round(go1_env.policy_steps_per_second(5.0)))')
  echo "== this machine: one Go1Env runs $RATE policy steps/s; a stage's ideal time: its steps / ($SLOTS x $RATE)"
fi
steps() { python -c 'import sys, report; print(report.simulated_steps(*sys.argv[1:]))' "$RUN" "$RESULTS_DIR"; }
t0=$SECONDS s0=0; [ "$RATE" = 0 ] || s0=$(steps)
took() {  # took STAGE: its wall time, steps simulated and ideal time, printed and added to the results' CHAIN_TIME
  if [ "$RATE" = 0 ]; then echo "== $1 took $((SECONDS - t0)) s (the chain so far: $SECONDS s)"; t0=$SECONDS; return; fi
  local now; now=$(steps)
  python -c 'import sys, report; report.chain_stage(sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4]),
int(sys.argv[5]), sys.argv[6], sys.argv[7])' "$1" $((SECONDS - t0)) $((now - s0)) "$RATE" "$SLOTS" "$RESULTS_DIR" "$SEEDS"
  t0=$SECONDS s0=$now
}
reap() {  # forget the runs that ended; a failed one is remembered
  local p alive=(); for p in "${pids[@]}"; do kill -0 "$p" 2>/dev/null && alive+=("$p") || wait "$p" || failed=1; done
  pids=("${alive[@]}")
}
wait_runs() {
  local p; for p in "${pids[@]}"; do wait "$p" || failed=1; done; pids=()
  [ "$failed" = 0 ] || { echo "a run failed (its log is named above)"; exit 1; }
}
trap 'kill $(jobs -p) 2>/dev/null || true' EXIT  # an interrupted chain takes its runs with it
trap 'exit 130' INT; trap 'exit 143' TERM
after=(true)  # what a run's subshell does once its command succeeded (set before each launch)
launch() {  # launch LOG CMD...: CMD in a free slot, its output in LOG, then "${after[@]}"
  local log=$1; shift
  echo "+ $* > $log &"
  [ "$DRY_RUN" = 1 ] && return
  reap; while [ ${#pids[@]} -ge "$SLOTS" ]; do sleep 0.1; reap; done
  (
    "$@" > "$log" 2>&1 & child=$!
    trap 'kill $child 2>/dev/null; exit 143' TERM
    wait $child || { echo "! failed: $*, see $log"; tail -n 3 "$log"; exit 1; }
    "${after[@]}"
  ) &
  pids+=($!)
  after=(true)
}
copy() { cp "$1" "$2.tmp" && mv "$2.tmp" "$2"; }  # never half a file
finish() {  # finish N RUN_FOLDER OUT LOG: the run's files into the results, the policy last
  copy "$2/progress.csv" "$3/stage$1_progress.csv" && copy "$2/config.json" "$3/stage$1_config.json" &&
    copy "$2/policy.npz" "$3/stage$1.npz" && echo "  $3 stage $1: $(tail -n 1 "$4")"
}
# --- training: `train N MOTION [flags]` runs stage N of a task_robot line for every seed -------------
train() {
  local n=$1 name=$2 line=${2%_rand} seed script=ars.py quick=(--set max_env_steps=${Q% *})
  local set=(--set max_env_steps=600,n_directions=2,n_top=1,select_episodes=2); shift 2
  motion "$name" || return 0
  if [ "$n" = 2 ]; then
    script=ppo.py quick=(--set finetune_steps=${Q#* })
    set=(--set bc_steps=400,bc_rounds=2,finetune_steps=1024,rollout_steps=512,select_episodes=1)
  fi
  [ "$SMOKE" = 1 ] || { [ "$QUICK" = 1 ] && set=("${quick[@]}"); } || set=()
  for seed in $SEEDS; do
    local out="$RESULTS_DIR/$name/seed$seed" dir="$RUN/$name/seed$seed"
    if [ -f "$out/stage$n.npz" ]; then echo "= $out/stage$n.npz exists, skipping"; continue; fi
    local cmd=(python "$script" --task "${line%_*}" --robot "${line##*_}" --seed "$seed")
    if [ "$n" = 2 ]; then cmd+=(--init "$out/stage1.npz"); fi
    [ "$DRY_RUN" = 1 ] || mkdir -p "$dir" "$out"
    after=(finish "$n" "$dir/stage$n" "$out" "$dir/stage$n.log")
    launch "$dir/stage$n.log" "${cmd[@]}" --workers 1 --run-dir "$dir/stage$n" --resume "${set[@]}" "$@"
  done
}
chosen() { local line; for line in "$@"; do if motion "$line"; then echo "$line"; fi; done; }
for n in 1 2; do
  want "stage$n" || continue
  lines=LINES$n chosen=($(chosen ${!lines}))
  echo "== stage$n: ${#chosen[@]} motions x seeds $SEEDS, $SLOTS runs at a time (each run prints its ETA)"
  for line in "${chosen[@]}"; do train "$n" "$line"; done
  wait_runs
  took "stage$n"
done
if want rand; then  # domain randomisation (Sec. IV-F, Table II): the task's recipe on random robots
  for n in 1 2; do for line in jump_in_place_springs jump_forward_springs; do train $n ${line}_rand --randomize; done
    wait_runs; done
  took rand
fi
# --- evaluation: 20 noisy episodes on unseen seeds (the back-flip 40); the springs jumps also on 100 random robots
evaluate() {  # evaluate POLICY JSON [flags]: skipped where the JSON is newer than the policy
  if [ -f "$1" ] && [ ! "$2" -nt "$1" ]; then
    launch "$RUN/eval/$(echo "${2#"$RESULTS_DIR"/}" | tr / _).log" python evaluate.py "$1" --json "$2" "${@:3}"
  fi
}
if want eval; then
  for name in $(ls "$RESULTS_DIR" 2>/dev/null); do for seed in $SEEDS; do for stage in stage1.npz stage2.npz; do
    d="$RESULTS_DIR/$name/seed$seed" && motion "$name" || continue
    if [[ "$name" = backflip_* ]]; then flags=$FLIP; else flags=$EVAL; fi
    evaluate "$d/$stage" "$d/eval_${stage%.*}.json" $flags
    [[ -z "$RAND" || "$name" != jump_*_springs* ]] || evaluate "$d/$stage" "$d/eval_${stage%.*}_rand.json" $RAND
  done; done; done
  wait_runs
  took eval
fi
# --- report: RESULTS.md, figures, and a GIF per motion of its first seed's better stage ------------
if want report; then
  [ "$DRY_RUN" = 1 ] || mkdir -p "$RESULTS_DIR/figures"
  names=() dirs=() files=()
  for name in $(ls "$RESULTS_DIR" 2>/dev/null); do d="$RESULTS_DIR/$name/seed${seeds[0]}"
    if motion "$name" && [ -d "$d" ]; then names+=("$name") dirs+=("$d"); fi; done
  [ ${#dirs[@]} = 0 ] || { better=$(python report.py --better-stage "${dirs[@]}"); mapfile -t files <<< "$better"; }
  for i in "${!files[@]}"; do [ -z "${files[i]}" ] || launch "$RUN/eval/${names[i]}_gif.log" \
    python evaluate.py "${files[i]}" --seed 1000 --gif "$RESULTS_DIR/figures/${names[i]}.gif"; done
  wait_runs
  if [ "$DRY_RUN" != 1 ]; then python report.py "$RESULTS_DIR"; fi
  took report
fi
if [ "$DRY_RUN" = 1 ]; then echo "dry run: nothing was trained or written"; else echo "done: $RESULTS_DIR"; fi
