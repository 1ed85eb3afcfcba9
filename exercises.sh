#!/usr/bin/env bash
# The exercises of EXERCISES.md; `bash run_all.sh exercises` runs them. Each trains its settings on training
# seeds 1-3, with the task's recipe on a smaller budget, then compares them with `evaluate.py --compare` into
# results/exercises/<name>/: compare.json, compare.png and the policies compared (<setting>_seed<k>.npz).
# Variables: EXERCISES (names, default all), SEEDS, SMOKE=1 (tiny budgets, in runs/exercises_smoke), RUN
# (runs/exercises: the same RUN continues a killed run, and a run finished with the same settings is not trained
# again), OUT, SLOTS (runs at a time, one per core).
set -euo pipefail
cd "$(dirname "$0")"
die() { echo "exercises.sh: $*" >&2; exit 2; }
ALL="springs calf_stiffness policy stage1_controller randomised warm_start reward_gaming"
SMOKE=${SMOKE:-0} EXERCISES=${EXERCISES:-$ALL} SEEDS=${SEEDS:-"1 2 3"} SLOTS=${SLOTS:-$(nproc)}
if [ "$SMOKE" = 1 ]; then RUN=${RUN:-runs/exercises_smoke}; OUT=${OUT:-$RUN/results}; fi  # apart from real runs
RUN=${RUN:-runs/exercises} OUT=${OUT:-results/exercises}
for e in $EXERCISES; do [[ " $ALL " == *" $e "* ]] || die "unknown exercise '$e'; choose from: $ALL"; done
for s in $SEEDS; do [[ "$s" =~ ^[1-9][0-9]*$ ]] || die "SEEDS must be positive integers, got '$s'"; done
# the budgets: stage 1 on 0.5 M steps, stage 2 on 0.3 M fine-tuning steps (times: EXERCISES.md, each "Cost")
S1=max_env_steps=500000 S2=finetune_steps=300000 EVAL="--episodes 20 --seed 1000"
if [ "${SMOKE:-0}" = 1 ]; then
  S1=max_env_steps=600,n_directions=2,n_top=1,select_episodes=2 EVAL="--episodes 1 --seed 1000"
  S2=bc_steps=400,bc_rounds=2,finetune_steps=1024,rollout_steps=512,select_episodes=1
fi

jobs=() compares=() needs=() group=() names=() dones=() copies=()  # the runs to train; per exercise its comparison
unset SHARED; declare -A made=()  # a run's arguments -> its folder: a setting that two exercises share is trained once
setting() {  # setting EXERCISE LABEL PYTHON_ARGS...: one setting on every seed (@SEED@ in the arguments: the seed)
  local ex=$1 label=$2 seed dir cmd q key kept from; shift 2
  mkdir -p "$RUN/$ex"
  for seed in $SEEDS; do
    key=$(printf '%q ' "${@//@SEED@/$seed}" --seed "$seed") dir="$RUN/$ex/${label// /_}_seed$seed"
    kept="$OUT/$ex/${label// /_}_seed$seed.npz"  # the policy compared, committed with the comparison
    group+=("$kept") from="$OUT/${SHARED-}_seed$seed.npz"
    # SHARED=EXERCISE/LABEL: that exercise's committed policy, unless EXERCISE runs in this command too
    if [ -n "${SHARED-}" ] && [[ " $EXERCISES " != *" ${SHARED%%/*} "* ]] && [ -f "$from" ]; then
      copies+=("$(printf 'cp %q %q' "$from" "$kept")"); continue; fi
    copies+=("$(printf 'cp %q %q' "${made[$key]-$dir}/policy.npz" "$kept")")
    if [ -n "${made[$key]-}" ]; then dones+=("${made[$key]}/done"); continue; fi
    made[$key]=$dir
    cmd=$(printf '%q ' python "${@//@SEED@/$seed}" --seed "$seed" --workers 1 --run-dir "$dir" --resume)
    dones+=("$dir/done") q=$(printf %q "$dir")
    [ "$(cat "$dir/done" 2>/dev/null)" != "$cmd" ] || continue  # done, with these settings
    jobs+=("rm -f $q/done; $cmd >> $q.log 2>&1 && echo $(printf %q "$cmd") > $q/done || echo '! failed:' $q.log")
  done
  names+=("$label")
}
springs_run() {  # springs_run EXERCISE LABEL: the `springs` exercise's springs setting (the recipe), shared
  SHARED=springs/springs setting "$1" "$2" ars.py --task jump_in_place --robot springs --set $S1
}
compare() {  # compare EXERCISE [evaluate.py flags]: the exercise's settings side by side over the seeds
  local ex=$1 groups=() i n=$(echo $SEEDS | wc -w); shift
  for ((i = 0; i < ${#group[@]}; i += n)); do groups+=("$(IFS=,; echo "${group[*]:i:n}")"); done
  mkdir -p "$OUT/$ex"
  compares+=("$(IFS=';'; echo "${copies[*]}"); $(printf '%q ' python evaluate.py --compare "${groups[@]}" \
    --labels "$(IFS=,; echo "${names[*]}")" $EVAL "$@" --json "$OUT/$ex/compare.json" --plot "$OUT/$ex/compare.png")")
  needs+=("$(printf '%q ' "${dones[@]}")") group=() names=() dones=() copies=()
}
for ex in $EXERCISES; do
  case $ex in
    springs)  # the paper's claim: springs jump higher
      for robot in springs rigid; do setting $ex "$robot" ars.py --task jump_in_place --robot $robot --set $S1; done
      compare $ex ;;
    calf_stiffness)  # the calf spring's k against the jump's height (springs.py: 30 N m/rad)
      setting $ex "k_calf 15" ars.py --task jump_in_place --k-calf 15 --set $S1
      springs_run $ex "k_calf 30"
      setting $ex "k_calf 45" ars.py --task jump_in_place --k-calf 45 --set $S1
      compare $ex ;;
    policy)  # Sec. IV-B: stage 1's linear policy against a network with one hidden layer of 64 tanh units
      springs_run $ex linear
      setting $ex "64 tanh units" ars.py --task jump_in_place --set "$S1,hidden=64"
      compare $ex ;;
    stage1_controller)  # Sec. II-C: the stage-1 policy without its 3 Hz filter, or without the behaviour selector
      springs_run $ex "filter and selector"
      setting $ex "no filter" ars.py --task jump_in_place --set "$S1,low_pass=false"
      setting $ex "no selector" ars.py --task jump_in_place --set "$S1,selector=false"
      compare $ex ;;
    randomised)  # Fig. 7: trained on the nominal robot or on random ones (Table II), both tried on random ones
      springs_run $ex nominal
      setting $ex randomised ars.py --task jump_in_place --randomize --set $S1
      compare $ex --randomize ;;
    warm_start)  # stage 2 with and without the behaviour cloning, from the committed stage-1 files
      init=results/jump_in_place_springs/seed@SEED@/stage1.npz
      setting $ex cloned ppo.py --task jump_in_place --init $init --set $S2
      setting $ex "not cloned" ppo.py --task jump_in_place --init $init --set "$S2,bc_steps=0"
      compare $ex ;;
    reward_gaming)  # jump forward's stage-2 travel paid at every step to the end (Table IV), not once at the landing
      init=results/jump_forward_springs/seed@SEED@/stage1.npz
      setting $ex "at the landing" ppo.py --task jump_forward --init $init --set $S2
      every_step='import ppo, rewards; rewards.STAGE2["jump_forward"].update(d_at_touchdown=False, k_d=1.52e-2)'
      setting $ex "every step" -c "$every_step; ppo.main()" --task jump_forward --init $init --set $S2
      compare $ex ;;
  esac
done
echo "== exercises: $EXERCISES, seeds $SEEDS: ${#jobs[@]} runs to train, $SLOTS at a time (logs: $RUN/<exercise>/)"
if [ ${#jobs[@]} -gt 0 ]; then printf '%s\n' "${jobs[@]}" | xargs -d '\n' -P "$SLOTS" -I{} bash -c {}; fi
all_done() { local f; for f; do [ -f "$f" ] || return 1; done; }
failed=0
for i in "${!compares[@]}"; do  # an exercise whose runs all finished is compared, whatever the others did
  if eval "all_done ${needs[$i]}"; then echo "+ ${compares[$i]}"; eval "${compares[$i]}"
  else echo "! not compared, a run failed: ${compares[$i]##*--json }"; failed=1; fi
done
[ "$failed" = 0 ] || { echo "some exercises were not compared (the failed runs' logs are named above)"; exit 1; }
echo "done: $OUT"
