#!/usr/bin/env bash
# Table I and the agent of a preset on one GPU machine, in one call of at most BUDGET seconds:
# the three variants (all seeds of each under vmap) train as three processes sharing the GPU, then
# `symjax reproduce --stages train cnmp` assembles Table I and builds the agent (library + CNMP of
# seed 0 of `ours`). The dataset is collected beforehand and carried (RUN/data, RUN/config.json,
# RUN/stages.json from `symjax reproduce --stages collect`), so both machines hold the same one.
# What comes back is small: $OUT/agent.tar.gz holds the results, metrics, figures and RUN/plan/agent.
#   OUT=/dir PRESET=paper bash tools/gpu_agent.sh
set -u
source tools/remote_env.sh || exit 1
T0=$(date +%s)
left() { echo $((BUDGET - ($(date +%s) - T0))); }
log() { echo "$(( $(date +%s) - T0 )) s: $*" | tee -a "$OUT/log.txt"; }
# the trainers stop RESERVE seconds before the end, so that Table I and the agent can be built
RESERVE=${RESERVE:-100}
# VARIANTS="ours" trains only `ours` (all seeds) and builds its agent with `symjax cnmp` instead
VARIANTS=${VARIANTS:-ours single_stage fully_connected}
# each trainer holds its own folder (a run folder takes one process at a time); the variants are
# moved under RUN/train afterwards, where `reproduce --stages train` finds them finished
for v in $VARIANTS; do
  timeout "$(($(left) - RESERVE))" python3 -m symjax.cli train --preset "$PRESET" --data "$RUN/data" \
    --out "$RUN/train_$v" --variant $v --quiet "$@" >"$OUT/train_$v.txt" 2>&1 &
done
# PAPER_LOSS=1: `ours` once more under the paper's loss alone (no code-usage term, no early stop)
if [ -n "${PAPER_LOSS:-}" ]; then
  timeout "$(left)" python3 -m symjax.cli train --preset "$PRESET" --data "$RUN/data" \
    --out "$RUN/train_paper_loss" --variant ours --train.usage-weight 0 --train.patience 0 \
    --quiet "$@" >"$OUT/train_paper_loss.txt" 2>&1 &
fi
wait
mkdir -p "$RUN/train"
for v in $VARIANTS; do
  if [ -d "$RUN/train_$v/$v" ] && [ ! -e "$RUN/train/$v" ]; then
    mv "$RUN/train_$v/$v" "$RUN/train/$v" && rm -rf "$RUN/train_$v"
  fi
done
log "variants trained"
if [ "$VARIANTS" = "ours single_stage fully_connected" ]; then
  timeout "$(left)" python3 -m symjax.cli reproduce --preset "$PRESET" --out "$RUN" \
    --backend cpu --stages train cnmp --quiet "$@" >"$OUT/reproduce.txt" 2>&1
  log "reproduce train cnmp: exit $?"
else
  timeout "$(left)" python3 -m symjax.cli cnmp --preset "$PRESET" --data "$RUN/data" \
    --train-dir "$RUN/train" --out "$RUN/plan" --backend cpu --quiet "$@" \
    >"$OUT/reproduce.txt" 2>&1
  log "cnmp: exit $?"
fi
tar czf "$OUT/agent.tar.gz" "$RUN"/config.json "$RUN"/stages.json "$RUN"/results.json \
  "$RUN"/train/results.json "$RUN"/train/*/effect_errors.json "$RUN"/train/*/metrics.jsonl \
  "$RUN"/train/figures "$RUN"/plan/agent "$RUN"/plan/cnmp_results.json \
  "$RUN"/plan/agent/cnmp/metrics.jsonl $(ls -d "$RUN"/train_paper_loss/ours/*.json* \
  "$RUN"/train_paper_loss/*.json 2>/dev/null) 2>>"$OUT/log.txt"
log "packed $(du -h "$OUT/agent.tar.gz" | cut -f1)"
