"""The Python API: `import symjax` stays cheap, and docs/api.md's examples run as written (on the
shipped quick agent) and say what the stages' code says."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DOC = Path(__file__).resolve().parents[1] / "docs" / "api.md"


def blocks() -> dict[str, str]:
    """docs/api.md's python code blocks, by what they show: "agent" and "env"."""
    found = re.findall(r"```python\n(.*?)```", DOC.read_text(), re.S)
    out = {("agent" if "symjax.load(" in b else "env"): b for b in found}
    assert len(found) == 2 and set(out) == {"agent", "env"}
    return out


def run_block(code: str) -> None:
    exec(compile(code, str(DOC), "exec"), {"__name__": "__main__"})


def test_import_symjax_loads_no_jax_or_mujoco():
    code = (
        "import sys, symjax; "
        "assert not {'jax', 'mujoco', 'gymnasium', 'flax'} & set(sys.modules), sys.modules; "
        "assert callable(symjax.run_test) and 'jax' not in sys.modules; "
        "print(sorted(symjax.__all__))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    for name in ("load", "run_test", "run_tests", "categorise", "make_env", "Outcome"):
        assert f"'{name}'" in r.stdout
    import symjax

    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        symjax.nonexistent  # noqa: B018


def test_load_names_a_folder_without_an_agent(tmp_path):
    import symjax
    from symjax.act.agent import AgentError

    with pytest.raises(AgentError, match="no agent"):
        symjax.load(tmp_path)


def test_docs_env_example_runs(capsys):
    run_block(blocks()["env"])
    out = capsys.readouterr().out
    m = re.search(r"(\d+) executions, error ([\d.]+) cm", out)
    assert m and int(m.group(1)) == 4
    # the arm held home: the error is the test's start-goal distance
    from symjax.act.tasks import task1_tests
    from symjax.config import get_config
    from symjax.sim.scene import build_scene

    cfg = get_config("quick")
    t = task1_tests(cfg, cfg.plan.tests_per_object, 0, build_scene("cube").rest_z)
    want = 100 * np.linalg.norm(t.goal[3, :2] - t.start[3])
    assert float(m.group(2)) == pytest.approx(want, abs=0.3)


SHIPPED = Path(__file__).resolve().parents[1] / "results" / "quick" / "plan" / "agent"


@pytest.fixture(scope="module")
def agent_dir():
    """The repository's shipped quick agent: the example's default, as a user runs it."""
    assert (SHIPPED / "effect_net.npz").exists(), "the repository ships results/quick/plan/agent"
    return SHIPPED


@pytest.mark.slow  # ~35 s; test_run_test_is_the_stages_test runs the same API calls
def test_docs_agent_example_runs_on_the_shipped_agent(agent_dir, monkeypatch, capsys):
    monkeypatch.delenv("SYMJAX_AGENT", raising=False)  # the example's own default path
    monkeypatch.chdir(agent_dir.parents[3])
    run_block(blocks()["agent"])
    out = capsys.readouterr().out
    assert re.search(r"error \d+\.\d\d cm", out) and re.search(r"\b(not )?stacked\b", out)
    assert "final position" in out


def test_run_test_is_the_stages_test(agent_dir):
    """The outcome of run_test is what run_task (the stages' code) gives for the same test."""
    import symjax
    from symjax.act.run_tasks import object_symbol, run_task

    agent = symjax.load(agent_dir)
    a = agent.agent
    z_o = object_symbol(a.trained, "cube", agent.cfg)
    assert symjax.object_symbol(agent, "cube") == z_o
    for task in (1, 2):
        out = symjax.run_test(agent, task, "cube", seed=1, backend="cpu")
        res = run_task(agent.cfg, task, "cube", z_o, a.library, a.controller, 1, 1, "cpu")
        ep = res["episodes"][0]
        assert (out.task, out.z_o, out.seed) == (task, z_o, 1)
        np.testing.assert_array_equal(out.final, ep.final)
        np.testing.assert_array_equal(out.goal, res["tests"].goal[0])
        assert [(s.symbol, s.t) for s in out.steps] == [tuple(x) for x in ep.executed]
        for s, pred, meas in zip(out.steps, ep.predicted[1:], ep.positions[1:], strict=True):
            np.testing.assert_array_equal(s.predicted, pred)
            np.testing.assert_array_equal(s.reached, meas)
        if task == 1:
            assert out.error_cm == pytest.approx(res["errors_cm"][0]) and out.stacked is None
        else:
            assert out.stacked == bool(res["success"][0]) and out.error_cm is None
        assert out.summary().splitlines()[-1].endswith(("cm", "stacked"))
    cat = symjax.categorise(agent, "torus", demos=2, backend="cpu")
    assert cat.object == "torus" and cat.effect_symbol in cat.candidate_errors
    assert cat.nearest_seen_by_effect in a.seen_symbols
    assert cat.nearest_seen_by_visual in a.seen_symbols
