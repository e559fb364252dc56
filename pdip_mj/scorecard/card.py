"""`Scorecard`: one controller's scores on one task, typed, checked when read, JSON both ways (`Scorecard.from_json(
card.to_json()) == card`), and computed from the card's runs (`tally`); see `pdip_mj.scorecard`."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from typing import Any

from pdip_mj.errors import InputError, json_data
from pdip_mj.scorecard.protocol import (
    NORMALISATION,
    PERFORMANCE,
    PERFORMANCE_WEIGHTS,
    PROTOCOL_VERSION,
    ROBUSTNESS,
    ROBUSTNESS_WEIGHTS,
    UNITS,
    Case,
    Protocol,
    scales,
    values,
)

__all__ = ["FORMAT_VERSION", "OVERALL", "Criterion", "Part", "Scorecard", "tally"]

#: The version of scores.json's format.
FORMAT_VERSION = 1
#: The overall scores: performance (the weighted performance criteria), robustness (the weighted robustness
#: criteria) and their mean.
OVERALL = ("performance", "robustness", "overall")
#: The most distinct error texts a card lists.
MAX_ERRORS = 10


@dataclasses.dataclass(frozen=True)
class Part:
    """One parameter of the model criterion: its name, ``values`` and ``scales`` (None for dry friction, over an
    absolute range), its score (the fraction of its runs that succeeded) and ``curve``, the fraction per value."""

    parameter: str
    score: float
    values: tuple[float, ...]
    scales: tuple[float, ...] | None
    curve: tuple[float, ...]


@dataclasses.dataclass(frozen=True)
class Criterion:
    """One criterion's score, in [0, 1].

    name, kind (``performance``, ``robustness`` or ``overall``), score, weight (in its overall score; None for
    the success and the overall scores), runs (how many), succeeded, errors (runs that raised or returned NaN).
    Performance: normalisation (c_n) and unit of the value, and ``mean`` (the mean value over the runs that
    succeeded, None if none did).  Robustness: ``parameter`` (the Run field it sets; None for the model),
    ``values`` (its values; the model's: its scales ×0.5 … ×1.5), ``curve`` (the fraction that succeeded at each
    value; the model's pooled over its parameters) and ``parts`` (the model's, per parameter).
    """

    name: str
    kind: str
    score: float
    weight: float | None = None
    runs: int = 0
    succeeded: int = 0
    errors: int = 0
    normalisation: float | None = None
    unit: str | None = None
    mean: float | None = None
    parameter: str | None = None
    values: tuple[float, ...] | None = None
    curve: tuple[float, ...] | None = None
    parts: tuple[Part, ...] = ()


@dataclasses.dataclass(frozen=True)
class Scorecard:
    """One controller's scorecard on one task (`pdip_mj.scorecard`): every criterion's score (`criteria`, in the order
    of scores.csv: the performance criteria, the robustness criteria, then `OVERALL`) and what it was made with.

    task; controller (its registered name, ``module:Class``, or a controller object's name), label (as plots name
    it), preset, options, observer, observer_options (what the user gave; options None for a controller object),
    settings (every setting of the controller in effect, as `pdip_mj.controllers.make` records them; None for a
    controller without), command (the ``pdip-mj score`` command that makes it, None for an object), protocol
    (`Protocol.as_dict`, its version included), pdip_mj (the package version), runs and errors (runs that raised
    or returned NaN) in all, and ``error_texts``: the first distinct errors with their counts.
    """

    task: str
    controller: str
    label: str
    preset: str | None
    options: Mapping[str, Any] | None
    observer: str | None
    observer_options: Mapping[str, Any] | None
    settings: Mapping[str, Any] | None
    command: str | None
    protocol: Mapping[str, Any]
    pdip_mj: str
    runs: int
    errors: int
    error_texts: tuple[tuple[str, int], ...]
    criteria: tuple[Criterion, ...]

    @property
    def performance(self) -> float:
        """The overall performance score: Σ w_c score_c over the performance criteria, in [0, 1]."""
        return self.criterion("performance").score

    @property
    def robustness(self) -> float:
        """The overall robustness score: the weighted mean of the robustness criteria's success fractions."""
        return self.criterion("robustness").score

    @property
    def overall(self) -> float:
        """The card's score: the mean of `performance` and `robustness`."""
        return self.criterion("overall").score

    @property
    def standard(self) -> bool:
        """Made with the standard protocol (`pdip_mj.scorecard.STANDARD`) of this version."""
        return bool(self.protocol.get("standard")) and self.protocol.get("version") == PROTOCOL_VERSION

    def criterion(self, name: str) -> Criterion:
        """The criterion called ``name`` (an `InputError` listing the card's criteria if none is)."""
        for c in self.criteria:
            if c.name == name:
                return c
        raise InputError(f"no criterion {name!r}; criteria: {', '.join(c.name for c in self.criteria)}")

    def scores(self) -> dict[str, float]:
        """{criterion: score}, in order."""
        return {c.name: c.score for c in self.criteria}

    def to_dict(self) -> dict[str, Any]:
        """The card as plain JSON data (scores.json), with its format version."""
        out = dataclasses.asdict(self)
        out["error_texts"] = [list(e) for e in self.error_texts]
        return {"format": FORMAT_VERSION, **json.loads(json.dumps(out))}

    def to_json(self, **dumps: Any) -> str:
        """`to_dict` as JSON text (``dumps``: `json.dumps`'s keywords)."""
        return json.dumps(self.to_dict(), **dumps)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Scorecard:
        """The inverse of `to_dict`; anything else is an `InputError` (reading a card is reading data: it runs
        nothing, builds no controller)."""
        try:
            return _card(data)
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            if isinstance(error, InputError):
                raise
            raise InputError(f"this is not a pdip-mj scorecard (scores.json): {type(error).__name__}: {error}") \
                from None

    @classmethod
    def from_json(cls, text: str | bytes) -> Scorecard:
        """The inverse of `to_json`: data only (see `from_dict`)."""
        return cls.from_dict(json_data(text, "a scorecard (scores.json)"))


def _card(data: Mapping[str, Any]) -> Scorecard:
    if not isinstance(data, Mapping):
        raise InputError(f"a scorecard is a JSON object, got {type(data).__name__}")
    if data.get("format") != FORMAT_VERSION:
        raise InputError(f"this scorecard's format is {data.get('format')!r}; this pdip-mj reads format "
                         f"{FORMAT_VERSION}")
    names = [f.name for f in dataclasses.fields(Scorecard)]
    unknown = sorted(set(data) - set(names) - {"format"})
    if unknown:
        raise InputError(f"unknown scorecard field(s) {unknown}")

    def text(value: Any, none: bool = False) -> Any:
        if value is None and none:
            return None
        if not isinstance(value, str):
            raise TypeError(f"expected text, got {value!r}")
        return value

    def mapping(value: Any, none: bool = True) -> Any:
        if value is None and none:
            return None
        if not isinstance(value, Mapping):
            raise TypeError(f"expected an object, got {value!r}")
        return dict(value)

    def count(value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int) or value < 0:
            raise TypeError(f"expected a count, got {value!r}")
        return value

    criteria = tuple(_criterion(c) for c in data["criteria"])
    return Scorecard(task=text(data["task"]), controller=text(data["controller"]), label=text(data["label"]),
                     preset=text(data["preset"], True), options=mapping(data["options"]),
                     observer=text(data["observer"], True), observer_options=mapping(data["observer_options"]),
                     settings=mapping(data["settings"]), command=text(data["command"], True),
                     protocol=mapping(data["protocol"], False), pdip_mj=text(data["pdip_mj"]),
                     runs=count(data["runs"]), errors=count(data["errors"]),
                     error_texts=tuple((text(t), count(n)) for t, n in data["error_texts"]), criteria=criteria)


def _number(value: Any, none: bool = False) -> Any:
    if value is None and none:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise TypeError(f"expected a number, got {value!r}")
    return float(value)


def _numbers(value: Any, none: bool = True) -> Any:
    if value is None and none:
        return None
    if not isinstance(value, list):
        raise TypeError(f"expected a list of numbers, got {value!r}")
    return tuple(_number(v) for v in value)


def _criterion(data: Any) -> Criterion:
    if not isinstance(data, Mapping):
        raise TypeError(f"a criterion is an object, got {data!r}")
    fields = {f.name for f in dataclasses.fields(Criterion)}
    if set(data) - fields:
        raise TypeError(f"unknown criterion field(s) {sorted(set(data) - fields)}")
    parts = tuple(Part(parameter=str(p["parameter"]), score=_number(p["score"]), values=_numbers(p["values"], False),
                       scales=_numbers(p["scales"]), curve=_numbers(p["curve"], False)) for p in data.get("parts", ()))
    counts = {k: data.get(k, 0) for k in ("runs", "succeeded", "errors")}
    if any(isinstance(v, bool) or not isinstance(v, int) or v < 0 for v in counts.values()):
        raise TypeError(f"a criterion's counts are whole numbers, got {counts}")
    for key in ("name", "kind"):
        if not isinstance(data[key], str):
            raise TypeError(f"a criterion's {key} is text, got {data[key]!r}")
    return Criterion(name=data["name"], kind=data["kind"], score=_number(data["score"]),
                     weight=_number(data.get("weight"), True), **counts,
                     normalisation=_number(data.get("normalisation"), True),
                     unit=data.get("unit") if isinstance(data.get("unit"), str) else None,
                     mean=_number(data.get("mean"), True), parameter=data.get("parameter"),
                     values=_numbers(data.get("values")), curve=_numbers(data.get("curve")), parts=parts)


def _fraction(rows: Sequence[Mapping[str, Any]]) -> float:
    return sum(bool(r["success"]) for r in rows) / len(rows) if rows else 0.0


def _run_score(row: Mapping[str, Any], name: str, normalisation: float) -> float:
    """One run's score on performance criterion ``name``: 1 − min(c / c_n, 1) if it succeeded, else 0."""
    value = row.get(name)
    if not row["success"] or value is None:
        return 0.0
    return 1.0 - min(float(value) / normalisation, 1.0)


def tally(cases: Sequence[Case], rows: Sequence[Mapping[str, Any]], task: str, protocol: Protocol) -> \
        tuple[Criterion, ...]:
    """The criteria of a card from its ``cases`` and their runs' ``rows`` (runs.jsonl's, in the same order)."""
    performance = [r for c, r in zip(cases, rows) if c.criterion == "performance"]
    out = []
    errors = sum(r["error"] is not None for r in performance)
    out.append(Criterion("success", "performance", _fraction(performance), None, len(performance),
                         sum(bool(r["success"]) for r in performance), errors))
    succeeded = [r for r in performance if r["success"]]
    for name in PERFORMANCE:
        if name == "success":
            continue
        norm = NORMALISATION[task][name]
        score = sum(_run_score(r, name, norm) for r in performance) / len(performance) if performance else 0.0
        mean = (sum(float(r[name]) for r in succeeded) / len(succeeded)) if succeeded else None
        out.append(Criterion(name, "performance", score, PERFORMANCE_WEIGHTS[name], len(performance), len(succeeded),
                             errors, norm, UNITS[name], mean))
    for name in ROBUSTNESS:
        mine = [(c, r) for c, r in zip(cases, rows) if c.criterion == name]
        rows_of = [r for _, r in mine]
        curve = tuple(_fraction([r for c, r in mine if c.step == step]) for step in range(protocol.steps))
        parts: tuple[Part, ...] = ()
        if name == "model":
            parts = tuple(Part(p, _fraction([r for c, r in mine if c.parameter == p]),
                               tuple(values(name, p, protocol.steps).tolist()),
                               None if p in ("Fc1", "Fc2", "Tc1", "Tc2") else tuple(scales(protocol.steps)),
                               tuple(_fraction([r for c, r in mine if c.parameter == p and c.step == step])
                                     for step in range(protocol.steps))) for p in protocol.parameters)
            parameter, shown = None, tuple(scales(protocol.steps))
        else:
            parameter = mine[0][0].parameter if mine else None
            shown = tuple(values(name, str(parameter), protocol.steps).tolist())
        out.append(Criterion(name, "robustness", _fraction(rows_of), ROBUSTNESS_WEIGHTS[name], len(rows_of),
                             sum(bool(r["success"]) for r in rows_of), sum(r["error"] is not None for r in rows_of),
                             parameter=parameter, values=shown, curve=curve, parts=parts))
    perf = sum(c.score * (c.weight or 0.0) for c in out if c.kind == "performance")
    robust = sum(c.score * (c.weight or 0.0) for c in out if c.kind == "robustness")
    out += [Criterion("performance", "overall", perf), Criterion("robustness", "overall", robust),
            Criterion("overall", "overall", 0.5 * (perf + robust))]
    return tuple(out)
