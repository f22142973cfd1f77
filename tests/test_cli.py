"""The console script as a newcomer meets it: help that says what every field is, agent folders
that carry their own preset, and failed commands that leave nothing behind."""

import dataclasses

from symjax.cli_help import field_rows, type_label
from symjax.config import Config, get_config
from tests.test_faults import refused
from tests.test_reproduce import symjax_cli


def test_type_labels():
    assert type_label("int") == "INT"
    assert type_label("tuple[float, float]") == "FLOAT FLOAT"
    assert type_label("tuple[str, ...]") == "STR [STR ...]"
    assert type_label("int | None") == "INT|None"
    assert type_label("bool") == "{True,False}"


def test_every_config_field_has_a_type_default_and_meaning():
    rows = field_rows(get_config("quick"))
    n = sum(
        len(dataclasses.fields(f.default))
        for f in dataclasses.fields(Config)
        if dataclasses.is_dataclass(f.default)
    )
    assert len(rows) == n
    for flag, kind, default, doc in rows:
        assert flag.startswith("--") and kind and default, flag
        assert len(doc.split()) >= 2, f"{flag} has no meaning in symjax/config.py"
        assert "[" not in kind or "..." in kind or " " in kind, (flag, kind)


def test_help_lists_the_named_presets_defaults():
    quick = symjax_cli("train", "--help")
    paper = symjax_cli("train", "--preset", "paper", "--help")
    assert quick.returncode == paper.returncode == 0
    assert "--train.lr FLOAT  (default: 0.001)" in quick.stdout
    assert "--train.lr FLOAT  (default: 0.0001)" in paper.stdout
    assert "Adam learning rate" in quick.stdout


def test_agent_commands_take_the_agents_preset_and_refuse_another(debug_run, tmp_path):
    _, root, _, _ = debug_run
    agent = str(root / "t2" / "agent")
    out = tmp_path / "p"
    res = symjax_cli("plan", "--preset", "quick", "--agent", agent, "--out", str(out))
    refused(res, "made with --preset debug", "--preset debug")
    assert not out.exists()
    res = symjax_cli("plan", "--agent", agent, "--out", str(out), "--quiet")
    assert res.returncode == 0, res.stderr[-2000:]
    assert "error" in res.stdout  # Task 1's score
    assert (out / "config.json").exists()
    assert '"preset": "debug"' in (out / "config.json").read_text()


def test_a_failed_command_leaves_no_empty_folder(tmp_path):
    out = tmp_path / "a" / "b" / "plan"
    refused(symjax_cli("plan", "--agent", str(tmp_path / "none"), "--out", str(out)), "agent")
    assert list(tmp_path.iterdir()) == []
