"""CNMP controller quality: held-out joint-trajectory error (rad), and what executing the generated
trajectories does physically compared with the recorded interactions (object position error, cm).

Stage `cnmp` of `symjax reproduce`, or `symjax cnmp`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from symjax.act.agent import build_agent
from symjax.config import Config
from symjax.fingerprint import check, fingerprint
from symjax.io import write_json
from symjax.models.bottleneck import int_to_bits
from symjax.models.cnmp import gammas_from_symbols
from symjax.sim.backends import make_engine
from symjax.sim.recorder import readings
from symjax.sim.scene import HOME_CTRL, build_scene
from symjax.stages.schema import CnmpResults
from symjax.train.cnmp_loop import trajectory_error_rad
from symjax.train.evaluate import symbols


def physical_effect_error_cm(cfg: Config, ds, agent, rows: np.ndarray, backend: str) -> float:
    """Run CNMP trajectories for the symbols and start positions of `rows`, on the same initial
    states as the recorded interactions; mean over rows and time of the L1 xyz position gap (cm)."""
    zo, za = symbols(agent.trained, ds, rows, agent.seed_index)
    errs = []
    for j, name in enumerate(ds.objects):
        sel = rows[ds.arrays["object"][rows] == j]
        if not len(sel):
            continue
        m = ds.arrays["object"][rows] == j
        scene = build_scene(name)
        traj = agent.controller.trajectory(
            int(np.bincount(zo[m]).argmax()), za[m], ds.arrays["init_pos"][sel], HOME_CTRL
        )
        engine = make_engine(scene, cfg.sim.n_sub, backend)
        try:
            qpos = np.stack([scene.home_qpos(p) for p in ds.arrays["init_pos"][sel]])
            rec = readings(
                scene,
                engine.run(qpos, np.asarray(traj, np.float32)).sensordata,
                cfg.sim.contact_threshold,
            )
        finally:
            engine.close()
        gap = np.abs(rec["positions"] - ds.arrays["positions"][sel]).sum(-1)
        errs.append(gap.reshape(-1))
    return float(100 * np.concatenate(errs).mean())


def main(
    cfg: Config, ds, trained, out: str | Path, backend: str = "auto", progress: bool = True,
    n_rows: int = 100,
):  # fmt: skip
    """Build the agent (the seed of lowest validation loss) of the finished `trained` run into
    out/agent (library, CNMP) and measure its controller on n_rows held-out interactions ->
    (results, agent); writes out/cnmp_results.json."""
    out = Path(out)
    check(out, fingerprint(cfg, ("model", "train", "cnmp"), ds.manifest))
    agent = build_agent(cfg, ds, trained, out / "agent", progress=progress)
    test = trained.splits.test[:n_rows]
    zo, za = symbols(agent.trained, ds, test, agent.seed_index)
    gam = gammas_from_symbols(
        np.asarray(int_to_bits(zo, cfg.model.s_o)),
        np.asarray(int_to_bits(za, cfg.model.s_a)),
        ds.arrays["init_pos"][test],
    )
    res = CnmpResults(
        trajectory_error_rad=trajectory_error_rad(
            agent.controller, ds.arrays["actions"][test], np.asarray(gam), HOME_CTRL
        ),
        physical_effect_error_cm=physical_effect_error_cm(cfg, ds, agent, test, backend),
        rows=int(len(test)),
        preset=cfg.preset,
    ).to_dict()
    write_json(out / "cnmp_results.json", res)
    return res, agent
