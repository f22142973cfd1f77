"""Interaction dataset on disk: compressed .npz shards plus manifest.json (schema version 1)."""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import os
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

from symjax.io import atomic_write, write_json
from symjax.lock import acquire

SCHEMA_VERSION = 1
MANIFEST = "manifest.json"

# name -> (dtype, shape after the leading N); None is T for trajectories and K for params.
ARRAY_SPECS: dict[str, tuple[str, tuple]] = {
    "depth": ("float32", (64, 64)),
    "actions": ("float32", (None, 7)),
    "effects": ("float32", (None, 7)),
    "positions": ("float32", (None, 3)),
    "init_pos": ("float32", (3,)),
    "object": ("int32", ()),
    "primitive": ("int32", ()),
    "params": ("float32", (None,)),
    "seed": ("int64", ()),
}
# Keys that decide whether an existing directory holds the same dataset as a new writer.
_IDENTITY_KEYS = ("schema_version", "objects", "files", "plan", "T", "K", "primitives", "config")
_RESERVED_KEYS = ("schema_version", "shards", "complete")


class DatasetError(ValueError):
    """A dataset file or directory is missing, corrupt, or inconsistent; the message says which."""


def shard_name(index: int) -> str:
    """File name of shard `index`, e.g. 'shard-00000.npz'."""
    return f"shard-{index:05d}.npz"


def _jsonable(obj: Any, where: str) -> Any:
    """Round-trips through JSON so in-memory manifests equal what is on disk (tuples -> lists)."""

    def default(x: Any) -> Any:
        if isinstance(x, np.generic):
            return x.item()
        if isinstance(x, np.ndarray):
            return x.tolist()
        raise TypeError(f"{type(x).__name__} is not JSON-serialisable")

    try:
        return json.loads(json.dumps(obj, default=default, allow_nan=False))
    except (TypeError, ValueError) as err:
        raise DatasetError(f"{where}: manifest content is not JSON-able: {err}") from err


def _check_arrays(
    arrays: dict[str, np.ndarray],
    where: str,
    T: int | None = None,
    K: int | None = None,
    cast: bool = False,
) -> dict[str, np.ndarray]:
    """Validates names, dtypes, shapes and finiteness; with `cast`, converts lossless-ish dtypes."""
    missing = sorted(set(ARRAY_SPECS) - set(arrays))
    extra = sorted(set(arrays) - set(ARRAY_SPECS))
    if missing:
        raise DatasetError(f"{where}: missing array(s) {missing}")
    if extra:
        raise DatasetError(f"{where}: unexpected array(s) {extra}; allowed: {sorted(ARRAY_SPECS)}")
    dims = {"T": T, "K": K}
    n = None
    out = {}
    for name, (dtype, trailing) in ARRAY_SPECS.items():
        a = np.asarray(arrays[name])
        want = np.dtype(dtype)
        if a.dtype != want:
            a = _cast(a, want, name, where) if cast else None
            if a is None:
                got = np.asarray(arrays[name]).dtype
                raise DatasetError(f"{where}: array '{name}' has dtype {got}, expected {dtype}")
        sym = "K" if name == "params" else "T"
        if a.ndim != 1 + len(trailing):
            want_shape = ", ".join(["N", *(str(d or sym) for d in trailing)])
            raise DatasetError(
                f"{where}: array '{name}' has shape {a.shape}, expected [{want_shape}]"
            )
        if n is None:
            n = a.shape[0]
        elif a.shape[0] != n:
            raise DatasetError(f"{where}: array '{name}' has {a.shape[0]} rows, others have {n}")
        for axis, (got, fixed) in enumerate(zip(a.shape[1:], trailing, strict=True), start=1):
            label = ""
            if fixed is None:
                dims[sym] = got if dims[sym] is None else dims[sym]
                fixed, label = dims[sym], f" ({sym})"
            if got != fixed:
                raise DatasetError(
                    f"{where}: array '{name}' has size {got} on axis {axis}, "
                    f"expected {fixed}{label}"
                )
        if want.kind == "f" and not np.isfinite(a).all():
            raise DatasetError(f"{where}: array '{name}' holds NaN or inf values")
        out[name] = a
    return out


def _cast(a: np.ndarray, want: np.dtype, name: str, where: str) -> np.ndarray | None:
    """float->float32 and int->int32/int64 when the values survive; None when not allowed."""
    if want.kind == "f" and a.dtype.kind == "f":
        return a.astype(want)  # an overflow to inf is caught by the finiteness check
    if want.kind == "i" and a.dtype.kind in "iu":
        info = np.iinfo(want)
        if a.size and (a.min() < info.min or a.max() > info.max):
            raise DatasetError(f"{where}: array '{name}' has values outside the {want} range")
        return a.astype(want)
    return None


class DatasetWriter:
    """Writes shards atomically and keeps manifest.json in step; resumable."""

    def __init__(self, out_dir: str | os.PathLike, manifest_base: dict) -> None:
        self.out_dir = Path(out_dir)
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._path = self.out_dir / MANIFEST
        for key in ("config", "objects", "plan", "T", "K"):
            if key not in manifest_base:
                raise DatasetError(f"{self._path}: manifest_base lacks required key '{key}'")
        base = _jsonable(dict(manifest_base), str(self._path))
        for key in _RESERVED_KEYS:
            base.pop(key, None)
        base["schema_version"] = SCHEMA_VERSION
        T, K = base["T"], base["K"]
        if not (isinstance(T, int) and isinstance(K, int) and T >= 1 and K >= 0):
            raise DatasetError(f"{self._path}: need int T >= 1 and K >= 0, got T={T!r}, K={K!r}")
        # one writer per dataset: a second would delete the first's temporary files below
        acquire(self.out_dir)
        for stray in self.out_dir.glob("*.tmp*"):  # left by an interrupted run
            if stray.is_file():
                stray.unlink()
        if self._path.exists():
            old = read_manifest(self._path)
            for key in _IDENTITY_KEYS:
                if old.get(key) != base.get(key):
                    raise DatasetError(_difference(self.out_dir, key, old.get(key), base.get(key)))
            self._manifest = old
        else:
            self._manifest = {**base, "complete": False, "shards": []}
            write_json(self._path, self._manifest, newline=True)

    @property
    def manifest(self) -> dict:
        return self._manifest

    def done(self) -> set[int]:
        """Indices of shards that are listed in the manifest and present (non-empty) on disk."""
        out = set()
        for entry in self._manifest["shards"]:
            f = self.out_dir / entry["file"]
            if f.is_file() and f.stat().st_size > 0:
                out.add(int(entry["index"]))
        return out

    def write_shard(self, index: int, arrays: dict[str, np.ndarray]) -> dict:
        """Validates, writes shard `index` atomically, lists it in the manifest; returns the
        entry."""
        if not isinstance(index, (int, np.integer)) or isinstance(index, bool) or index < 0:
            raise DatasetError(f"{self.out_dir}: shard index must be an int >= 0, got {index!r}")
        index = int(index)
        path = self.out_dir / shard_name(index)
        m = self._manifest
        arrays = _check_arrays(arrays, str(path), T=m["T"], K=m["K"], cast=True)
        atomic_write(path, lambda f: np.savez_compressed(f, **arrays))
        entry = {
            "file": path.name,
            "index": index,
            "rows": int(arrays["object"].shape[0]),
            "sha256": hashlib.sha256(path.read_bytes()).hexdigest(),
        }
        shards = [e for e in m["shards"] if e["index"] != index] + [entry]
        m["shards"] = sorted(shards, key=lambda e: e["index"])
        m["complete"] = False
        write_json(self._path, m, newline=True)
        return entry

    def finalize(self, extra: dict) -> dict:
        """Merges `extra` (e.g. stats, counts) into the manifest and marks the dataset complete."""
        extra = _jsonable(dict(extra), str(self._path))
        clash = sorted(set(extra) & set(_RESERVED_KEYS + _IDENTITY_KEYS))
        if clash:
            raise DatasetError(f"{self._path}: finalize may not override key(s) {clash}")
        self._manifest.update(extra)
        self._manifest["complete"] = True
        write_json(self._path, self._manifest, newline=True)
        return self._manifest


def _difference(out_dir: Path, key: str, old: Any, new: Any) -> str:
    msg = f"{out_dir} holds a different dataset: '{key}' differs"
    if isinstance(old, dict) and isinstance(new, dict):
        keys = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        msg += f" (in {', '.join(map(repr, keys[:8]))}{', ...' if len(keys) > 8 else ''})"
    else:
        msg += f" (existing {old!r}, new {new!r})"
    return msg + "; use another --out or delete the directory"


def read_manifest(path: str | os.PathLike) -> dict:
    """Reads manifest.json from a dataset directory or the file itself and checks its version."""
    path = Path(path)
    if path.is_dir():
        path = path / MANIFEST
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise DatasetError(f"{path}: no manifest (not a dataset directory?)") from None
    except OSError as err:
        raise DatasetError(f"{path}: cannot read manifest: {err}") from err
    try:
        m = json.loads(text)
    except json.JSONDecodeError as err:
        raise DatasetError(f"{path}: manifest is not valid JSON: {err}") from err
    if not isinstance(m, dict):
        raise DatasetError(f"{path}: manifest is not a JSON object")
    if m.get("schema_version") != SCHEMA_VERSION:
        raise DatasetError(
            f"{path}: schema_version is {m.get('schema_version')!r}, "
            f"this code reads version {SCHEMA_VERSION}"
        )
    if not isinstance(m.get("shards"), list):
        raise DatasetError(f"{path}: manifest has no 'shards' list")
    for i, e in enumerate(m["shards"]):
        if not _entry_ok(e):
            raise DatasetError(
                f"{path}: shard entry {i} is not {{'file', int 'index', int 'rows', 'sha256'}} "
                f"(a damaged manifest): delete {path.parent} and run collect again"
            )
    return m


def _entry_ok(e: Any) -> bool:
    def whole(x: Any) -> bool:
        return type(x) is int and x >= 0

    return (
        isinstance(e, dict)
        and whole(e.get("index"))
        and whole(e.get("rows"))
        and isinstance(e.get("file"), str)
        and isinstance(e.get("sha256"), str)
    )


def load_shard(
    path: str | os.PathLike, entry: dict | None = None, verify: bool = True
) -> dict[str, np.ndarray]:
    """Loads one shard without pickle; with `entry` and `verify`, checks its sha256 and rows."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except OSError as err:
        raise DatasetError(f"{path}: cannot read shard: {err}") from err
    if entry is not None and verify:
        digest = hashlib.sha256(data).hexdigest()
        if digest != entry.get("sha256"):
            raise DatasetError(f"{path}: sha256 mismatch with the manifest (corrupt or changed)")
    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            arrays = {name: z[name] for name in z.files}
    except (ValueError, OSError, EOFError, KeyError, zipfile.BadZipFile, zlib.error) as err:
        # np.load refuses object arrays with a ValueError, which lands here as well.
        raise DatasetError(f"{path}: corrupt or unreadable shard: {err}") from err
    arrays = _check_arrays(arrays, str(path))
    if entry is not None and arrays["object"].shape[0] != entry.get("rows"):
        raise DatasetError(
            f"{path}: {arrays['object'].shape[0]} rows, manifest says {entry.get('rows')}"
        )
    return arrays


@dataclasses.dataclass(frozen=True, eq=False)
class Dataset:
    """A loaded dataset: the manifest and the arrays of all shards concatenated in index order."""

    manifest: dict
    arrays: dict[str, np.ndarray]

    @property
    def n(self) -> int:
        return int(self.arrays["object"].shape[0])

    @property
    def T(self) -> int:
        return int(self.manifest["T"])

    @property
    def K(self) -> int:
        return int(self.manifest["K"])

    @property
    def objects(self) -> list[str]:
        return list(self.manifest["objects"])


def _check_plan(m: dict, entries: list, where: Path, complete: bool) -> dict[int, tuple]:
    """The manifest's collect plan as {index: (object name, rows)}; the shard list must be the
    plan's (all of it when the dataset must be complete). Every dataset has one: a manifest
    without it is refused, not loaded unchecked."""
    if "plan" not in m:
        raise DatasetError(
            f"{where}: the manifest has no collect 'plan' (damaged, or not written by collect), so "
            f"its shard list cannot be checked: delete {where.parent} and run collect again"
        )
    try:
        planned = {int(i): (str(name), int(rows)) for i, name, rows in m["plan"]}
    except (TypeError, ValueError):
        raise DatasetError(f"{where}: the manifest's 'plan' is malformed") from None
    listed = {int(e["index"]) for e in entries}
    if extra := sorted(listed - set(planned)):
        raise DatasetError(f"{where}: shard(s) {extra} are not in the collect plan")
    if complete and (missing := sorted(set(planned) - listed)):
        raise DatasetError(
            f"{where}: shard(s) {missing} of the collect plan are not listed (rows lost); "
            "run collect again to resume"
        )
    unknown = {name for name, _ in planned.values()} - set(m["objects"])
    if unknown:
        raise DatasetError(f"{where}: the plan names objects {sorted(unknown)} not in 'objects'")
    return planned


def load_dataset(
    path: str | os.PathLike, verify: bool = True, require_complete: bool = True
) -> Dataset:
    """Loads and checks every shard listed in the manifest of the dataset directory `path`."""
    root = Path(path)
    m = read_manifest(root)
    where = root / MANIFEST
    if require_complete and not m.get("complete", False):
        raise DatasetError(f"{where}: dataset is incomplete (interrupted; run collect to resume)")
    T, K, objects = m.get("T"), m.get("K"), m.get("objects")
    if not isinstance(T, int) or not isinstance(K, int) or not isinstance(objects, list):
        raise DatasetError(f"{where}: manifest lacks int 'T', int 'K' or an 'objects' list")
    entries = sorted(m["shards"], key=lambda e: e["index"])
    if len({e["index"] for e in entries}) != len(entries):
        raise DatasetError(f"{where}: a shard index is listed twice")
    planned = _check_plan(m, entries, where, require_complete)
    parts = []
    for entry in entries:
        if entry.get("file") != shard_name(entry["index"]):
            raise DatasetError(
                f"{where}: shard {entry['index']} is listed as file {entry.get('file')!r}, "
                f"expected {shard_name(entry['index'])!r}"
            )
        f = root / entry["file"]
        if not f.is_file():
            raise DatasetError(f"{f}: shard listed in the manifest is missing")
        arrays = load_shard(f, entry, verify=verify)
        # load_shard made the T axes agree within the shard; compare them with the manifest.
        if (arrays["actions"].shape[1], arrays["params"].shape[1]) != (T, K):
            raise DatasetError(
                f"{f}: arrays have T={arrays['actions'].shape[1]}, "
                f"K={arrays['params'].shape[1]}; manifest says T={T}, K={K}"
            )
        obj = arrays["object"]
        if obj.size and (obj.min() < 0 or obj.max() >= len(objects)):
            raise DatasetError(f"{f}: array 'object' holds indices outside 0..{len(objects) - 1}")
        if entry["index"] in planned:
            name, rows = planned[entry["index"]]
            if len(obj) != rows or (obj.size and {objects[i] for i in np.unique(obj)} != {name}):
                raise DatasetError(
                    f"{f}: holds {len(obj)} rows of {sorted({objects[i] for i in set(obj)})}; "
                    f"the collect plan puts {rows} rows of {name!r} there"
                )
        parts.append(arrays)
    if not parts:  # an empty dataset still has the right shapes
        dim = {"T": T, "K": K}
        shape = {
            k: (0, *(d or dim["K" if k == "params" else "T"] for d in s))
            for k, (_, s) in ARRAY_SPECS.items()
        }
        parts = [{k: np.zeros(shape[k], dt) for k, (dt, _) in ARRAY_SPECS.items()}]
    cat = {k: np.concatenate([p[k] for p in parts]) for k in ARRAY_SPECS}
    return Dataset(m, cat)
