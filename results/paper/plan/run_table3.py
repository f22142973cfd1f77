import time
from symjax.config import get_config
from experiments.table3_fewshot import main
import dataclasses
cfg = get_config("paper")
cfg = dataclasses.replace(cfg, plan=dataclasses.replace(cfg.plan, runs=3))
t0 = time.time()
r = main(cfg, "data/paper", "runs/paper/plan", backend="cpu", progress=False, train_dir="runs/paper/train")
print("elapsed", time.time() - t0)
for obj, f in r["fewshot"].items():
    print(obj, {k: f[k] for k in ("effect_symbol", "visual_symbol", "nearest_seen_by_effect", "nearest_seen_by_visual")})
    print("  t1", r["task1_error_cm"][obj], "\n  t2", r["task2_success_pct"][obj])
print(r["visual_vs_effect_pvalues"])
