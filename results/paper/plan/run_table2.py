import sys, json, time
from symjax.config import get_config
from experiments.table2_planning import main
cfg = get_config("paper")
t0 = time.time()
r = main(cfg, "data/paper", "runs/paper/plan", backend="cpu", progress=False, train_dir="runs/paper/train")
print("elapsed", time.time() - t0)
for obj in r["task1_error_cm"]:
    print(obj, r["task1_error_cm"][obj]["ours"], r["task2_success_pct"][obj]["ours"])
print(r["planner"])
