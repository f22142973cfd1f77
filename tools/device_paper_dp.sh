#!/usr/bin/env bash
# Paper-preset Diffusion Policy for one GPU machine, in one call: train (the 1 GB model and its
# 4 GB optimizer state cannot leave the machine), then Task 1 / Task 2 on the Table II objects and
# the Table III novel objects. The results are copied to $OUT as they are written (every object),
# so a call cut short still returns the objects it finished.
#
# Run (device machine, repo root, wheels in .whl_train, dataset in data/paper):
#   OUT=/some/dir EPOCHS=120 bash experiments/device_paper_dp.sh
# PRESET=debug NO_WHEELS=1 runs the same script end to end on this CPU (a dry run).
set -u
OUT=${OUT:?set OUT}
PRESET=${PRESET:-paper}
EPOCHS=${EPOCHS:-120}
SAMPLER=${SAMPLER:-ddim}
STEPS=${STEPS:-16}
BUDGET=${BUDGET:-560}  # seconds for the whole run
RUN=runs/$PRESET/dp_device
source experiments/device_env.sh
mkdir -p "$RUN"
( while sleep 10; do
    for f in "$RUN/results.json" "$RUN/dp/metrics.jsonl" "$RUN/dp/config.json"; do
      [ -f "$f" ] && cp "$f" "$OUT/" 2>/dev/null
    done
  done ) &
copier=$!
T0=$(date +%s)
timeout "$BUDGET" python3 -m symjax.cli baseline dp --preset "$PRESET" --data "data/$PRESET" \
  --out "$RUN" --backend cpu --quiet --dp.epochs "$EPOCHS" --dp.checkpoint-every "$EPOCHS" \
  --dp.sampler "$SAMPLER" --dp.inference-steps "$STEPS" \
  --objects torus t_block cylinder u_block wide_block >"$OUT/dp.txt" 2>&1
echo "exit $? after $(( $(date +%s) - T0 )) s" >>"$OUT/log.txt"
kill "$copier"
for f in "$RUN/results.json" "$RUN/dp/metrics.jsonl" "$RUN/dp/config.json"; do
  [ -f "$f" ] && cp "$f" "$OUT/"
done
nvidia-smi --query-gpu=name --format=csv,noheader >>"$OUT/log.txt" 2>&1
