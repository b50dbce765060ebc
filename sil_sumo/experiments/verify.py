"""``verify STORE``: do the stored rows reproduce with the installed code?

A sample of stored keys, spread over the store's cells (mode, protocol, scenario, direction,
policy), is rerun with the installed code into a temporary store (``batch.execute``, so the
store itself is never written) and compared field by field with the stored rows. Fields that
do not depend on the spec are left out (``VOLATILE``); a stored collision trace may have been
shortened (``report --compact``), so traces are left out of the comparison of ``extra``.
"""
from __future__ import annotations

import hashlib
import json
import tempfile
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

from sil_sumo.cache import data_dir_from, ensure_converted, read_meta
from sil_sumo.core.errors import SilSumoError
from sil_sumo.core.names import NEURAL_POLICIES, PAPER_R2L_SIGNS
from sil_sumo.core.provenance import code_provenance, compared, describe_code
from sil_sumo.core.scenario import load_scenario
from sil_sumo.core.spec import EpisodeSpec
from sil_sumo.experiments.batch import execute
from sil_sumo.experiments.inputs import row_inputs, run_inputs
from sil_sumo.experiments.store import EPISODES_FILE, ResultStore
from sil_sumo.metrics import episode_key
from sil_sumo.policies.neural import default_checkpoint
from sil_sumo.policies.sil import read_rules_file

#: Row fields that are not a function of the spec (wall time) or are compared separately.
VOLATILE: tuple[str, ...] = ("wall_s", "inputs")
#: Keys of ``extra.collision`` left out: the trace may have been shortened after the run.
TRACE_KEYS: tuple[str, ...] = ("trace", "trace_shortened_from")
#: Sample size when none is given.
DEFAULT_SAMPLE = 20
#: Where ``verify --write`` keeps its output in the store (``report`` links it).
VERIFY_FILE = "verify.md"


def cell_of(row: dict[str, Any]) -> tuple[str, ...]:
    """The cell of a row: (mode, protocol, scenario, direction, policy)."""
    return (row["mode"], row.get("protocol", "strict"), str(row["scenario"]), row["direction"], row["policy"])


def sample_rows(rows: Sequence[dict[str, Any]], n: int) -> list[dict[str, Any]]:
    """``n`` finished rows spread over the cells: each cell gets n // cells (the first cells in
    sorted order one more), evenly spaced over its (seed, episode) order; with fewer than one
    per cell, evenly spaced cells get one each."""
    by: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for r in rows:
        if r.get("status") == "ok":
            by.setdefault(cell_of(r), []).append(r)
    cells = sorted(by)
    if not cells or n <= 0:
        return []
    if n < len(cells):
        cells = [cells[int((j + 0.5) * len(cells) / n)] for j in range(n)]
    quota = {c: n // len(cells) + (1 if i < n % len(cells) else 0) for i, c in enumerate(cells)}
    out: list[dict[str, Any]] = []
    for c in cells:
        rs = sorted(by[c], key=lambda r: (r["seed"], r["episode"]))
        q = min(quota[c], len(rs))
        out += [rs[int((j + 0.5) * len(rs) / q)] for j in range(q)]
    return out


def comparable(row: dict[str, Any]) -> dict[str, Any]:
    """The fields of a row that a rerun must reproduce (``extra`` without collision traces)."""
    out = {k: v for k, v in row.items() if k not in VOLATILE}
    extra = dict(out.get("extra") or {})
    if isinstance(extra.get("collision"), dict):
        extra["collision"] = {k: v for k, v in extra["collision"].items() if k not in TRACE_KEYS}
    extra.pop("traceback", None)
    out["extra"] = extra
    return json.loads(json.dumps(out, sort_keys=True, default=float))   # inf/nan as stored


@dataclass
class Verification:
    """What ``verify`` found."""

    sampled: int = 0
    #: key -> why it could not be rerun (rules or checkpoint not available...).
    skipped: dict[tuple, str] = field(default_factory=dict)
    #: field -> [identical, different]
    fields: dict[str, list[int]] = field(default_factory=dict)
    #: field -> up to 3 (key, stored, now)
    examples: dict[str, list[tuple[tuple, Any, Any]]] = field(default_factory=dict)
    identical_rows: int = 0
    rerun: int = 0
    #: Non-code inputs that differ between the stored rows and the installed setup.
    input_diffs: dict[str, int] = field(default_factory=dict)
    stored_code: dict[str, int] = field(default_factory=dict)
    #: cell (``cell_of``) -> [identical rows, rerun rows]
    cells: dict[tuple[str, ...], list[int]] = field(default_factory=dict)
    #: field -> rows whose stored version does not have it (a metric added after they were made).
    not_stored: dict[str, int] = field(default_factory=dict)
    #: ``--rules FILE``: (the file, its sha256, rows rerun with it).
    rules: tuple[str, str, int] | None = None

    @property
    def ok(self) -> bool:
        return self.rerun > 0 and self.identical_rows == self.rerun

    def lines(self) -> list[str]:
        """The report, one line per field."""
        mine = code_provenance()
        out = [f"installed code: {describe_code(mine)}",
               "stored rows' code: " + "; ".join(f"{k}: {n}" for k, n in sorted(self.stored_code.items())),
               f"sampled {self.sampled} stored keys; rerun {self.rerun}; skipped {len(self.skipped)}"]
        if self.rules is not None:
            out.insert(2, f"SIL rules: {self.rules[0]} (sha256 {self.rules[1][:12]}, the stored rows' rule base), "
                          f"used for {self.rules[2]} rows instead of the installed rules")
        for key, why in sorted(self.skipped.items()):
            out.append(f"  skipped {'/'.join(map(str, key))}: {why}")
        if self.input_diffs:
            out.append("non-code inputs that differ from the installed setup (rows: "
                       + ", ".join(f"{k} {n}" for k, n in sorted(self.input_diffs.items())) + ")")
        width = max((len(f) for f in self.fields), default=5)
        for f in sorted(self.fields):
            same, diff = self.fields[f]
            out.append(f"  {f:<{width}}  {'identical' if not diff else 'DIFFERENT'}  ({same} identical, {diff} different)")
            for key, a, b in self.examples.get(f, []):
                out.append(f"      {'/'.join(map(str, key))}: stored {_short(a)} -> now {_short(b)}")
        if self.not_stored:
            out.append("fields the stored rows do not have (added to the rows later; not compared): "
                       + ", ".join(f"{k} ({n} rows)" for k, n in sorted(self.not_stored.items())))
        if self.cells:
            out.append("rows identical per cell (mode, protocol, scenario, direction, policy):")
            for c, (same, n) in sorted(self.cells.items()):
                out.append(f"  {' '.join(c)}: {same} of {n}")
        out.append(f"{self.identical_rows} of {self.rerun} rerun rows identical in every field, with "
                   f"{describe_code(mine)}" + ("" if self.ok else " -> DIFFERENT" if self.rerun else " -> nothing verified"))
        return out


def _short(v: Any) -> str:
    s = json.dumps(v, sort_keys=True, default=str)
    return s if len(s) <= 80 else s[:77] + "..."


def _diff_fields(a: Any, b: Any, prefix: str) -> dict[str, bool | None]:
    """field -> identical, one level into ``extra``; None for a top-level field that the stored
    row ``a`` does not have at all (a metric added to the rows after it was made)."""
    if prefix == "" and isinstance(a, dict):
        out: dict[str, bool | None] = {}
        for k in sorted(set(a) | set(b)):
            if k == "extra":
                out.update(_diff_fields(a.get(k) or {}, b.get(k) or {}, "extra."))
            else:
                out[k] = None if k not in a else a.get(k) == b.get(k)
        return out
    return {prefix + k: a.get(k) == b.get(k) for k in sorted(set(a) | set(b))}


def spec_of(row: dict[str, Any], inputs_now: Callable[[dict[str, Any]], dict[str, Any]],
            rules_bytes: bytes = b"") -> tuple[EpisodeSpec | None, str]:
    """The spec that reruns ``row`` with the installed code, or (None, why not). ``rules_bytes``:
    a SIL rule base to use instead of the installed one when its hash is the row's."""
    have = row_inputs(row)
    opts: dict[str, Any] = json.loads(have["policy_options"]) if have.get("policy_options") else {}
    data = str(have.get("data", ""))
    data_dir = data[len("real: "):].split(", ")[0] if data.startswith("real: ") else ""
    spec = EpisodeSpec(row["scenario"], row["direction"], row["mode"], row["policy"], int(row["seed"]),
                       int(row["episode"]), policy_options=tuple(sorted(opts.items())), data_dir=data_dir,
                       protocol=row.get("protocol", "strict"),
                       paper_r2l_sign=str(have.get("paper_r2l_sign", PAPER_R2L_SIGNS[0])))
    now = inputs_now(row)
    if rules_bytes and row["policy"] == "sil" and have.get("rules_sha256") == hashlib.sha256(rules_bytes).hexdigest():
        now = {**now, "rules_sha256": have["rules_sha256"]}
        spec = replace(spec, rules_bytes=rules_bytes)
    for k in ("rules_sha256", "checkpoint_sha256"):
        if k in have and have[k] != now.get(k):
            what = k.split("_")[0]
            if now.get(k) == "missing":
                return None, f"no {what} file here (sha256 {str(have[k])[:12]} stored)"
            return None, f"{what} file differs from the installed one ({str(have[k])[:12]} stored)"
    now = {k: v for k, v in now.items() if k not in ("protocol", "paper_r2l_sign")}
    return replace(spec, inputs=tuple(sorted(now.items()))), ""


def _has_rows(d: Path) -> bool:
    return (d / EPISODES_FILE).is_file() or (d / (EPISODES_FILE + ".gz")).is_file()


def stored_rows(store_dir: Path) -> list[dict[str, Any]]:
    """The rows of a store, or of every store directly inside ``store_dir`` (e.g. results/safety/*)."""
    if not store_dir.is_dir():
        raise SilSumoError(f"{store_dir}: no such results folder")
    dirs = [store_dir] if _has_rows(store_dir) else sorted(d for d in store_dir.iterdir() if d.is_dir() and _has_rows(d))
    rows = [r for d in dirs for r in ResultStore(d).all_rows()]
    if not rows:
        raise SilSumoError(f"{store_dir}: no stored episode rows ({EPISODES_FILE}) in it or its sub-folders")
    return rows


def verify_store(store_dir: str | Path, sample: int = DEFAULT_SAMPLE, workers: int = 1,
                 on_result: Callable[[Any], None] | None = None,
                 rules_file: str | Path | None = None) -> Verification:
    """Rerun ``sample`` stored keys of ``store_dir`` (a store, or a folder of stores) with the
    installed code and compare. ``rules_file``: the SIL rule base the rows were made with, when it
    is not the installed one (used only for rows whose recorded rules hash is that file's)."""
    rows = stored_rows(Path(store_dir))
    v = Verification()
    rules_bytes = read_rules_file(rules_file) if rules_file is not None else b""
    for r in rows:
        label = describe_code(row_inputs(r))
        v.stored_code[label] = v.stored_code.get(label, 0) + 1
    picked = sample_rows(rows, sample)
    v.sampled = len(picked)
    cache: dict[tuple[str, str, str], dict[str, Any]] = {}

    def inputs_now(row: dict[str, Any]) -> dict[str, Any]:
        have = row_inputs(row)
        key = (row["scenario"], row["policy"], str(have.get("data", "")))
        if key not in cache:
            sc = load_scenario(row["scenario"])
            data = str(have.get("data", ""))
            dd = data[len("real: "):].split(", ")[0] if data.startswith("real: ") else None
            meta = read_meta(ensure_converted(sc, data_dir_from(dd), quiet=True))
            ckpt = None
            if row["policy"] in NEURAL_POLICIES:
                path = default_checkpoint(row["policy"], sc, dd)
                ckpt = path if path.is_file() else None
            opts = json.loads(have["policy_options"]) if have.get("policy_options") else {}
            now = run_inputs(sc, meta, row["policy"], opts, ckpt)
            if row["policy"] in NEURAL_POLICIES and ckpt is None:
                now["checkpoint_sha256"] = "missing"
            cache[key] = now
        return {"protocol": row.get("protocol", "strict"), **cache[key]}

    specs: list[EpisodeSpec] = []
    stored: dict[tuple, dict[str, Any]] = {}
    for r in picked:
        spec, why = spec_of(r, inputs_now, rules_bytes)
        key = episode_key(r)
        if spec is None:
            v.skipped[key] = why
            continue
        for k, val in compared(row_inputs(r)).items():
            if k not in ("code_sha256", "package_version", "paper_r2l_sign") and inputs_now(r).get(k) != val:
                v.input_diffs[k] = v.input_diffs.get(k, 0) + 1
        specs.append(spec)
        stored[spec.key()] = r
    if rules_file is not None:
        v.rules = (str(rules_file), hashlib.sha256(rules_bytes).hexdigest(), sum(1 for s in specs if s.rules_bytes))
    with tempfile.TemporaryDirectory(prefix="sil_sumo_verify_") as tmp:
        scratch = ResultStore(tmp)
        execute(specs, scratch, workers=workers, on_result=on_result)
        for spec in specs:
            new = scratch.rows.get(spec.key())
            if new is None:
                v.skipped[spec.key()] = "not rerun"
                continue
            v.rerun += 1
            same_all = True
            for f, same in _diff_fields(comparable(stored[spec.key()]), comparable(new), "").items():
                if same is None:
                    v.not_stored[f] = v.not_stored.get(f, 0) + 1
                    continue
                counts = v.fields.setdefault(f, [0, 0])
                counts[0 if same else 1] += 1
                if not same:
                    same_all = False
                    ex = v.examples.setdefault(f, [])
                    if len(ex) < 3:
                        a, b = comparable(stored[spec.key()]), comparable(new)
                        if f.startswith("extra."):
                            a, b, name = a["extra"], b["extra"], f[len("extra."):]
                        else:
                            name = f
                        ex.append((spec.key(), a.get(name), b.get(name)))
            v.identical_rows += int(same_all)
            counts = v.cells.setdefault(cell_of(stored[spec.key()]), [0, 0])
            counts[0] += int(same_all)
            counts[1] += 1
    return v


def write_verification(store_dir: str | Path, text: str) -> Path:
    """Keep ``verify``'s output as STORE/verify.md (a code block; temporary file, then rename)."""
    path = Path(store_dir) / VERIFY_FILE
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text("# Verification of the stored rows against the installed code\n\n"
                   "Made by `python -m sil_sumo verify ... --write`.\n\n```\n" + text + "\n```\n", encoding="utf-8")
    tmp.replace(path)
    return path


__all__ = ["VERIFY_FILE", "write_verification", "DEFAULT_SAMPLE", "Verification", "cell_of", "comparable", "sample_rows", "spec_of", "verify_store"]
