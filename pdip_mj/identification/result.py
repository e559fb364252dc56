"""The result of an identification (`Identification`) and its files.

``params.json``: the fitted plant, `pdip_mj.Params` as JSON (`pdip_mj.Params.from_json`; ``--params``,
``--design-params``), data only.  ``identification.json``: everything else (`Identification.to_dict`); it marks
the folder as an identification's (`pdip_mj.output_folders.KINDS`).  ``report.html`` and ``heldout.png``
(`pdip_mj.identification.report`).
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from typing import Any

import numpy as np

from pdip_mj.errors import InputError, json_data
from pdip_mj.identification.screen import Combination
from pdip_mj.params import OUTPUTS, Params
from pdip_mj.version import __version__

__all__ = ["FORMAT", "Estimate", "HeldOut", "Identification"]

#: The format of identification.json.
FORMAT = 1


@dataclasses.dataclass(frozen=True)
class Estimate:
    """A fitted parameter: its value and the half-width of its 95 % interval (value ± half_width), in ``unit``;
    its start value; what it is."""

    name: str
    value: float
    half_width: float
    start: float
    unit: str
    what: str

    @property
    def interval(self) -> tuple[float, float]:
        """The 95 % interval, value ± half_width."""
        return self.value - self.half_width, self.value + self.half_width

    @property
    def relative(self) -> float:
        """The half-width relative to the value."""
        return self.half_width / abs(self.value) if self.value else float("inf")

    def contains(self, value: float) -> bool:
        """Whether ``value`` lies in the 95 % interval."""
        low, high = self.interval
        return low <= value <= high


@dataclasses.dataclass(frozen=True, eq=False)
class HeldOut:
    """The fitted model's prediction of the held-out windows, window by window (each start state fitted on its
    window alone, the parameters fixed).  rms_over_sigma: the RMS of measured − predicted over every position,
    in units of the estimated noise ``sigma`` (per channel); start_rms_over_sigma: the same for the start model
    (Table I unless given); per_window: each window's.  measured, predicted, start_predicted: (n, W, 4);
    window_starts: (log, t0 in s) of each; Ts: the sample period, s."""

    rms_over_sigma: float
    start_rms_over_sigma: float
    per_window: tuple[float, ...]
    sigma: tuple[float, ...]
    measured: np.ndarray
    predicted: np.ndarray
    start_predicted: np.ndarray
    window_starts: tuple[tuple[int, float], ...]
    Ts: float

    def to_dict(self) -> dict[str, Any]:
        """The held-out check as JSON data."""
        return {"rms_over_sigma": self.rms_over_sigma, "start_rms_over_sigma": self.start_rms_over_sigma,
                "per_window_rms_over_sigma": list(self.per_window), "sigma": list(self.sigma),
                "window_starts": [list(w) for w in self.window_starts], "Ts": self.Ts,
                "measured": self.measured.tolist(), "predicted": self.predicted.tolist(),
                "start_predicted": self.start_predicted.tolist()}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> HeldOut:
        """The inverse of `to_dict`."""
        return cls(rms_over_sigma=float(data["rms_over_sigma"]),
                   start_rms_over_sigma=float(data["start_rms_over_sigma"]),
                   per_window=tuple(map(float, data["per_window_rms_over_sigma"])),
                   sigma=tuple(map(float, data["sigma"])), measured=_array(data["measured"]),
                   predicted=_array(data["predicted"]), start_predicted=_array(data["start_predicted"]),
                   window_starts=tuple((int(log), float(t0)) for log, t0 in data["window_starts"]),
                   Ts=float(data["Ts"]))


def _array(value: Any) -> np.ndarray:
    """A float array of JSON lists (n, W, 4)."""
    array = np.array(value, dtype=float)
    if array.ndim != 3 or array.shape[2] != len(OUTPUTS):
        raise ValueError(f"expected (windows, samples, {len(OUTPUTS)}) numbers, got shape {array.shape}")
    return array


@dataclasses.dataclass(frozen=True, eq=False)
class Identification:
    """What `pdip_mj.identification.identify` found.

    params: the fitted plant in the logged command's units (a fitted gain folded in), every field not fitted at
    its start value: what ``params.json`` holds.  input_delay: s (a whole number of physics steps when fitted);
    delay_fitted: whether it was; delay_set: the whole steps (s) the data do not tell from it at 95 %;
    delay_costs: the profile cost of each step tried (s → ½ Σ r², r in noise units).  gain: the force per unit
    of the logged command.  estimates: the fitted, identifiable parameters with 95 % intervals (marginal over
    the window start states; the delay is in delay_set instead); correlation: their correlation matrix, in the
    order of ``estimates``.  not_identifiable: what the data cannot tell, and why (each fixed at its start);
    combinations: what the data do determine of a pair they cannot tell apart.  screen_half_widths: the 95 %
    half-width of every requested parameter at the screen.  noise: the residual RMS per channel (m, rad), the
    noise level the fit recovered; s2: the residual variance in its units (≈ 1 for a model that fits).
    residuals: measured − predicted (n, W, 4) over the fitted windows; window_starts: (log, t0 in s) of each.
    logs: what was read.  start: the start `Params`.  fit: the parameters requested.  window: s.
    wall_s, cpu_s: the fit's time (without the held-out check); jacobians, evaluations, physics_steps: its work.
    history: a line per stage.  heldout: the held-out prediction (`HeldOut`), or None.
    """

    params: Params
    input_delay: float
    delay_fitted: bool
    delay_set: tuple[float, ...]
    delay_costs: dict[float, float]
    gain: float
    estimates: dict[str, Estimate]
    correlation: np.ndarray
    not_identifiable: dict[str, str]
    combinations: tuple[Combination, ...]
    screen_half_widths: dict[str, float]
    noise: dict[str, float]
    s2: float
    residuals: np.ndarray
    window_starts: tuple[tuple[int, float], ...]
    logs: tuple[dict, ...]
    start: Params
    fit: tuple[str, ...]
    window: float
    wall_s: float
    cpu_s: float
    jacobians: int
    evaluations: int
    physics_steps: int
    history: tuple[str, ...]
    heldout: HeldOut | None

    def with_heldout(self, heldout: HeldOut | None, physics_steps: int) -> Identification:
        """This result with its held-out check and the physics steps of its delay."""
        return dataclasses.replace(self, heldout=heldout, physics_steps=physics_steps)

    @property
    def identifiable(self) -> tuple[str, ...]:
        """The fitted parameters the fit reports as identifiable (with intervals), the delay included."""
        return tuple(self.estimates) + (("delay",) if self.delay_fitted else ())

    def rig_flags(self, path: Any = "params.json") -> str:
        """The command-line flags of `simulate`, `compare` and `sweep` for the fitted rig as the plant and as the
        controllers' design model (``path``: its params.json), the delay told to both."""
        return (f"--params {path} --input-delay {self.input_delay:g} --design-params {path} "
                f"--option delay={self.input_delay:g}")

    def to_dict(self) -> dict[str, Any]:
        """identification.json (plain JSON types)."""
        names = list(self.estimates)
        return {
            "format": FORMAT, "pdip_mj": __version__,
            "params": dataclasses.asdict(self.params),
            "input_delay_s": self.input_delay, "delay_fitted": self.delay_fitted,
            "delay_set_s": list(self.delay_set),
            "delay_costs": [{"delay_s": d, "cost": c} for d, c in self.delay_costs.items()],
            "gain": self.gain,
            "estimates": {name: {"value": e.value, "half_width_95": e.half_width, "low": e.interval[0],
                                 "high": e.interval[1], "start": e.start, "unit": e.unit, "what": e.what}
                          for name, e in self.estimates.items()},
            "correlation": {"names": names, "matrix": np.asarray(self.correlation).tolist()},
            "not_identifiable": dict(self.not_identifiable),
            "combinations": [c.as_dict() for c in self.combinations],
            "screen_half_widths_95": dict(self.screen_half_widths),
            "noise": {name: self.noise[name] for name in OUTPUTS}, "s2": self.s2,
            "residual_rms": {name: float(np.sqrt(np.mean(self.residuals[:, :, i] ** 2)))
                             for i, name in enumerate(OUTPUTS)},
            "residuals": self.residuals.tolist(), "window_starts": [list(w) for w in self.window_starts],
            "window_s": self.window,
            "logs": list(self.logs), "start": dataclasses.asdict(self.start), "fit": list(self.fit),
            "heldout": None if self.heldout is None else self.heldout.to_dict(),
            "timing": {"wall_s": self.wall_s, "cpu_s": self.cpu_s, "jacobians": self.jacobians,
                       "evaluations": self.evaluations, "physics_steps": self.physics_steps},
            "history": list(self.history),
            "use": f"pdip-mj simulate --controller ofmpc {self.rig_flags()}; "
                   "pdip_mj.Params.from_file('params.json')",
        }

    def to_json(self, **dumps: Any) -> str:
        """`to_dict` as JSON text (``dumps``: `json.dumps`'s keywords)."""
        return json.dumps(self.to_dict(), **dumps)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Identification:
        """The result `to_dict` wrote; anything else is an `InputError`."""
        try:
            if data.get("format") != FORMAT:
                raise ValueError(f"format {data.get('format')!r}, not {FORMAT}")
            names = list(data["correlation"]["names"])
            estimates = {name: Estimate(name, float(e["value"]), float(e["half_width_95"]), float(e["start"]),
                                        str(e["unit"]), str(e["what"])) for name, e in data["estimates"].items()}
            if names != list(estimates):
                raise ValueError("the correlation's names are not the estimates'")
            correlation = np.array(data["correlation"]["matrix"], dtype=float).reshape(len(names), len(names))
            combinations = tuple(Combination(str(c["fixed"]), str(c["partner"]), float(c["exponent"]),
                                             float(c["rel"]), float(c["rho"])) for c in data["combinations"])
            timing = data["timing"]
            return cls(params=Params(**data["params"]), input_delay=float(data["input_delay_s"]),
                       delay_fitted=bool(data["delay_fitted"]), delay_set=tuple(map(float, data["delay_set_s"])),
                       delay_costs={float(d["delay_s"]): float(d["cost"]) for d in data["delay_costs"]},
                       gain=float(data["gain"]), estimates=estimates, correlation=correlation,
                       not_identifiable={str(k): str(v) for k, v in data["not_identifiable"].items()},
                       combinations=combinations,
                       screen_half_widths={str(k): float(v) for k, v in data["screen_half_widths_95"].items()},
                       noise={name: float(data["noise"][name]) for name in OUTPUTS}, s2=float(data["s2"]),
                       residuals=_array(data["residuals"]),
                       window_starts=tuple((int(log), float(t0)) for log, t0 in data["window_starts"]),
                       logs=tuple(dict(log) for log in data["logs"]), start=Params(**data["start"]),
                       fit=tuple(map(str, data["fit"])), window=float(data["window_s"]),
                       wall_s=float(timing["wall_s"]), cpu_s=float(timing["cpu_s"]),
                       jacobians=int(timing["jacobians"]), evaluations=int(timing["evaluations"]),
                       physics_steps=int(timing["physics_steps"]), history=tuple(map(str, data["history"])),
                       heldout=None if data["heldout"] is None else HeldOut.from_dict(data["heldout"]))
        except InputError as error:
            raise InputError(f"not an identification.json: {error}") from None
        except (AttributeError, KeyError, TypeError, ValueError) as error:
            raise InputError(f"not an identification.json of pdip-mj (format {FORMAT}): {error!r}") from None

    @classmethod
    def from_json(cls, text: str | bytes) -> Identification:
        """`from_dict` of JSON text (identification.json)."""
        data = json_data(text, "an identification.json")
        if not isinstance(data, Mapping):
            raise InputError(f"an identification.json is a JSON object, got {type(data).__name__}")
        return cls.from_dict(data)

    def summary(self) -> str:
        """What a user reads first: the fitted parameters with intervals, the delay, what is not identifiable."""
        lines = []
        for name, e in self.estimates.items():
            lines.append(f"  {name:5s} {e.value:.5g} ± {e.half_width:.2g} {e.unit} (95 %; start {e.start:.4g})")
        if self.delay_fitted:
            steps = ", ".join(f"{d * 1e3:g}" for d in self.delay_set)
            lines.append(f"  delay {self.input_delay * 1e3:.4g} ms (95 % set of whole 2.5 ms steps: {steps} ms)")
        elif self.input_delay:
            lines.append(f"  delay {self.input_delay * 1e3:.4g} ms (given)")
        for c in self.combinations:
            lines.append(f"  determined: {c.text} to ±{100 * c.rel:.1f} % (ρ {c.rho:+.3f})")
        for name, why in self.not_identifiable.items():
            lines.append(f"  {name:5s} NOT IDENTIFIABLE from these logs: {why}")
        noise = ", ".join(f"{self.noise[n] * 1e3:.3g}" for n in OUTPUTS)
        lines.append(f"  noise {noise} mm/mrad (x1, theta1, x2, theta2), s² {self.s2:.3f}")
        if self.heldout is not None:
            lines.append(f"  held out: {len(self.heldout.per_window)} windows, RMS {self.heldout.rms_over_sigma:.3f} × "
                         f"the noise (the start model: {self.heldout.start_rms_over_sigma:.3f} ×)")
        return "\n".join(lines)
