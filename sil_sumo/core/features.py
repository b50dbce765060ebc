"""Numeric perception features and the threshold predicates learned over them.

The boolean predicate vector (``sil_sumo.core.predicates``) fixes its thresholds by hand (C = 15 m,
eta_v = 5 km/h). Learned rules may instead use a *threshold predicate* over one numeric feature
of the same perception, with the threshold chosen from data, e.g. ``frontGap_m_lt_23p5`` =
"the bumper gap to the front vehicle is below 23.5 m". The name carries the feature (with its
unit), the comparison and the value ('p' for the decimal point, a leading 'm' for minus), so a
rule file stays plain monadic Prolog that any reader can evaluate, and the policy computes the
predicate from the same perception (``threshold_value``).

Features, per sector of ``SECTORS`` (an empty sector takes the value an empty road gives):
``<sector>Gap_m`` bumper gap (``empty_distance_m`` if empty), ``<sector>Dv_mps`` = v_TV - v_AV
(0 if empty), ``<sector>Ttc_s`` time until the gap closes at the current speeds (vehicles ahead:
gap / (v_AV - v_TV), behind: gap / (v_TV - v_AV); ``TTC_CAP_S`` when not closing or empty);
``ego_speed_mps``; and the next signal's stop line on the route (ours, the plug-in's studies;
``SIGNAL``): ``signalDist_m`` from the front bumper (``SIGNAL_EMPTY_M`` without one, like an empty
sector) and ``signalTime_s`` = that distance / the AV's speed (``TTC_CAP_S`` at standstill or
without one), so a learned signal rule can say how near a stop line is in metres or seconds.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any, Sequence

from sil_sumo.core.predicates import SECTORS

#: Time to collision reported when the gap does not close (or the sector is empty), s.
TTC_CAP_S: float = 99.0
#: ``signalDist_m`` without a signal ahead (no stop line within any perception range), m.
SIGNAL_EMPTY_M: float = 250.0
#: Sectors whose vehicle is ahead of the AV (closing when the AV is faster).
AHEAD_SECTORS: frozenset[str] = frozenset({"front", "frontRight", "frontLeft"})

#: Every numeric feature, in the order of ``feature_vector``.
FEATURES: tuple[str, ...] = tuple(
    f"{s}{kind}" for s in SECTORS for kind in ("Gap_m", "Dv_mps", "Ttc_s")) + ("ego_speed_mps", "signalDist_m",
                                                                      "signalTime_s")
FEATURE_INDEX: dict[str, int] = {f: i for i, f in enumerate(FEATURES)}
#: Unit of each feature, for reports ("m", "m/s", "s").
UNIT: dict[str, str] = {f: ("m" if f.endswith("_m") else "m/s" if f.endswith("_mps") else "s")
                        for f in FEATURES}

_NAME = re.compile(r"^(?P<feat>[A-Za-z_]+_(?:m|mps|s))_(?P<op>lt|ge)_(?P<val>m?\d+(?:p\d+)?)$")


def feature_vector(perception: Any, ego_speed_mps: float | None = None) -> list[float]:
    """The numeric features of one ``Perception`` (``FEATURES`` order; units in the names)."""
    present = perception.present
    gaps, dvs = perception.gap_m, perception.rel_speed_mps
    out: list[float] = []
    for k, s in enumerate(SECTORS):
        gap = float(gaps[k])
        dv = float(dvs[k]) if present[k] else 0.0
        closing = -dv if s in AHEAD_SECTORS else dv
        ttc = gap / closing if present[k] and closing > 0.0 and gap > 0.0 else \
            (0.0 if present[k] and gap <= 0.0 else TTC_CAP_S)
        out.extend((gap, dv, min(ttc, TTC_CAP_S)))
    v = float(perception.ego_speed_mps if ego_speed_mps is None else ego_speed_mps)
    d = min(float(perception.signal_distance_m), SIGNAL_EMPTY_M)
    out.extend((v, d, min(d / v, TTC_CAP_S) if v > 0.0 else TTC_CAP_S))
    return out


def _fmt(value: float) -> str:
    text = f"{abs(value):.2f}".rstrip("0").rstrip(".")
    return ("m" if value < 0 else "") + text.replace(".", "p")


@dataclass(frozen=True)
class Threshold:
    """One threshold predicate: ``feature < value`` (op 'lt') or ``feature >= value`` ('ge')."""

    feature: str
    op: str
    value: float

    @property
    def name(self) -> str:
        """Its predicate name, e.g. ``frontGap_m_lt_23p5``."""
        return f"{self.feature}_{self.op}_{_fmt(self.value)}"

    @property
    def negation(self) -> "Threshold":
        return Threshold(self.feature, "ge" if self.op == "lt" else "lt", self.value)

    def holds(self, x: float) -> bool:
        return x < self.value if self.op == "lt" else x >= self.value

    def describe(self) -> str:
        """``front gap < 23.5 m`` style text for reports."""
        return f"{self.feature} {'<' if self.op == 'lt' else '>='} {self.value:g} {UNIT[self.feature]}"


def parse_threshold(name: str) -> Threshold | None:
    """The threshold predicate a name denotes, or None when it is not one."""
    m = _NAME.match(name)
    if m is None or m["feat"] not in FEATURE_INDEX:
        return None
    val = m["val"]
    value = float(val.lstrip("m").replace("p", ".")) * (-1.0 if val.startswith("m") else 1.0)
    return Threshold(m["feat"], m["op"], value)


def threshold_values(thresholds: Sequence[Threshold], features: Sequence[float]) -> list[bool]:
    """Truth value of each threshold predicate on one feature vector."""
    return [t.holds(features[FEATURE_INDEX[t.feature]]) for t in thresholds]

