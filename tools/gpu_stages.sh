#!/usr/bin/env bash
# Later stages of a run on one GPU machine, in one call of at most BUDGET seconds: `symjax
# reproduce --stages STAGES` into RUN, which already holds the dataset and the agent (carried, or
# left on a still-warm machine by tools/gpu_agent.sh). Stages run one at a time and each finished
# one is recorded in RUN/stages.json, so a call cut short keeps the stages it finished and a second
# call resumes. $OUT/stages.tar.gz holds everything of RUN but the dataset and the checkpoints.
#   OUT=/dir PRESET=paper STAGES="tasks fewshot" bash tools/gpu_stages.sh
set -u
source tools/remote_env.sh || exit 1
STAGES=${STAGES:?set STAGES, e.g. "tasks fewshot"}
T0=$(date +%s)
# the archive is written RESERVE seconds before the end, whatever the stages have reached
RESERVE=${RESERVE:-25}
for s in $STAGES; do
  left=$((BUDGET - RESERVE - ($(date +%s) - T0)))
  [ "$left" -gt 10 ] || break
  timeout "$left" python3 -m symjax.cli reproduce --preset "$PRESET" --out "$RUN" --backend cpu \
    --stages "$s" --quiet "$@" >"$OUT/stage_$s.txt" 2>&1
  rc=$?  # before anything else runs: 124 is a stage cut off by the budget
  echo "$(( $(date +%s) - T0 )) s: $s exit $rc" | tee -a "$OUT/log.txt"
done
tar czf "$OUT/stages.tar.gz" --exclude="$RUN/data" --exclude=ckpt --exclude=.symjax.lock "$RUN"
echo "$(( $(date +%s) - T0 )) s: packed $(du -h "$OUT/stages.tar.gz" | cut -f1)" >>"$OUT/log.txt"
