"""Learned numbers beside the references they must beat, and the words for a learned number that loses.

Every evaluation scores the trivial predictors and the chaos floor (:mod:`fluidmanip.trivial.registry`) as it
scores the learned models: a rollout file each, the same metrics. Here the rows meet:

* a learned value worse than the best trivial predictor's is a *loss*, and pages say so in a sentence;
* the chaos floor is not something to beat: it is how far the ground truth departs from itself, so a page
  states it beside the learned values, as the scale of what is attainable.

Values come as ``{who: value}`` with ``{who: PredictorKind}``; lower is better unless ``higher_is_better``.
Names without a kind (the ground-truth row of an experiment, the drum's own rotation) are none of these.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from fluidmanip.rollout import PredictorKind

LEARNED, TRIVIAL, FLOOR = PredictorKind.LEARNED, PredictorKind.TRIVIAL, PredictorKind.FLOOR


@dataclass(frozen=True)
class Loss:
    """A learned value worse than a trivial predictor's."""

    where: str  # the test set, scene or speed
    model: str
    value: float
    reference: str  # the best trivial predictor there
    reference_value: float


def kind_of(row: dict, name: str = "") -> PredictorKind | None:
    """The kind recorded in a result row (``"kind"``); rows from before it was recorded are learned, except
    the experiments' own ground-truth and object rows."""
    if "kind" in row:
        try:
            return PredictorKind(row["kind"])
        except ValueError:
            return None
    return None if name in ("ground truth", "drum") else LEARNED


def _finite(v) -> bool:
    return v is not None and isinstance(v, (int, float)) and math.isfinite(v)


def best(values: dict[str, float], kinds: dict[str, PredictorKind | None], kind: PredictorKind,
         higher_is_better: bool = False) -> tuple[str, float] | None:
    """``(name, value)`` of the best finite value of that kind, or None."""
    items = [(n, v) for n, v in values.items() if kinds.get(n) is kind and _finite(v)]
    if not items:
        return None
    return max(items, key=lambda nv: nv[1]) if higher_is_better else min(items, key=lambda nv: nv[1])


def losses(where: str, values: dict[str, float], kinds: dict[str, PredictorKind | None],
           higher_is_better: bool = False) -> list[Loss]:
    """The learned entries of ``values`` worse than the best trivial entry (ties are not losses)."""
    ref = best(values, kinds, TRIVIAL, higher_is_better)
    if ref is None:
        return []
    out = []
    for name, v in values.items():
        if kinds.get(name) is LEARNED and _finite(v) and (v < ref[1] if higher_is_better else v > ref[1]):
            out.append(Loss(where, name, float(v), ref[0], ref[1]))
    return out


def verdict_lines(table: dict[str, dict[str, float]], kinds: dict[str, PredictorKind | None], what: str, fmt: str = "{:.1f}",
                  unit: str = " mm", higher_is_better: bool = False) -> list[str]:
    """Markdown sentences over ``table`` (``{where: {who: value}}``): every loss of a learned value to a trivial
    predictor, named; otherwise that none loses; and the chaos floor beside the best learned value.

    ``what`` names the measure in the sentences ("Chamfer distance").
    """
    def q(v):
        return fmt.format(v) + unit

    found = [loss for where, values in table.items() for loss in losses(where, values, kinds, higher_is_better)]
    if not any(best(values, kinds, TRIVIAL) for values in table.values()):
        return []
    lines = []
    if found:
        lines.append(f"**Learned values that lose to a trivial predictor** ({what}): on these rows the model does worse "
                     f"than a rule with nothing learned.")
        lines += [f"- {loss.where}: {loss.model} {q(loss.value)} is worse than the trivial {loss.reference} "
                  f"{q(loss.reference_value)}." for loss in found]
    elif any(best(values, kinds, LEARNED) for values in table.values()):
        lines.append(f"Every learned value beats the best trivial predictor on every row ({what}).")
    floors = []
    for where, values in table.items():
        floor = best(values, kinds, FLOOR, higher_is_better)
        learned = best(values, kinds, LEARNED, higher_is_better)
        if floor and learned and floor[1] > 0 and not higher_is_better:
            floors.append(f"{where} {q(floor[1])} (best learned {learned[1] / floor[1]:.1f}× it)")
        elif floor:
            floors.append(f"{where} {q(floor[1])}")
    if floors:
        lines += ["", "Chaos floor (the ground truth against itself, frame 0 moved by 1 % of the spacing): " + "; ".join(floors) + "."]
    return lines


def reference_legend(descriptions: dict[str, str]) -> list[str]:
    """One line naming each reference and what it does."""
    return ["References: " + "; ".join(f"*{n}*: {d}" for n, d in descriptions.items()) + "."]
