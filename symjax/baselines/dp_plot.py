"""Learning curve of a Diffusion Policy run: train and validation loss against the step (PNG)."""

from __future__ import annotations

from pathlib import Path

from symjax.io import LOG_FIX, read_jsonl

CURVES = (
    ("train_loss", "train (mean over the epoch)"),
    ("val_loss", "validation (trained weights)"),
    ("val_loss_ema", "validation (EMA weights, sampled with)"),
)


def read_metrics(path: str | Path) -> list[dict]:
    """The rows of a metrics.jsonl, one per epoch."""
    return read_jsonl(path, LOG_FIX)


def plot_learning_curve(metrics: str | Path, png: str | Path, title: str = "") -> Path:
    """Denoising losses of metrics.jsonl against the optimisation step (log scale), the legend
    outside the axes so that it covers no curve. Raises ImportError without matplotlib."""
    # lazy: plotting is optional here (ImportError without matplotlib), and Agg must be chosen
    # before pyplot is imported
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = read_metrics(metrics)
    steps = [r["step"] for r in rows]
    fig, ax = plt.subplots(figsize=(8, 4))
    for key, label in CURVES:
        if rows and key in rows[0]:
            ax.plot(steps, [r[key] for r in rows], marker="." if len(rows) < 40 else None,
                    label=label)  # fmt: skip
    ax.set_yscale("log")
    # plain numbers (0.05, not 5 x 10^-2); minor ticks labelled where the axis spans few decades
    ax.yaxis.set_major_formatter(matplotlib.ticker.LogFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.LogFormatter(minor_thresholds=(2, 0.5)))
    ax.set_xlabel("optimisation step")
    ax.set_ylabel("noise-prediction MSE")
    ax.set_title(title or "Diffusion Policy learning curve")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), borderaxespad=0.0, fontsize=8)
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return png
