"""The paper's tables and figures as the stages of one run; `reproduce` runs them in order."""

# the stage names in run order (light, for the CLI's help); stages.registry holds their functions
ORDER = (
    "collect", "train", "cnmp", "tasks", "oracle", "fewshot", "baseline", "ablation", "videos",
)  # fmt: skip
