"""The report's figures: Tables II/III as bars with 95 % intervals, every learning curve."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from symjax.io import LOG_FIX, read_jsonl
from symjax.stages import paper

# (key, label, colour, hatch): the bars of each object in the planning chart, in order
BARS = (
    ("ours", "ours", "tab:blue", ""),
    ("paper_ours", "paper: ours", "lightsteelblue", "//"),
    ("diffusion_policy", "Diffusion Policy (image)", "tab:orange", ""),
    ("paper_diffusion_policy", "paper: Diffusion Policy", "navajowhite", "//"),
    ("dp_lowdim", "Diffusion Policy (low-dim)", "tab:brown", ""),
    ("ik", "ours, IK execution (ceiling)", "tab:green", ""),
    ("oracle", "recorded-mean oracle (ceiling)", "tab:purple", ""),
    ("simulator", "simulator planner (ceiling)", "tab:olive", ""),
    ("do_nothing", "do nothing", "tab:gray", ""),
)
PAPER = {"task1": paper.TASK1_CM, "task2": paper.TASK2_PCT}
KEYS = {"task1": "task1_error_cm", "task2": "task2_success_pct"}


def distinct_colours(n: int) -> list:
    """n RGBA colours, no two alike, so that a legend of n entries names each colour once: tab10
    up to 10, tab20 (then tab20b) up to 40, beyond that `turbo` sampled at n points."""
    import matplotlib

    if n <= 10:
        return [matplotlib.colormaps["tab10"](i) for i in range(n)]
    if n <= 20:
        return [matplotlib.colormaps["tab20"](i) for i in range(n)]
    if n <= 40:
        pair = [matplotlib.colormaps[c](i) for c in ("tab20", "tab20b") for i in range(20)]
        return pair[:n]
    return [matplotlib.colormaps["turbo"](x) for x in np.linspace(0, 1, n)]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def chart_entries(res: dict, task: str, obj: str) -> dict:
    """{bar key: (value, (lo, hi) | None)} of one object and task (task1 | task2) from
    results.json: the run's methods with their 95 % intervals and the paper's values."""
    key = KEYS[task]
    rows = dict(res.get(key, {}).get(obj, {}))
    rows |= res.get("oracle_ceiling_stats", {}).get(key, {}).get(obj, {})
    if obj in res.get("do_nothing", {}).get(key, {}):
        rows["do_nothing"] = res["do_nothing"][key][obj]
    out = {m: (d["mean"], tuple(d["ci95"]) if "ci95" in d else None) for m, d in rows.items()}
    for m in ("ours", "diffusion_policy"):
        if obj in PAPER[task][m]:
            out[f"paper_{m}"] = (PAPER[task][m][obj], None)
    return out


def planning_chart(res: dict, objects: list[str], png: Path) -> Path | None:
    """Task 1 error (top) and Task 2 success (bottom) per object, every row of Tables II/III and
    the paper's beside them; error bars are the 95 % intervals (Student t, Wilson). Task 1 bars
    beyond 1.2 x the largest do-nothing error are cut at the top and labelled with their value.
    None when no object has a result."""
    if not objects:
        return None
    # Table II's objects left of the line, Table III's right of it
    objects = sorted(objects, key=lambda o: not (o in paper.SEEN or o == "ball"))
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(max(8, 1.4 * len(objects)), 7.5), sharex=True)
    x = np.arange(len(objects))
    for ax, task in zip(axes, ("task1", "task2"), strict=True):
        entries = [chart_entries(res, task, o) for o in objects]
        top = 100.0
        if task == "task1":
            nothing = [e["do_nothing"][1] or (e["do_nothing"][0],) * 2 for e in entries
                       if "do_nothing" in e]  # fmt: skip
            vals = [v for e in entries for v, _ in e.values()]
            # worse than doing nothing is off the chart: it would squash every other bar
            top = 1.2 * max(hi for _, hi in nothing) if nothing else 1.05 * max(vals, default=1)
        w = 0.8 / max(len(e) for e in entries)
        labelled = set()
        for i, e in enumerate(entries):  # each object's bars side by side, centred on its tick
            present = [b for b in BARS if b[0] in e]
            for k, (m, label, colour, hatch) in enumerate(present):
                xk = x[i] + (k - (len(present) - 1) / 2) * w
                v, ci = e[m]
                cut = v >= top
                err = [[v - ci[0]], [ci[1] - v]] if ci and not cut else None
                ax.bar(xk, min(v, top), w, yerr=err, capsize=2, color=colour, hatch=hatch,
                       edgecolor="black", linewidth=0.3, error_kw={"linewidth": 0.8},
                       label=None if m in labelled else label)  # fmt: skip
                labelled.add(m)
                if v == 0:  # a bar of height 0 is invisible: a square on the axis says whose it is
                    ax.plot(xk, 0, "s", color=colour, markersize=4, clip_on=False, zorder=3)
                if cut:
                    box = {"facecolor": "white", "pad": 1, "linewidth": 0}
                    ax.text(xk, 0.98 * top, f"{v:.0f}", ha="center", va="top", rotation=90,
                            fontsize=7, bbox=box)  # fmt: skip
        ax.set_ylim(0, top)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("Task 1 error (cm)")
    axes[1].set_ylabel("Task 2 success (%)")
    axes[1].set_xticks(x, objects, rotation=20)
    seen = [i for i, o in enumerate(objects) if o in paper.SEEN or o == "ball"]
    if seen and len(seen) < len(objects):  # Table II | Table III
        for ax in axes:
            ax.axvline(max(seen) + 0.5, color="black", linewidth=0.8)
    axes[0].set_title("Tables II (seen) and III (novel); error bars: 95 % intervals over the tests")
    order = {label: k for k, (_, label, _, _) in enumerate(BARS)}
    handles = sorted(zip(*axes[0].get_legend_handles_labels(), strict=True),
                     key=lambda hl: order[hl[1]])  # fmt: skip
    axes[0].legend(*zip(*handles, strict=True), ncol=4, fontsize=7, loc="lower center",
                   bbox_to_anchor=(0.5, 1.08), frameon=False)  # fmt: skip
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return png


def model_kind(rows: list[dict]) -> str:
    """What a metrics.jsonl belongs to, from its fields: cnmp (NLL), dp (EMA validation), effect."""
    first = rows[0] if rows else {}
    if "train_nll" in first:
        return "cnmp"
    return "dp" if "val_loss_ema" in first else "effect"


def find_metrics(out: Path) -> dict[str, list[tuple[str, list[dict]]]]:
    """Every training log of a run folder, by model kind: {kind: [(label, rows)]}; the label is
    the log's folder relative to `out` (e.g. train/ours, ablation/s_a4/agent/cnmp)."""
    found: dict = {}
    for sub in ("train", "plan", "baseline", "ablation"):
        for path in sorted((out / sub).rglob("metrics.jsonl")):
            rows = read_jsonl(path, LOG_FIX)
            if rows:
                label = str(path.parent.relative_to(out))
                found.setdefault(model_kind(rows), []).append((label, rows))
    return found


PANELS = (
    ("effect", "effect networks (MSE, normalised effects)", True),
    ("cnmp", "CNMP controllers (train NLL; no validation loss is logged)", False),
    ("dp", "Diffusion Policy (noise-prediction MSE)", True),
)


def _series(rows: list[dict], key: str) -> list[np.ndarray]:
    """One curve per seed: a field that holds [seeds] per epoch is split."""
    v = [r[key] for r in rows if key in r]
    if not v:
        return []
    arr = np.asarray(v, np.float64)
    return [arr] if arr.ndim == 1 else list(arr.T)


def _two_five(v: float, _) -> str:
    mantissa = round(v / 10 ** np.floor(np.log10(v)), 6)
    return f"{v:g}" if mantissa in (2, 5) else ""


def learning_curves(out: Path, png: Path) -> Path | None:
    """Train (solid) and validation (dashed) loss against the epoch of every metrics.jsonl of the
    run: one panel per model kind, one colour per model, one curve per seed; the dotted line marks
    where stage 2 of a two-stage effect network begins. None when the run holds no log."""
    found = find_metrics(Path(out))
    panels = [p for p in PANELS if p[0] in found]
    if not panels:
        return None
    plt = _plt()
    from matplotlib.ticker import FuncFormatter

    fig, axes = plt.subplots(1, len(panels), figsize=(5.5 * len(panels), 4), squeeze=False)
    for ax, (kind, title, log) in zip(axes[0], panels, strict=True):
        logs = found[kind]
        colours = distinct_colours(len(logs))
        for (label, rows), colour in zip(logs, colours, strict=True):
            epochs = np.array([r["epoch"] for r in rows])
            train_key = "train_nll" if kind == "cnmp" else "train_loss"
            for s, curve in enumerate(_series(rows, train_key)):
                ax.plot(epochs[: len(curve)], curve, color=colour, linewidth=1,
                        label=label if s == 0 else None)  # fmt: skip
            for curve in _series(rows, "val_loss"):
                ax.plot(epochs[: len(curve)], curve, color=colour, linewidth=1, linestyle="--")
            stage2 = [r["epoch"] for r in rows if r.get("stage") == 2]
            if stage2 and stage2[0] > epochs[0]:
                ax.axvline(stage2[0], color=colour, linestyle=":", linewidth=0.8)
        if log:
            ax.set_yscale("log")
            # plain numbers (0.2, not 2 x 10^-1), minor ticks at 2 and 5 only, so they stay legible
            ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.yaxis.set_minor_formatter(FuncFormatter(_two_five))
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("epoch")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=6, loc="upper right")
    axes[0][0].set_ylabel("loss (solid train, dashed validation)")
    fig.tight_layout()
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return png
