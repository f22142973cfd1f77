"""Few-shot effect matching, mean-only MSE vs Gaussian NLL with the residual spread, on a saved run.

Run (from the repository root, on a finished run's agent folder and its dataset):
  python experiments/fewshot_matching.py RUN/plan/agent RUN/data out.json --seeds 5 [--save]
For the novel objects and, as a check, the seen ones (each should get its own symbol), over
demonstration seeds 0..seeds-1: the symbol each rule assigns, the seen object it points to, the
margin and its noise. The spread is refitted from the dataset's training rows (the agent's split);
--save writes it into the agent folder, so that an agent saved before it was recorded matches by
the likelihood from then on.
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from symjax.act.agent import SPREAD_FILE, load_agent, training_symbols
from symjax.act.agent_meta import read_agent_meta, seal
from symjax.data.dataset import load_dataset
from symjax.fewshot import (
    MODALITIES,
    demonstrations,
    effect_match,
    nearest_with_symbol,
    replay_errors,
)
from symjax.io import write_json
from symjax.library import support_counts
from symjax.spread import save_spread
from symjax.train.data import make_splits


def per_modality(var: np.ndarray) -> np.ndarray:
    """The spread with each modality's channels sharing their mean variance."""
    out = var.copy()
    for m in MODALITIES:
        out[..., m] = var[..., m].mean(-1, keepdims=True)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("agent")
    ap.add_argument("data")
    ap.add_argument("out")
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--objects", nargs="*")
    ap.add_argument("--save", action="store_true")
    args = ap.parse_args()
    agent, ds = load_agent(args.agent), load_dataset(args.data)
    cfg, t = agent.config, agent.config.train
    rows = make_splits(ds, t.test_size, t.val_fraction, t.split_seed).train
    zo, za, spread = training_symbols(agent.trained, ds, rows)
    m = cfg.model
    if not np.array_equal(support_counts(zo, za, m.s_o, m.s_a), agent.library.support):
        raise SystemExit("the dataset's training rows do not give the agent's symbols")
    if args.save:
        save_spread(f"{args.agent}/{SPREAD_FILE}", spread)
        # agent.json records the sha256 of the folder's files: the new one's too
        write_json(f"{args.agent}/agent.json", seal(read_agent_meta(args.agent), args.agent))
    seen = agent.seen_symbols
    cands = sorted(set(seen.values()))
    rules = {"mse": None, "nll": spread, "nll_modality": per_modality(spread)}
    objects = args.objects or [*cfg.plan.novel_objects, *seen]
    out, residuals = [], {}
    for obj in objects:
        for seed in range(args.seeds):
            demos = demonstrations(cfg, obj, cfg.plan.fewshot_demos, seed, backend="cpu")
            replay = replay_errors(cfg, demos, seen, agent.trained.norm, backend="cpu")
            row = {"object": obj, "seed": seed}
            for rule, var in rules.items():
                m = effect_match(agent.trained, demos, cands, spread=var)
                residuals[f"{obj}/{seed}"] = m.residuals  # the same for every rule
                residuals[f"{obj}/{seed}/z_a"] = m.z_a
                margin, noise = m.margin
                row[rule] = {
                    "symbol": m.symbol,
                    "nearest_seen": nearest_with_symbol(m.symbol, seen, replay),
                    "runner_up": m.runner_up,
                    "margin": margin,
                    "noise": noise,
                    "ambiguous": m.ambiguous,
                    "scores": {int(c): float(s) for c, s in zip(cands, m.score, strict=True)},
                }
            out.append(row)
            print(
                obj, seed, *(f"{r}: {row[r]['symbol']}->{row[r]['nearest_seen']} "
                             f"m={row[r]['margin']:.3f}±{row[r]['noise']:.3f}" for r in rules),
                flush=True,
            )  # fmt: skip
    with open(args.out, "w") as f:
        json.dump({"seen_symbols": seen, "spread": spread.tolist(), "rows": out}, f, indent=1)
    # each (object, seed)'s standardised residuals [K, n, T, 7] and z_a, to try other rules on
    np.savez_compressed(args.out + ".npz", candidates=cands, spread=spread, **residuals)


if __name__ == "__main__":
    main()
