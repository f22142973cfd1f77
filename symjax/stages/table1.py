"""Table I: position-effect prediction error (cm) of ours / single-stage / fully-connected, seeds x
variants, paired t-tests; symbol statistics; the learned-effects figure for the cube.

Stage `train` of `symjax reproduce`, or `symjax train`.
Paper: ours 1.70 +- 0.036, single-stage 1.77 +- 0.041, fully-connected 1.82 +- 0.058 cm.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from scipy import stats

from symjax.config import Config
from symjax.data.dataset import load_dataset
from symjax.fingerprint import check, fingerprint
from symjax.io import read_json, write_json
from symjax.library import decode_all
from symjax.models.bottleneck import bits_to_int
from symjax.stages.figures import distinct_colours
from symjax.stages.schema import TableOne, VariantErrors
from symjax.train.evaluate import effect_errors_cm, seed_report, symbol_stats
from symjax.train.loop import train_variant


def summarise(errors: dict[str, np.ndarray]) -> tuple[dict, dict]:
    """effect_error_cm and effect_error_pvalues of results.json."""
    table = {
        v: {
            "mean": float(e.mean()),
            "std": float(e.std(ddof=1)) if len(e) > 1 else 0.0,
            "runs": [float(x) for x in e],
        }
        for v, e in errors.items()
    }
    pvalues = {}
    if "ours" in errors:
        for v in ("single_stage", "fully_connected"):
            if v in errors and len(errors[v]) == len(errors["ours"]) > 1:
                pvalues[v] = float(stats.ttest_rel(errors["ours"], errors[v]).pvalue)
    return table, pvalues


def learned_effects_figure(tr, ds, out: Path, obj: str = "cube") -> list[str]:
    """Predicted position trajectories of every action symbol for the object's symbol: x-y and x-z
    projections and a 3D plot (the paper's learned-effects figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if obj not in ds.objects:
        return []
    rows = np.nonzero(ds.arrays["object"] == ds.objects.index(obj))[0]
    _, zo, za = tr.predict(ds.arrays["depth"][rows], ds.arrays["actions"][rows])
    zo_int = np.asarray(bits_to_int(zo[0]))
    z_obj = np.bincount(zo_int).argmax()
    used = np.unique(np.asarray(bits_to_int(za[0])))
    eff = np.asarray(decode_all(tr.model(0), tr.cfg.model.s_o, tr.cfg.model.s_a)[z_obj])
    eff = eff * tr.norm.effect_std + tr.norm.effect_mean
    pos = 100 * eff[..., :3]
    out.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    colours = distinct_colours(len(used))  # one per symbol: the legend names each colour once
    for k, a in enumerate(used):
        for ax, (i, j) in zip(axes, [(0, 1), (0, 2)], strict=True):
            ax.plot(pos[a, :, i], pos[a, :, j], color=colours[k], label=f"z_a={a}")
    for ax, lab in zip(axes, [("dx (cm)", "dy (cm)"), ("dx (cm)", "dz (cm)")], strict=True):
        ax.set_xlabel(lab[0]), ax.set_ylabel(lab[1]), ax.grid(alpha=0.3)
    axes[0].set_aspect("equal")
    # beside the axes, so that it covers no curve
    axes[1].legend(fontsize=6, ncol=2, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    fig.suptitle(f"Learned position effects of {obj} (z_o={z_obj}) per action symbol in use")
    fig.tight_layout()
    p2 = out / f"learned_effects_{obj}_2d.png"
    fig.savefig(p2, dpi=110, bbox_inches="tight")
    plt.close(fig)
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for k, a in enumerate(used):
        ax.plot(pos[a, :, 0], pos[a, :, 1], pos[a, :, 2], color=colours[k])
    ax.set_xlabel("dx (cm)"), ax.set_ylabel("dy (cm)"), ax.set_zlabel("dz (cm)")
    ax.set_title(f"{obj}: predicted trajectories, {len(used)} action symbols")
    p3 = out / f"learned_effects_{obj}_3d.png"
    fig.savefig(p3, dpi=110)
    plt.close(fig)
    return [p2.name, p3.name]


def main(
    cfg: Config, data: str | Path, out: str | Path, variants=None, seeds=None, progress: bool = True
) -> dict:
    """Train (or resume) every variant on `data`, evaluate on the held-out split, write
    out/results.json (effect_error_cm, effect_error_pvalues, symbols) and out/figures/."""
    out = Path(out)
    ds = load_dataset(data)
    check(out, fingerprint(cfg, ("model", "train"), ds.manifest))
    variants = tuple(variants or cfg.train.variants)
    seeds = tuple(seeds or cfg.train.seeds)
    errors, sym, per_seed, figures, trained = {}, {}, {}, [], {}
    for v in variants:
        tr = train_variant(cfg, ds, v, out / v, seeds=seeds, progress=progress)
        trained[v] = tr
        errors[v] = effect_errors_cm(tr, ds)
        sym[v] = symbol_stats(tr, ds, tr.splits.test)
        per_seed[v] = seed_report(tr, ds, tr.splits.test, fit=tr.splits.train)
    for v in variants:  # per variant, so runs of single variants (parallel calls) merge
        record = VariantErrors(errors[v].tolist(), sym[v], per_seed[v], list(seeds))
        write_json(out / v / "effect_errors.json", record.to_dict(), indent=None, sort_keys=False)
    for other in cfg.train.variants:  # variants finished earlier in this directory
        d = None if other in errors else read_json(out / other / "effect_errors.json")
        done = None if d is None else VariantErrors.from_dict(d)
        if done is not None and done.seeds == list(seeds):
            errors[other], sym[other] = np.asarray(done.runs), done.symbols
            per_seed[other] = done.per_seed
    table, pvalues = summarise(errors)
    if "ours" in trained:
        try:
            figures = learned_effects_figure(trained["ours"], ds, out / "figures")
        except ImportError as exc:  # matplotlib missing (e.g. a bare GPU box): numbers still count
            print(f"figures skipped: {exc}")
    res = TableOne(
        preset=cfg.preset,
        effect_error_cm=table,
        effect_mae_cm=summarise({v: e / 3 for v, e in errors.items()})[0],
        effect_error_pvalues=pvalues,
        symbols=sym,
        per_seed=per_seed,
        figures=figures,
        test_rows=int(len(trained[variants[0]].splits.test)),
        seeds=list(trained[variants[0]].seeds),
    ).to_dict()
    write_json(out / "results.json", res)
    return res
