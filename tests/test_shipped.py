"""The agents the repository ships: every committed agent folder loads and plans, and every
command of the README's "Using a shipped agent" section runs on a fresh clone."""

import re
import shlex
from pathlib import Path

import numpy as np
import pytest

from tests.test_reproduce import symjax_cli

ROOT = Path(__file__).resolve().parents[1]
AGENTS = sorted(p.parent for p in (ROOT / "results").rglob("agent/agent.json"))


def _readme_commands() -> list[list[str]]:
    """The shell commands of the README section "Using a shipped agent", as argv lists."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Using a shipped agent", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", section, re.S)
    assert blocks, "the section shows no commands"
    return [shlex.split(line) for b in blocks for line in b.splitlines() if line.strip()]


def test_the_repository_ships_the_quick_agent_with_its_weights():
    agent = ROOT / "results" / "quick" / "plan" / "agent"
    assert agent in AGENTS
    for name in ("library.npz", "effect_net.npz", "cnmp.npz"):
        assert (agent / name).stat().st_size > 0, name


@pytest.mark.parametrize("path", AGENTS, ids=lambda p: str(p.relative_to(ROOT / "results")))
def test_every_shipped_agent_loads_and_plans(path):
    from symjax.act.agent import load_agent
    from symjax.act.run_tasks import object_symbol, run_task
    from symjax.sim.scene import build_scene
    from symjax.stages.do_nothing import do_nothing

    agent = load_agent(path)
    cfg = agent.config
    z_o = object_symbol(agent.trained, "cube", cfg)
    res = run_task(cfg, 1, "cube", z_o, agent.library, agent.controller, 2, seed=0, backend="cpu")
    ep = res["episodes"]
    assert all(len(e.executed) > 0 for e in ep)  # something was planned and executed
    err = res["errors_cm"]
    still = do_nothing(cfg, build_scene("cube"), 1, 2)["task1_errors_cm"][0]
    assert np.isfinite(err).all()
    assert err.mean() < still.mean()  # the agent moved the cube towards its goals


def test_the_readme_commands_use_only_files_the_repository_holds():
    for argv in _readme_commands():
        assert argv[0] == "symjax", argv
        for a in argv[1:]:
            if "/" in a:
                assert (ROOT / a).exists(), f"README names {a}, which the repository lacks"


@pytest.mark.slow
@pytest.mark.parametrize("argv", _readme_commands(), ids=lambda a: " ".join(a[1:4]))
def test_every_readme_agent_command_runs(argv, tmp_path):
    res = symjax_cli(*argv[1:], "--out", str(tmp_path / "out"), timeout=900, cwd=ROOT)
    assert res.returncode == 0, (argv, res.stdout[-1000:], res.stderr[-2000:])
    assert "error:" not in res.stderr, res.stderr
