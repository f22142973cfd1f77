"""The normalisers' one serialisation (data/norm.py Stats): files written before it still load."""

import json
from pathlib import Path

import numpy as np
import pytest

from symjax.baselines.dp_policy import DPNorm
from symjax.data.norm import Stats
from symjax.train.data import Norm
from symjax.train.inference import TrajNorm

RESULTS = Path(__file__).resolve().parents[1] / "results" / "quick"

# agent.json's normalisation entries as the code before the shared serialisation wrote them
# (each class's own to_dict; sort_keys): the format every existing agent folder holds
AGENT_JSON = """{"cnmp_norm": {"mean": [2.8685731887817383, -1.3832781314849854, 2.112741231918335,
 -2.3002593517303467, -1.570796251296997, 0.8456001281738281, 0.024016665294766426],
 "std": [0.2981182932853699, 0.2673954963684082, 0.2983528673648834, 0.2176397740840912,
 0.009999999776482582, 0.9105973839759827, 0.02641112729907036]},
 "effect_norm": {"action_mean": [2.8685731887817383, -1.3832781314849854, 2.112741231918335,
 -2.3002593517303467, -1.570796251296997, 0.8456001281738281, 0.024016665294766426],
 "action_std": [0.2981182932853699, 0.2673954963684082, 0.2983528673648834, 0.2176397740840912,
 0.009999999776482582, 0.9105973839759827, 0.02641112729907036],
 "effect_mean": [0.00017756011220626533, 0.0029494422487914562, 0.018732551485300064,
 -1.0725327730178833, -0.5153160691261292, 9.163019180297852, 0.2558055520057678],
 "effect_std": [0.07168322056531906, 0.07211767137050629, 0.0470944419503212, 18.969165802001953,
 6.381938934326172, 55.25880813598633, 0.4301578104496002]}}"""


def test_agent_json_norms_load_and_write_back_the_same():
    meta = json.loads(AGENT_JSON)
    norm, traj = Norm.from_dict(meta["effect_norm"]), TrajNorm.from_dict(meta["cnmp_norm"])
    assert norm.effect_std.dtype == traj.mean.dtype == np.float32
    assert norm.action_mean.shape == traj.std.shape == (7,)
    np.testing.assert_array_equal(traj.mean, np.float32(meta["cnmp_norm"]["mean"]))
    # float32 values written as lists come back as the very same numbers
    assert norm.to_dict() == meta["effect_norm"] and traj.to_dict() == meta["cnmp_norm"]


def test_shipped_norm_files_round_trip():
    files = {
        DPNorm: [RESULTS / "baseline" / "dp" / "norm.json"],
        Norm: sorted(RESULTS.glob("train/*/norm.json")),
        TrajNorm: [RESULTS / "plan" / "agent" / "cnmp" / "norm.json"],
    }
    for cls, paths in files.items():
        for path in paths:
            if not path.exists():
                pytest.skip(f"{path} is not in this checkout")
            d = json.loads(path.read_text())
            assert cls.from_dict(d).to_dict() == d, path
    meta = json.loads((RESULTS / "plan" / "agent" / "agent.json").read_text())
    assert Norm.from_dict(meta["effect_norm"]).to_dict() == meta["effect_norm"]
    assert TrajNorm.from_dict(meta["cnmp_norm"]).to_dict() == meta["cnmp_norm"]


def test_float_fields_stay_floats():
    d = json.loads((RESULTS / "baseline" / "dp" / "norm.json").read_text())
    norm = DPNorm.from_dict(d)
    assert type(norm.depth_mean) is float and type(norm.depth_std) is float
    assert norm.pos_min.dtype == np.float32 and norm.pos_min.shape == (3,)
    assert isinstance(norm, Stats) and json.loads(json.dumps(norm.to_dict())) == d
    with pytest.raises(TypeError):
        Norm.from_dict({**Norm.from_dict(json.loads(AGENT_JSON)["effect_norm"]).to_dict(), "x": 1})
