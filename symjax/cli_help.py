"""Help text for the config overrides: every field's flag, type, default and meaning."""

from __future__ import annotations

import dataclasses
import re
import shutil
import textwrap

from symjax.config import Config

_SCALARS = {"int": "INT", "float": "FLOAT", "str": "STR", "bool": "{True,False}"}


def type_label(annotation: str) -> str:
    """A field's annotation (a string under postponed evaluation) as the values its flag takes:
    'tuple[float, float]' -> 'FLOAT FLOAT', 'tuple[str, ...]' -> 'STR [STR ...]',
    'int | None' -> 'INT|None'."""
    annotation = annotation.replace(" ", "")
    m = re.fullmatch(r"tuple\[(\w+),\.\.\.\]", annotation)
    if m:
        one = _SCALARS.get(m.group(1), m.group(1).upper())
        return f"{one} [{one} ...]"
    m = re.fullmatch(r"tuple\[([\w,]+)\]", annotation)
    if m:
        return " ".join(_SCALARS.get(t, t.upper()) for t in m.group(1).split(","))
    return "|".join(_SCALARS.get(t, t) for t in annotation.split("|"))


def _value(v) -> str:
    if isinstance(v, tuple):
        return " ".join(str(x) for x in v) if v else "(none)"
    return str(v)


def field_doc(cls: type, name: str) -> str:
    """The field's meaning: the comment beside (or above) it in symjax/config.py, as tyro reads
    it for its own help."""
    from tyro import _docstrings

    return " ".join((_docstrings.get_field_docstring(cls, name, ()) or "").split())


def field_rows(cfg: Config) -> list[tuple[str, str, str, str]]:
    """(flag, type, default, meaning) of every overridable field, defaults taken from `cfg`."""
    rows = []
    for sec in dataclasses.fields(Config):
        section = getattr(cfg, sec.name)
        if not dataclasses.is_dataclass(section):
            continue
        for f in dataclasses.fields(section):
            rows.append(
                (
                    f"--{sec.name}.{f.name.replace('_', '-')}",
                    type_label(str(f.type)),
                    _value(getattr(section, f.name)),
                    field_doc(type(section), f.name),
                )
            )
    return rows


def overrides_help(cfg: Config) -> str:
    """The epilog of every command that takes a config: one entry per field."""
    width = min(max(shutil.get_terminal_size((100, 24)).columns, 60), 120)
    lines = [
        f"config overrides, after the flags (defaults of --preset {cfg.preset}; tuples take "
        "several values), e.g. --train.lr 1e-3 --sim.workspace-x 0.4 0.9:"
    ]
    for flag, kind, default, doc in field_rows(cfg):
        lines.append(f"  {flag} {kind}  (default: {default})")
        lines += textwrap.wrap(doc, width, initial_indent="      ", subsequent_indent="      ")
    return "\n".join(lines)
