"""Generated Popper tasks for benchmarking the learner on cases nobody tuned it to.

Monadic tasks are built the way the paper's generator builds its datasets: every assignment of
ten base attributes (the eight occupancy sectors and the two lane-validity bits; 2^10 = 1024
scenarios) plus ``n_distractors`` attributes drawn at random per scenario, labelled by a random
DNF over the base attributes (``n_clauses`` clauses of ``body_size`` literals) and then a
``noise`` fraction of labels flipped (``knowledge.flip_labels``). The bias declares every
attribute and, for each, a negation predicate ``no_<p>(X) :- not(p(X)).`` (Popper learns
definite programs, so a negated literal must be declared to be in its language).
"""
from __future__ import annotations

import random
from dataclasses import dataclass
from itertools import product
from pathlib import Path

from sil_sumo.logic.knowledge import flip_labels, write_task
from sil_sumo.logic.prolog import Literal
from sil_sumo.logic.result import Hypothesis

__all__ = ["GeneratedTask", "RelationalTask", "BASE_ATTRIBUTES", "generate_monadic",
           "generate_trains"]

#: The paper's enumerated attributes: eight occupancy sectors and two lane-validity bits.
BASE_ATTRIBUTES: tuple[str, ...] = (
    "front_isBusy", "frontRight_isBusy", "right_isBusy", "backRight_isBusy", "back_isBusy",
    "backLeft_isBusy", "left_isBusy", "frontLeft_isBusy", "right_isValid", "left_isValid")


@dataclass(frozen=True)
class GeneratedTask:
    """Files of one task, its true rule and the clean labels (bit i = example i)."""

    name: str
    files: dict[str, str]
    rule: Hypothesis
    clean_pos: int
    n_examples: int

    def write(self, folder: str | Path) -> Path:
        return write_task(folder, self.files)


def _random_dnf(rng: random.Random, n_clauses: int, body_size: int) -> Hypothesis:
    """A unate DNF (each attribute keeps one sign throughout) whose clauses do not imply
    one another: its clauses are then exactly its prime implicants, so it is the unique
    smallest DNF of its function and 'learned exactly' is well defined."""
    sign = {a: rng.random() < 0.6 for a in BASE_ATTRIBUTES}
    while True:
        clauses = []
        for _ in range(n_clauses):
            preds = rng.sample(BASE_ATTRIBUTES, body_size)
            clauses.append(tuple(Literal(p, sign[p]) for p in sorted(preds)))
        sets = [frozenset(c) for c in clauses]
        if len(set(sets)) == n_clauses and not any(
                a <= b for i, a in enumerate(sets) for j, b in enumerate(sets) if i != j):
            return Hypothesis("h", tuple(clauses))


def generate_monadic(n_clauses: int, body_size: int, *, noise: float = 0.0,
                     n_distractors: int = 20, seed: int = 0) -> GeneratedTask:
    """One task: 1024 scenarios, a random ``n_clauses`` x ``body_size`` target, noise flips."""
    rng = random.Random(f"{seed}:{n_clauses}:{body_size}")
    rule = _random_dnf(rng, n_clauses, body_size)
    distract = tuple(f"attr{k}" for k in range(n_distractors))
    rows = []
    for bits in product((False, True), repeat=len(BASE_ATTRIBUTES)):
        v = dict(zip(BASE_ATTRIBUTES, bits))
        v.update({d: rng.random() < 0.5 for d in distract})
        rows.append(v)
    clean = [rule.holds(v) for v in rows]
    labels = flip_labels(clean, noise, seed) if noise > 0 else clean
    attrs = BASE_ATTRIBUTES + distract
    bias = ["head_pred(h,1)."] + [f"body_pred({a},1)." for a in attrs] + \
        [f"body_pred(no_{a},1)." for a in attrs]
    bk = [f"no_{a}(X) :- not({a}(X))." for a in attrs] + [f"sc(s{i})." for i in range(len(rows))]
    for a in attrs:
        bk += [f"{a}(s{i})." for i, v in enumerate(rows) if v[a]]
    exs = [f"{'pos' if y else 'neg'}(h(s{i}))." for i, y in enumerate(labels)]
    name = f"dnf{n_clauses}x{body_size}_n{round(noise * 100):02d}_d{n_distractors}_s{seed}"
    files = {"bias.pl": "\n".join(bias) + "\n", "bk.pl": "\n".join(bk) + "\n",
             "exs.pl": "\n".join(exs) + "\n"}
    clean_pos = sum(1 << i for i, y in enumerate(clean) if y)
    return GeneratedTask(name, files, rule, clean_pos, len(rows))


#: Car attributes of the generated 'trains' tasks (Michalski's trains, as in Popper's
#: examples): each car has a length, a roof, a wheel count and carries one load shape.
CAR_ATTRIBUTES: tuple[tuple[str, ...], ...] = (
    ("short", "long"), ("closed", "open_car"), ("two_wheels", "three_wheels"))
LOAD_SHAPES: tuple[str, ...] = ("circle", "triangle", "rectangle")


@dataclass(frozen=True)
class RelationalTask:
    """Files of a relational task and its true rule as Prolog text."""

    name: str
    files: dict[str, str]
    rule: str

    def write(self, folder: str | Path) -> Path:
        return write_task(folder, self.files)


def generate_trains(n_clauses: int = 1, *, n_trains: int = 40, seed: int = 0) -> RelationalTask:
    """Trains with 2-4 cars; east(A) holds when some car matches one of ``n_clauses``
    patterns (two car attributes, or a car attribute and its load's shape). The bias
    declares has_car/2, has_load/2, the attributes and shapes, with types and directions."""
    rng = random.Random(f"trains:{seed}:{n_clauses}")
    attrs = [a for pair in CAR_ATTRIBUTES for a in pair]
    patterns: list[tuple[str, str, bool]] = []
    while len(patterns) < n_clauses:
        a = rng.choice(attrs)
        if rng.random() < 0.5:
            b, via_load = rng.choice(LOAD_SHAPES), True
        else:
            b, via_load = rng.choice([x for x in attrs if x not in _pair_of(a)]), False
        if (a, b, via_load) not in patterns:
            patterns.append((a, b, via_load))
    bk, exs = [], []
    for t in range(n_trains):
        cars = []
        for c in range(rng.randint(2, 4)):
            car = f"t{t}_c{c}"
            props = {rng.choice(pair) for pair in CAR_ATTRIBUTES}
            shape = rng.choice(LOAD_SHAPES)
            cars.append((car, props, shape))
            bk.append(f"has_car(t{t},{car}).")
            bk += [f"{p}({car})." for p in sorted(props)]
            bk += [f"has_load({car},{car}_l).", f"{shape}({car}_l)."]
        east = any(a in props and ((shape == b) if via else (b in props))
                   for car, props, shape in cars for a, b, via in patterns)
        exs.append(f"{'pos' if east else 'neg'}(east(t{t})).")
    bias = ["head_pred(east,1).", "body_pred(has_car,2).", "body_pred(has_load,2)."] + \
        [f"body_pred({a},1)." for a in attrs + list(LOAD_SHAPES)] + \
        ["type(east,(train,)).", "type(has_car,(train,car)).", "type(has_load,(car,load))."] + \
        [f"type({a},(car,))." for a in attrs] + [f"type({s},(load,))." for s in LOAD_SHAPES] + \
        ["direction(has_car,(in,out)).", "direction(has_load,(in,out))."] + \
        [f"direction({a},(in,))." for a in attrs + list(LOAD_SHAPES)] + \
        ["max_vars(4).", "max_body(4).", f"max_clauses({max(2, n_clauses)})."]
    rule = "\n".join(
        f"east(A) :- has_car(A,B), {a}(B), has_load(B,C), {b}(C)." if via else
        f"east(A) :- has_car(A,B), {a}(B), {b}(B)." for a, b, via in patterns)
    files = {"bias.pl": "\n".join(bias) + "\n", "bk.pl": "\n".join(bk) + "\n",
             "exs.pl": "\n".join(exs) + "\n"}
    return RelationalTask(f"trains{n_clauses}_s{seed}", files, rule)


def _pair_of(a: str) -> tuple[str, ...]:
    return next(p for p in CAR_ATTRIBUTES if a in p)
