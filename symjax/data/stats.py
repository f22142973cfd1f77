"""Dataset statistics: per object x primitive, how often the object was lifted / displaced, and
how far."""

from __future__ import annotations

import numpy as np

from symjax.sim.primitives import PRIMITIVES, PUSH

LIFT_M = 0.03  # the object rose this far above its start at some point
DISPLACE_M = 0.03  # its final xy position is this far from the start


def interaction_outcomes(positions: np.ndarray) -> dict[str, np.ndarray]:
    """positions [N, T, 3] -> lifted [N] bool, displaced [N] bool, displacement [N] m
    (final, xy)."""
    rise = positions[:, :, 2].max(axis=1) - positions[:, 0, 2]
    disp = np.linalg.norm(positions[:, -1, :2] - positions[:, 0, :2], axis=1)
    return {"lifted": rise > LIFT_M, "displaced": disp > DISPLACE_M, "displacement": disp}


def cells(primitive: np.ndarray, params: np.ndarray, n_dir: int, n_lift: int) -> np.ndarray:
    """Cell of each interaction [N]: primitive x direction sector (n_dir, the first centred on
    0 rad) x lift band (n_lift equal bands of the picks' lift heights; pushes have one)."""
    sector = np.floor((params[:, 0] / (2 * np.pi) * n_dir + 0.5)).astype(int) % n_dir
    lifts = params[:, 1]
    picks = primitive != PUSH
    lo, hi = (lifts[picks].min(), lifts[picks].max()) if picks.any() else (0.0, 1.0)
    band = np.clip(((lifts - lo) / max(hi - lo, 1e-9) * n_lift).astype(int), 0, n_lift - 1)
    band = np.where(picks, band, 0)
    return (primitive * n_dir + sector) * n_lift + band


def dataset_stats(arrays: dict[str, np.ndarray], objects: list[str]) -> dict:
    """{"per_object": {obj: {primitive: {n, lifted, displaced, mean_displacement_m}}},
    "grasp_success": {obj: {pick_place_x: f, pick_place_y: f}}, counts per object and primitive}."""
    out = interaction_outcomes(arrays["positions"])
    per, grasp = {}, {}
    for j, name in enumerate(objects):
        per[name], grasp[name] = {}, {}
        for p, pname in enumerate(PRIMITIVES):
            sel = (arrays["object"] == j) & (arrays["primitive"] == p)
            n = int(sel.sum())
            row = {"n": n}
            if n:
                row |= {
                    "lifted": float(out["lifted"][sel].mean()),
                    "displaced": float(out["displaced"][sel].mean()),
                    "mean_displacement_m": float(out["displacement"][sel].mean()),
                }
                if pname != "push":
                    grasp[name][pname] = row["lifted"]
            per[name][pname] = row
    return {
        "per_object": per,
        "grasp_success": grasp,
        "counts_per_object": {n: int((arrays["object"] == j).sum()) for j, n in enumerate(objects)},
        "counts_per_primitive": {
            n: int((arrays["primitive"] == p).sum()) for p, n in enumerate(PRIMITIVES)
        },
    }


def format_stats(stats: dict) -> str:
    """A plain-text table of dataset_stats for the terminal and the README."""
    lines = [
        f"{'object':<12}{'primitive':<15}{'n':>5}{'lifted':>8}{'displaced':>10}{'mean disp cm':>14}"
    ]
    for obj, rows in stats["per_object"].items():
        for prim, r in rows.items():
            if r["n"]:
                lines.append(
                    f"{obj:<12}{prim:<15}{r['n']:>5}{r['lifted']:>8.2f}{r['displaced']:>10.2f}"
                    f"{100 * r['mean_displacement_m']:>14.1f}"
                )
    return "\n".join(lines)
