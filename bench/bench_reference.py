"""How good the package NMPC's successive linearisation is: the package NMPC (one QP per step on
the model linearised at the current estimate) against the converged NMPC of the same problem (CasADi +
IPOPT, multiple shooting) and the same problem in do-mpc (`pdip_mj.controllers.reference`, the ``bench``
extra), on the same machine in the
same run.  Run: ``make bench`` or ``.venv/bin/python bench/bench_reference.py`` (needs the ``bench`` extra).

1. **Settling and step times.**  From the NMPC starts of docs/comparison.md (x̄, x̿, and opposite cart offsets x1 = −x2
   = 2, 3, 5 and 8 cm at rest), 10 s each, the controllers interleaved start by start (each built once,
   reset by each run); ``Trajectory.summary()["settling_time_s"]`` (1 cm / 0.01 rad, held to the end) and
   every step's whole-step wall time (`Diagnostics.solve_time`, the first step of each run, the cold start,
   left out), pooled per controller: median and p99.  Floor: the package NMPC ≥ 50× faster than do-mpc
   (median).
2. **Maps.**  The antisymmetric plane of docs/sweeps.md (x1 = −x2 ∈ ±0.1 m × θ1 = −θ2 ∈ ±0.2 rad, 21 × 21, 8 s), one
   ``pdip-mj sweep --jobs 1`` per controller into ``out/maps/reference_*`` (resumed from there: a complete
   folder costs the sweep's check build of its controller, ~20 s for the converged NMPC, ~90 s for do-mpc;
   from scratch the converged NMPC's map took 55 min of one core here, do-mpc's 75 min).  The area the
   package NMPC stabilises as a fraction of the converged NMPC's (floor 90 %), the others' too, and cell by
   cell, how many starts one stabilises and the other does not.
3. **What closes the gap.**  The package NMPC solves a step whose QP is infeasible (the LQR tail's inputs
   held within ±u_max over all 30 moves) without the tail's input rows (fallback ``tail_limits_dropped``,
   `pdip_mj.controllers.nmpc`), where the converged NMPC applies IPOPT's least-infeasible iterate.  Beside it:
   the NMPC iterated (``nmpc-iterated``, a prototype: the package's step, then up to 2 further linearisations
   along the predicted trajectory), and the package NMPC with its input limits held over the free moves only
   (``input_horizon=8``, a package option, another problem), in both of the above; and the converged NMPC
   with ``input_horizon=8`` from the starts where that NMPC does not stabilise (cached in
   ``out/maps/reference_converged_input8_on_nmpc_failures.json``).

The machine is shared: step times are wall times beside whatever else runs (the load average is printed).
"""

import csv
import json
import os
import pathlib
import platform
import subprocess
import time

import numpy as np
from bench_json import write

import pdip_mj
from pdip_mj import controllers, paper

ROOT = pathlib.Path(__file__).resolve().parents[1]

DURATION = 10.0
STARTS = {"x̄": paper.X_BAR, "x̿": paper.X_BARBAR,
          **{f"x1 = −x2 = {a:g} cm": np.array([a / 100, 0, -a / 100, 0, 0, 0, 0, 0]) for a in (2, 3, 5, 8)}}
NMPC, CONVERGED, DOMPC = "NMPC (package)", "converged NMPC (IPOPT)", "do-mpc"
ITERATED, INPUT8 = "NMPC iterated ≤ 3× (prototype)", "NMPC, input_horizon=8"
#: label: (controller name, options, map folder)
CONTROLLERS = {NMPC: ("nmpc", {}, "reference_nmpc"),
               CONVERGED: ("converged-nmpc", {}, "reference_converged"),
               DOMPC: ("do-mpc", {}, "reference_dompc"),
               ITERATED: ("nmpc-iterated", {}, "reference_iterated"),
               INPUT8: ("nmpc", {"input_horizon": 8}, "reference_nmpc_input8")}
MAP_AXES = ["--axis", "x1,-x2=-0.1:0.1:21", "--axis", "theta1,-theta2=-0.2:0.2:21", "--duration", "8"]
FLOOR_SPEED, FLOOR_AREA = 50.0, 0.90
MAPS = ROOT / "out" / "maps"
INPUT8_CHECK = MAPS / "reference_converged_input8_on_nmpc_failures.json"


def closed_loop() -> dict:
    """Settling times and pooled step times, the controllers interleaved start by start."""
    built = {}
    for label, (name, options, _) in CONTROLLERS.items():
        start = time.perf_counter()
        built[label] = controllers.make(name, **options)
        print(f"built {label} in {time.perf_counter() - start:.1f} s", flush=True)
    settle: dict[str, dict] = {s: {} for s in STARTS}
    steps: dict[str, list] = {label: [] for label in built}
    iterations: dict[str, list] = {label: [] for label in built}
    fallbacks = {label: 0 for label in built}
    for start_label, x0 in STARTS.items():
        for label, controller in built.items():
            tr = pdip_mj.simulate(controller, x0, duration=DURATION)
            summary = tr.summary()
            settle[start_label][label] = {"settling_time_s": summary["settling_time_s"], "fell": summary["fell"],
                                          "fallbacks": summary["fallback_count"],
                                          "max_abs_u_N": summary["max_abs_u_N"]}
            steps[label].extend(tr.solve_time[1:].tolist())
            iterations[label].extend(np.asarray(tr.iterations)[1:].tolist())
            fallbacks[label] += summary["fallback_count"]  # steps relaxed, failed or not accepted
    times = {label: {"median_us": float(np.median(t) * 1e6), "p99_us": float(np.percentile(t, 99) * 1e6),
                     "steps": len(t) + len(STARTS), "median_iterations": float(np.median(iterations[label])),
                     "fallback_steps": fallbacks[label]} for label, t in steps.items()}
    return {"settle": settle, "times": times}


def run_map(name: str, options: dict, folder: str) -> pathlib.Path:
    """One controller's antisymmetric map, by the CLI (resumed from its folder)."""
    out = MAPS / folder
    flags = [f for key, value in options.items() for f in ("--option", f"{key}={value}")]
    command = [str(ROOT / ".venv" / "bin" / "pdip-mj"), "sweep", "--controllers", name, *flags, *MAP_AXES,
               "--jobs", "1", "--out", str(out), "--quiet"]
    start = time.perf_counter()
    subprocess.run(command, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    print(f"map {folder}: {time.perf_counter() - start:.0f} s", flush=True)
    return out


def read_map(out: pathlib.Path) -> tuple[dict, dict]:
    """({(x1, θ1): stabilised}, the controller's summary.json entry with ``with_fallbacks``: the stabilised
    runs with any fallback step: the package NMPC's relaxed steps, a solve that failed or was not accepted)."""
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    cells = {(float(r["x1"]), float(r["theta1"])): r["success"].lower() == "true" for r in rows}
    summary = next(iter(json.loads((out / "summary.json").read_text())["controllers"].values()))
    summary["with_fallbacks"] = sum(r["success"].lower() == "true" and float(r["fallbacks"] or 0) > 0 for r in rows)
    return cells, summary


def converged_input8(cells: dict) -> list:
    """The converged NMPC with ``input_horizon=8`` from each start the NMPC with it does not stabilise (8 s,
    as the maps), cached."""
    starts = sorted(k for k, ok in cells.items() if not ok)
    if INPUT8_CHECK.exists():
        cached = json.loads(INPUT8_CHECK.read_text())
        if sorted((c["x1"], c["theta1"]) for c in cached) == starts:
            return cached
    controller, out = controllers.make("converged-nmpc", input_horizon=8), []
    for x1, theta1 in starts:
        tr = pdip_mj.simulate(controller, [x1, theta1, -x1, -theta1, 0, 0, 0, 0], duration=8, stop_on_fall=True)
        summary = tr.summary()
        out.append({"x1": x1, "theta1": theta1, "stabilised": summary["stabilised"], "fell": summary["fell"],
                    "fallbacks": summary["fallback_count"]})
    INPUT8_CHECK.write_text(json.dumps(out, indent=1) + "\n")
    return out


def settle_text(entry: dict) -> str:
    if entry["fell"]:
        return "fell"
    if entry["settling_time_s"] is None:
        return "not settled"
    return f"{entry['settling_time_s']:.2f} s" + (f" ({entry['fallbacks']} fallbacks)" if entry["fallbacks"] else "")


def main() -> None:
    load = os.getloadavg()
    print(f"# Reference NMPCs: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}, load average {load[0]:.2f} at the start\n", flush=True)
    results = closed_loop()
    maps = {label: read_map(run_map(*spec)) for label, spec in CONTROLLERS.items()}
    labels = list(CONTROLLERS)

    tables: dict[str, dict] = {}

    def show(key: str, headers: list[str], rows: list[list[str]]) -> None:
        """Print a table as Markdown and keep it for docs/bench/reference.json."""
        tables[key] = {"headers": headers, "rows": rows}
        print("\n| " + " | ".join(headers) + " |\n|" + " --- |" * len(headers))
        for row in rows:
            print("| " + " | ".join(row) + " |")

    show("steps", ["controller", "step median", "step p99", "iterations (median)", "steps with a fallback"],
         [[label, f"{t['median_us'] / 1e3:.3g} ms", f"{t['p99_us'] / 1e3:.3g} ms", f"{t['median_iterations']:g}",
           f"{t['fallback_steps']} of {t['steps']}"] for label, t in ((k, results["times"][k]) for k in labels)])
    median = {label: results["times"][label]["median_us"] for label in labels}
    ratio = median[DOMPC] / median[NMPC]
    speed = (f"The package NMPC is {ratio:.0f}× faster than do-mpc (floor {FLOOR_SPEED:g}×: "
             f"{'met' if ratio >= FLOOR_SPEED else 'NOT met'}) and {median[CONVERGED] / median[NMPC]:.0f}× faster "
             f"than the converged NMPC (medians).")
    print("\n" + speed)
    tables["speed"] = {"headers": ["speed"], "rows": [[speed]]}

    show("settling", ["start (10 s)", *labels],
         [[start_label, *(settle_text(results["settle"][start_label][label]) for label in labels)]
          for start_label in STARTS])

    reference = maps[CONVERGED][1]["area_stabilised"]
    fractions = {label: maps[label][1]["area_stabilised"] / reference for label in labels}
    show("area", ["antisymmetric plane, 21 × 21, 8 s", "stabilised", "of which with fallback steps", "area",
                  "fraction of the converged NMPC's"],
         [[label, f"{e['stabilised']} of {e['runs']}", f"{e['with_fallbacks']}", f"{e['area_stabilised']:.4f} m·rad",
           f"{100 * fractions[label]:.1f} %"] for label, e in ((k, maps[k][1]) for k in labels)])
    print(f"\nFloor: the package NMPC ≥ {100 * FLOOR_AREA:g} % of the converged NMPC's area: "
          f"{'met' if fractions[NMPC] >= FLOOR_AREA else 'NOT met'}.")

    agreement = {}
    for a, b in ((NMPC, CONVERGED), (DOMPC, CONVERGED), (ITERATED, CONVERGED), (INPUT8, CONVERGED), (NMPC, DOMPC)):
        ca, cb = maps[a][0], maps[b][0]
        agreement[f"{a} vs {b}"] = [sum(ca[k] and cb[k] for k in ca), sum(ca[k] and not cb[k] for k in ca),
                                    sum(cb[k] and not ca[k] for k in ca), sum(not ca[k] and not cb[k] for k in ca)]
    show("agreement", ["cell by cell (first vs second)", "both stabilise", "only the first", "only the second",
                       "neither"], [[pair, *map(str, counts)] for pair, counts in agreement.items()])

    check = converged_input8(maps[INPUT8][0])
    gained = sum(c["stabilised"] for c in check)
    ours = maps[INPUT8][1]["stabilised"]
    print(f"\nThe converged NMPC with input_horizon=8 stabilises {gained} of the {len(check)} starts the NMPC with "
          f"it does not: if it also holds the NMPC's {ours}, the NMPC's share of its area is "
          f"{100 * ours / (ours + gained):.1f} %.")
    load = os.getloadavg()
    print(f"\nload average {load[0]:.2f} at the end")
    out = ROOT / "out" / "bench"
    out.mkdir(parents=True, exist_ok=True)
    (out / "reference.json").write_text(json.dumps(
        {**results, "speed_ratio_dompc_over_nmpc": ratio, "maps": {label: maps[label][1] for label in labels},
         "area_fractions": fractions, "cell_agreement": agreement, "converged_input8_on_nmpc_input8_failures":
         {"starts": len(check), "stabilised": gained}}, indent=2) + "\n")
    write("reference", "bench/bench_reference.py", tables)


if __name__ == "__main__":
    main()
