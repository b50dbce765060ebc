"""What a batch's rows are made from (their ``inputs``), besides their key: the scenario file,
the data source and its hash, the converter, the replay check, the rules or checkpoint, the
policy options and the code (``core.provenance``). A rerun into a store must match them
(``ResultStore.check_inputs``).
"""
from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

from converters.scenario_files import sha256_of
from sil_sumo.core.provenance import code_provenance
from sil_sumo.core.scenario import SCENARIOS_DIR, Scenario
from sil_sumo.core.schema import ScenarioMeta
from sil_sumo.policies.sil import DEFAULT_RULES

#: Files up to this size are hashed whole (sha256); larger ones by size + first and last MiB.
FULL_HASH_MAX_BYTES = 64 << 20


def row_inputs(row: dict[str, Any]) -> dict[str, Any]:
    """The inputs stored with a row (rows from before inputs were recorded: the strict protocol)."""
    return dict(row.get("inputs") or {"protocol": "strict"})


def file_hash(path: str | Path) -> str:
    """Content hash of one file: sha256 of the whole file up to ``FULL_HASH_MAX_BYTES``, else
    of its size + first MiB + last MiB (cheap for multi-GB data; a change that keeps the size and
    both ends is missed). 'missing' for a file that does not exist."""
    p = Path(path)
    if not p.is_file():
        return "missing"
    size = p.stat().st_size
    if size <= FULL_HASH_MAX_BYTES:
        return sha256_of(p)
    h = hashlib.sha256()
    with open(p, "rb") as f:
        h.update(f"size={size}".encode())
        h.update(f.read(1 << 20))
        f.seek(size - (1 << 20))
        h.update(f.read(1 << 20))
    return "partial:" + h.hexdigest()


def canonical_scenario(arg: str, scenario: Scenario) -> str:
    """One name per scenario: a shipped scenario (``highd_25``, ``scenarios/highd_25.toml``, its
    absolute path) or ``highd_NN`` is its name; any other .toml file its absolute path."""
    src = Path(scenario.source).resolve() if scenario.source is not None else None
    if src == (SCENARIOS_DIR / f"{scenario.name}.toml").resolve():
        return scenario.name
    if Path(arg).suffix != ".toml":
        return scenario.name           # highd_NN: the highd_25 protocol on recording NN
    return str(src)


def data_sha256(meta: ScenarioMeta) -> str:
    """A sha256 over the names and sha256 sums of a converted scenario's source files (meta.json)."""
    srcs = sorted((s.file, s.sha256) for s in meta.sources)
    return hashlib.sha256(json.dumps(srcs).encode()).hexdigest()


def run_inputs(scenario: Scenario, meta: ScenarioMeta, policy: str,
               options: dict[str, Any], checkpoint: str | Path | None = None) -> dict[str, Any]:
    """What the rows of a batch are made from, besides their key: the scenario file's hash
    (every parameter that changes behaviour lives in it), the data source ('synthetic' with
    the generator's seed, or the real folder) and a hash of the source files used (their sha256
    recorded in meta.json at conversion), the converter version, the replay check's outcome,
    the rules file's hash (SIL) or the checkpoint's (neural), the other policy options, and the
    code that runs them (``core.provenance.code_provenance``: version, source hash, git state)."""
    inputs: dict[str, Any] = dict(code_provenance())
    if scenario.source is not None:
        inputs["scenario_sha256"] = file_hash(scenario.source)
    if meta.synthetic:
        inputs["data"] = (f"synthetic (seed {scenario.data.synthetic_seed}, "
                          f"{scenario.data.synthetic_duration_s:g} s)")
    else:
        folders = sorted({str(Path(s.path).parent) for s in meta.sources if s.path})
        inputs["data"] = "real: " + ", ".join(folders)
    inputs["data_sha256"] = data_sha256(meta)
    inputs["converter_version"] = meta.converter_version
    inputs["replay_check"] = meta.replay_check
    inputs.update(policy_inputs(policy, options, checkpoint))
    return inputs


def policy_inputs(policy: str, options: dict[str, Any], checkpoint: str | Path | None = None) -> dict[str, Any]:
    """What a policy adds to a row's inputs: the rules file's hash (SIL), the checkpoint's
    (neural) and the other policy options (shared by ``run_inputs`` and the scenario suites)."""
    inputs: dict[str, Any] = {}
    opts = dict(options)
    if policy == "sil":
        inputs["rules_sha256"] = file_hash(opts.pop("rules", None) or DEFAULT_RULES)
    if checkpoint is not None:
        inputs["checkpoint_sha256"] = file_hash(checkpoint)
    opts.pop("checkpoint", None)
    if opts:
        inputs["policy_options"] = json.dumps(opts, sort_keys=True, default=str)
    return inputs
