"""How well identification recovers a rig, measured: 5 plants unlike Table I drawn with a fixed seed, each
recorded for 60 s at 20 Hz on the package's plant (`pdip_mj.Run`'s ``input_delay``; 35 dB noise on the measured
positions only) under the package's robust LQR told an assumed 25 ms delay, with the default excitation
(`pdip_mj.Excitation`: PRBS ±1 N common, ±0.3 N differential), then identified by `pdip_mj.identify` (the last
10 s held out); and the OfMPC floor: a plant with cart masses ×1.3 identified the same way, the paper's OfMPC
with its Kalman filter designed on the fit, run as Figs 8-9 over 20 seeds, against the nominal design.

Run: ``nice -n 10 .venv/bin/python bench/identify_rig.py --out out/identify_rig`` (about 25 min on 2 shared
cores).  Writes each log (``plantK/trajectory.csv``), each fit (``plantK/identification.json``,
``params.json``, ``heldout.png``), ``truth.json`` and ``floors.json``, and prints the table docs/identify.md
quotes.

* `draw_plant`: cart masses and ks ×[0.8, 1.25] (log-uniform), the four viscous frictions ×[0.5, 2]
  (log-uniform), dry cart frictions Fc1, Fc2 uniform in [0, 0.2] N, an input delay of 0 … 20 whole physics
  steps (0 … 50 ms); the pendulums as Table I.
* The recording controller knows nothing of the plant: ``lqr`` with ``preset="robust"`` and ``delay=0.025`` (a
  guess of the rig's delay).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import pathlib

import numpy as np

import pdip_mj
from pdip_mj import Excitation, Params, Run, Trajectory, paper, scenarios
from pdip_mj.identification import write
from pdip_mj.params import PHYSICS_TIMESTEP

#: 35 dB on the measured positions, m and rad.
SIGMA_35DB = float(np.sqrt(np.mean(np.asarray(paper.X_BARBAR[:4]) ** 2)) / 10 ** (35 / 20))


def draw_plant(rng: np.random.Generator) -> tuple[Params, float]:
    """A plant unlike Table I (module docstring) and its input delay, s."""
    nominal = Params()

    def factor(low: float, high: float) -> float:
        return float(np.exp(rng.uniform(np.log(low), np.log(high))))

    plant = nominal.replace(M1=nominal.M1 * factor(0.8, 1.25), M2=nominal.M2 * factor(0.8, 1.25),
                            ks=nominal.ks * factor(0.8, 1.25), mu1=nominal.mu1 * factor(0.5, 2),
                            mu2=nominal.mu2 * factor(0.5, 2), v1=nominal.v1 * factor(0.5, 2),
                            v2=nominal.v2 * factor(0.5, 2), Fc1=float(rng.uniform(0, 0.2)),
                            Fc2=float(rng.uniform(0, 0.2)))
    return plant, int(rng.integers(0, 21)) * PHYSICS_TIMESTEP


#: What the recording controller is told: the package's robust LQR, an assumed delay of 25 ms.
RECORDER = {"preset": "robust", "delay": 0.025}


def record(plant: Params, delay: float, seed: int, duration: float = 60.0) -> Trajectory:
    """One log of the floors on ``plant`` with the input delay ``delay`` (s), noise and excitation from ``seed``."""
    run = Run("lqr", options=RECORDER, params=plant, initial_state=(0.0,) * 8, duration=duration,
              noise_std=SIGMA_35DB, seed=seed, input_delay=delay, excitation=Excitation(seed=seed))
    return pdip_mj.simulate(run)


def measure(name: str, plant: Params, delay: float, seed: int, out: pathlib.Path) -> dict:
    """Record, identify and score one plant; its folder ``out / name``."""
    folder = out / name
    trajectory = record(plant, delay, seed)
    fell = trajectory.fell_at is not None
    (folder / "log").mkdir(parents=True, exist_ok=True)
    trajectory.write_files(folder / "log")
    result = pdip_mj.identify(folder / "log" / "trajectory.csv", holdout=10.0, progress=True)
    write(result, folder / "fit")
    errors = {k: e.value / getattr(plant, k) - 1 if getattr(plant, k) else e.value  # relative, or absolute at 0
              for k, e in result.estimates.items()}
    inside = {k: e.contains(getattr(plant, k)) for k, e in result.estimates.items()}
    inside["delay"] = any(abs(d - delay) < 1e-9 for d in result.delay_set)
    held = result.heldout
    assert held is not None
    true_rms = float(np.sqrt(np.mean(((held.measured - held.predicted) / SIGMA_35DB) ** 2)))
    return {"name": name, "delay_s": delay, "delay_fitted_s": result.input_delay, "delay_set_s": result.delay_set,
            "fell_while_recording": fell, "max_abs_x_m": float(np.abs(trajectory.x[:, [0, 2]]).max()),
            "max_abs_theta_rad": float(np.abs(trajectory.x[:, [1, 3]]).max()),
            "max_abs_u_N": float(np.abs(trajectory.u).max()), "rms_u_N": float(np.sqrt(np.mean(trajectory.u ** 2))),
            "errors": errors, "inside_95": inside,
            "estimates": {k: [e.value, e.half_width, getattr(plant, k)] for k, e in result.estimates.items()},
            "not_identifiable": list(result.not_identifiable),
            "combinations": [c.text for c in result.combinations],
            "heldout_rms_over_sigma_hat": held.rms_over_sigma, "heldout_rms_over_sigma_true": true_rms,
            "heldout_start_rms_over_sigma_hat": held.start_rms_over_sigma, "s2": result.s2,
            "wall_s": result.wall_s, "cpu_s": result.cpu_s, "physics_steps": result.physics_steps}


def ofmpc_floor(fitted: Params, plant: Params, seeds: int = 20) -> dict:
    """Falls of the paper's OfMPC with its Kalman filter (Figs 8-9 from x̿, and Figs 6-7 from x̄) on ``plant``,
    designed on ``fitted``, on Table I, and on the truth."""
    out = {}
    for label, design in (("fitted", fitted), ("nominal", Params()), ("truth", plant)):
        for scenario in ("fig8-9", "fig6-7"):
            base = scenarios.get(scenario)
            falls = 0
            for seed in range(seeds):
                run = base.replace(params=plant, seed=seed, options={**base.options, "params": design})
                tr = pdip_mj.simulate(run)
                falls += tr.fell_at is not None or tr.off_rails_at is not None or tr.diverged_at_s is not None
            out[f"{label} {scenario}"] = falls
            print(f"  OfMPC designed on {label}, {scenario}: {falls}/{seeds} falls", flush=True)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="out/identify_rig")
    parser.add_argument("--plants", type=int, default=5)
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--skip-ofmpc", action="store_true")
    parser.add_argument("--reuse-plants", action="store_true",
                        help="take the 5 plants' rows from an earlier run's floors.json in --out")
    args = parser.parse_args()
    out = pathlib.Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    plants = [draw_plant(rng) for _ in range(args.plants)]
    mass13 = Params().replace(M1=1.3 * Params().M1, M2=1.3 * Params().M2)
    (out / "truth.json").write_text(json.dumps({f"plant{k}": {"params": dataclasses.asdict(p), "input_delay": d}
                                                for k, (p, d) in enumerate(plants)} |
                                               {"mass13": {"params": dataclasses.asdict(mass13), "input_delay": 0.0}},
                                               indent=1))
    rows = json.loads((out / "floors.json").read_text())["plants"] if args.reuse_plants else []
    for k, (plant, delay) in list(enumerate(plants))[len(rows):]:
        print(f"plant{k}: delay {delay * 1e3:g} ms", flush=True)
        rows.append(measure(f"plant{k}", plant, delay, seed=k, out=out))
        _print(rows[-1])
        (out / "floors.json").write_text(json.dumps({"plants": rows}, indent=1))
    floors: dict = {"plants": rows}
    if rows:
        worst = max(abs(r["errors"][k]) for r in rows for k in ("M1", "M2", "ks") if k in r["errors"])
        inside = [v for r in rows for v in r["inside_95"].values()]
        floors["summary"] = {
            "worst_mass_or_spring_error": worst,
            "delay_steps_off": [round(abs(r["delay_fitted_s"] - r["delay_s"]) / PHYSICS_TIMESTEP) for r in rows],
            "coverage": [sum(inside), len(inside)],
            "mu_flagged": [all(m in r["not_identifiable"] for m in ("mu1", "mu2")) for r in rows],
            "heldout_rms_over_sigma": [r["heldout_rms_over_sigma_true"] for r in rows],
            "wall_s": [r["wall_s"] for r in rows], "cpu_s": [r["cpu_s"] for r in rows]}
        print(json.dumps(floors["summary"], indent=1), flush=True)
    if not args.skip_ofmpc:
        print("mass13: cart masses x1.3, no delay", flush=True)
        row = measure("mass13", mass13, 0.0, seed=100, out=out)
        _print(row)
        fitted = Params.from_file(out / "mass13" / "fit" / "params.json")
        floors["mass13"] = row | {"ofmpc_falls": ofmpc_floor(fitted, mass13)}
    (out / "floors.json").write_text(json.dumps(floors, indent=1))
    print(f"wrote {out / 'floors.json'}")


def _print(row: dict) -> None:
    errors = ", ".join(f"{k} {100 * v:+.2f} %{'' if row['inside_95'][k] else ' (out)'}"
                       for k, v in row["errors"].items())
    print(f"  {row['name']}: {errors}; delay {row['delay_fitted_s'] * 1e3:g} ms (truth {row['delay_s'] * 1e3:g}); "
          f"flagged {', '.join(row['not_identifiable'])}; held out {row['heldout_rms_over_sigma_true']:.3f} sigma; "
          f"{row['wall_s']:.0f} s wall, {row['cpu_s']:.0f} s CPU; recorded max|x| {row['max_abs_x_m']:.3f} m, "
          f"max|theta| {row['max_abs_theta_rad']:.3f} rad, rms u {row['rms_u_N']:.2f} N", flush=True)


if __name__ == "__main__":
    main()
