"""The paper's reported numbers, in one place: every report and results file quotes them from here.

Tables I-III of "Joint Discovery of Object and Action Symbols through Effect Prediction for Robotic
Manipulation Planning": means over 5 seeds (Table I) or 3 runs of 100 tests (Tables II and III).
"""

from __future__ import annotations

# Table I: position-effect prediction error (cm), mean and std over 5 seeds
EFFECT_ERROR_CM = {
    "ours": (1.70, 0.036),
    "single_stage": (1.77, 0.041),
    "fully_connected": (1.82, 0.058),
}

# Table II (seen objects) and Table III (novel objects): Task 1 error (cm), Task 2 success (%)
TASK1_CM = {
    "ours": {
        "cube": 4.49, "block_x": 4.78, "block_y": 5.82, "block_z": 5.17,
        "wide_block": 4.83, "torus": 4.45, "u_block": 4.76, "t_block": 5.87, "cylinder": 5.02,
    },
    "diffusion_policy": {
        "cube": 5.09, "block_x": 6.50, "block_y": 7.99, "block_z": 7.05,
        "wide_block": 5.28, "torus": 5.57, "u_block": 6.32, "t_block": 6.84, "cylinder": 6.96,
    },
}  # fmt: skip
TASK2_PCT = {
    "ours": {
        "cube": 55.33, "block_x": 39.67, "block_y": 45.0, "block_z": 69.67,
        "wide_block": 44.33, "torus": 56.33, "u_block": 45.0, "t_block": 31.33, "cylinder": 43.0,
    },
    "diffusion_policy": {
        "cube": 37.67, "block_x": 17.33, "block_y": 19.67, "block_z": 18.33,
        "wide_block": 38.67, "torus": 53.67, "u_block": 27.0, "t_block": 16.0, "cylinder": 41.67,
    },
}  # fmt: skip
SEEN = ("cube", "block_x", "block_y", "block_z")  # the paper's Table II objects (no ball)
FEWSHOT_OBJECTS = ("wide_block", "torus", "u_block", "t_block", "cylinder")  # Table III

# few-shot categorisation (Fig. 8's text): the seen object whose symbol each novel object gets
FEWSHOT = {
    "torus": {"nearest_seen_by_effect": "cube", "nearest_seen_by_visual": "ball"},
    "t_block": {"nearest_seen_by_effect": "block_x", "nearest_seen_by_visual": "block_y"},
}


def by_object(objects) -> dict:
    """{"task1_error_cm" | "task2_success_pct": {object: {method: value}}} for `objects`."""
    return {
        key: {o: {m: t[m][o] for m in t if o in t[m]} for o in objects}
        for key, t in (("task1_error_cm", TASK1_CM), ("task2_success_pct", TASK2_PCT))
    }


def table(values: dict, objects) -> dict:
    """{object: value} of `values` restricted to `objects` that the paper reports."""
    return {o: values[o] for o in objects if o in values}
