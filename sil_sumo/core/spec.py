"""What determines one episode: ``EpisodeSpec`` (same spec -> identical result row).

The spec travels from the commands through the batch machinery to the simulation worker, so it
lives in the bottom layer that all of them share.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: The fields that name one episode, in key order: a result store holds one row per key.
EPISODE_KEY: tuple[str, ...] = ("scenario", "direction", "mode", "protocol", "policy", "seed", "episode")


class EpisodeKeyed:
    """An object with the ``EPISODE_KEY`` fields (``EpisodeSpec``, ``EpisodeResult``)."""

    scenario: str
    direction: str
    mode: str
    protocol: str
    policy: str
    seed: int
    episode: int

    def key(self) -> tuple:
        """The episode's key: its ``EPISODE_KEY`` fields' values, in that order."""
        return (self.scenario, self.direction, self.mode, self.protocol, self.policy, self.seed, self.episode)


@dataclass(frozen=True)
class EpisodeSpec(EpisodeKeyed):
    """Everything that determines one episode (same spec -> identical result row).

    ``scenario``: a scenario name or .toml path; ``direction``: 'l2r' or 'r2l'; ``mode``: the
    traffic mode ('replay', 'reactive', 'hybrid'); ``policy``: a ``policies.REGISTRY`` name;
    ``seed`` and ``episode``: which start (time s, lane, speed m/s) is drawn. The rest below.
    """

    scenario: str
    direction: str
    mode: str
    policy: str
    seed: int
    episode: int
    #: Policy options (e.g. {'rules': 'rules/sil_rules.pl'}), as sorted (key, value) pairs.
    policy_options: tuple[tuple[str, Any], ...] = ()
    #: Real data folder, or '' for the synthetic stand-in.
    data_dir: str = ""
    #: Per-step explanations / FCD output folder, or '' for none.
    record_dir: str = ""
    fcd: bool = False
    explain: bool = False
    #: Evaluation protocol: 'strict' (ours, the default) or 'paper' (the authors' loop).
    protocol: str = "strict"
    #: What the rows are made from besides the key, as sorted (name, value) pairs (``run_inputs``).
    inputs: tuple[tuple[str, Any], ...] = ()
    #: Paper protocol only: the R2L lateral sign, 'fixed' or 'as-coded' (``names.PAPER_R2L_SIGNS``).
    paper_r2l_sign: str = "fixed"
    #: Judge every step with RSS (ad-rss; sil_sumo.episode.rss): the row gets the rss_* fields.
    rss: bool = False
    #: The SIL rule file's bytes as the command read them once at the start (b'': read the file):
    #: every episode of a run uses the same rules, whose sha256 the rows record.
    rules_bytes: bytes = b""


def spec_inputs(spec: EpisodeSpec) -> dict[str, Any]:
    """The inputs a row of ``spec`` records (and a rerun must match): ``spec.inputs`` + protocol
    (+ the R2L sign under the paper protocol: it changes R2L rows without changing their key;
    + ``rss``: rows with and without the RSS judge do not mix in one store)."""
    protocol = getattr(spec, "protocol", "strict")
    out = {"protocol": protocol, **({"paper_r2l_sign": spec.paper_r2l_sign} if protocol == "paper" else {}),
           **dict(spec.inputs)}
    if getattr(spec, "rss", False):
        out["rss"] = True
    return out
