"""How far the delay-aware controllers hold a delayed plant: each part prints a markdown table and the whole
writes out/bench/delay.json (with the commit and the versions).

- ``table``: full state from x̿ on a plant with ``input_delay`` D, each controller told ``delay=D`` and told nothing:
  the 1 cm / 0.01 rad settling time (or when it fell).
- ``robust``: outputs only at 35 dB, ``preset="robust"`` told ``delay=0.05`` (and told nothing) on a 50 ms plant,
  from x̄ and x̿ over SEEDS seeds: falls and the latest entry into 2 cm / 0.02 rad; nominal and cart masses ×1.2.
- ``rig``: the typical rig (`pdip_mj.rig.RIGS`), 35 dB, robust presets told ``delay`` = input_delay + actuator_tau
  (the lag counted as delay) or nothing: falls from x̄, x̿ over SEEDS seeds; M1, M2, m1, m2, ks alone at
  ×0.7 … ×1.3 from x̿ over SEEDS // 2 seeds (told only); the swing-up over 100 seeds, told and not.

Run: ``python bench/bench_delay.py [table|robust|rig|all] [--seeds 40] [--jobs 2]``.
"""

from __future__ import annotations

import argparse
import concurrent.futures
import json
import pathlib
import subprocess

import numpy as np

BAND_2CM = (0.02,) * 4
DELAYS = (0.025, 0.05, 0.075, 0.1, 0.125, 0.15, 0.2)
FULL_STATE = [("lqr", {}), ("ofmpc", {}), ("nmpc", {}), ("nmpc-rti", {}), ("ofmpc", {"form": "disturbance"})]
ROBUST = ("ofmpc", "nmpc", "lqr")
SCALES = (0.7, 0.8, 0.9, 1.0, 1.1, 1.2, 1.3)
ONE_AT_A_TIME = ("M1", "M2", "m1", "m2", "ks")
HEADER = "| runs | falls | latest 2 cm entry | never entered |\n| --- | --- | --- | --- | --- |"
OUT = pathlib.Path(__file__).resolve().parent.parent / "out" / "bench" / "delay.json"


def outcome(run_json: str) -> dict:
    """One run's verdicts: fell (or left the rails, or diverged), the 1 cm and 2 cm settling times, fallbacks."""
    from threadpoolctl import threadpool_limits

    import pdip_mj

    with threadpool_limits(1):
        tr = pdip_mj.simulate(pdip_mj.Run.from_json(run_json))
    s = tr.summary()
    fell = any(s[k] is not None for k in ("fell_at_s", "off_rails_at_s", "diverged_at_s"))
    return {"fell": fell, "fell_at_s": s["fell_at_s"], "settle_1cm": s["settling_time_s"],
            "settle_2cm": tr.settling_time(np.asarray(BAND_2CM)), "fallbacks": s["fallback_count"]}


def run_all(runs: list, jobs: int) -> list[dict]:
    texts = [r.to_json() for r in runs]
    if jobs == 1:
        return [outcome(t) for t in texts]
    with concurrent.futures.ProcessPoolExecutor(jobs) as pool:
        return list(pool.map(outcome, texts, chunksize=4))


def falls(outs: list[dict]) -> dict:
    """Falls, the latest 2 cm entry of those that held (None if one never entered) and the fallbacks."""
    held = [o["settle_2cm"] for o in outs if not o["fell"]]
    latest = max(held) if held and all(v is not None for v in held) else None
    return {"runs": len(outs), "falls": sum(o["fell"] for o in outs), "latest_2cm_s": latest,
            "never_entered": sum(v is None for v in held), "fallbacks": sum(o["fallbacks"] for o in outs)}


def cell(o: dict) -> str:
    return (f"fell at {o['fell_at_s']:.2f} s" if o["fell_at_s"] is not None else "fell" if o["fell"] else
            f"{o['settle_1cm']:.2f} s" if o["settle_1cm"] is not None else "not settled")


def table(jobs: int) -> dict:
    import pdip_mj
    from pdip_mj import paper

    keys, runs = [], []
    for name, options in FULL_STATE:
        for delay in DELAYS:
            for told in (True, False):
                keys.append((name + "".join(f", {k}={v}" for k, v in options.items()), delay, told))
                runs.append(pdip_mj.Run(name, options={**options, "delay": delay if told else 0.0},
                                        initial_state=tuple(paper.X_BARBAR), duration=10.0, input_delay=delay))
    result: dict = {}
    for (label, delay, told), o in zip(keys, run_all(runs, jobs)):
        result.setdefault(f"{label} {'told' if told else 'unaware'}", {})[f"{delay:g}"] = o
    print("| controller | " + " | ".join(f"{d * 1000:g} ms" for d in DELAYS) + " |")
    print("|" + " --- |" * (len(DELAYS) + 1))
    for label, row in result.items():
        print(f"| {label} | " + " | ".join(cell(row[f'{d:g}']) for d in DELAYS) + " |")
    return result


def _robust_runs(name: str, delay: float, seeds: int, **facts) -> list:
    import pdip_mj
    from pdip_mj import paper

    return [pdip_mj.Run(name, options={"preset": "robust", "delay": delay}, initial_state=tuple(x0),
                        noise_snr_db=35.0, seed=seed, duration=10.0, stop_on_fall=True, **facts)
            for x0 in (paper.X_BAR, paper.X_BARBAR) for seed in range(seeds)]


def _row(label: str, summary: dict) -> str:
    latest = "-" if summary["latest_2cm_s"] is None else f"{summary['latest_2cm_s']:.2f} s"
    return f"| {label} | {summary['runs']} | {summary['falls']} | {latest} | {summary['never_entered']} |"


def robust(seeds: int, jobs: int) -> dict:
    import pdip_mj

    result = {}
    print("| robust preset, plant 50 ms " + HEADER)
    nominal = pdip_mj.Params()
    for name in ROBUST:
        for told in (0.05, 0.0):
            for heavy in (1.0, 1.2):
                plant = nominal.replace(M1=nominal.M1 * heavy, M2=nominal.M2 * heavy)
                label = f"{name} delay={told:g}, cart masses x{heavy:g}"
                result[label] = falls(run_all(_robust_runs(name, told, seeds, input_delay=0.05, params=plant), jobs))
                print(_row(label, result[label]), flush=True)
    return result


def rig(seeds: int, jobs: int) -> dict:
    import pdip_mj
    from pdip_mj import paper, scenarios
    from pdip_mj import rig as rigs

    effects = rigs.RIGS["typical"]
    facts = {"input_delay": effects.input_delay, "actuator_tau": effects.actuator_tau,
             "force_noise_std": effects.force_noise_std, "encoder_resolution": effects.encoder_resolution}
    told = effects.input_delay + effects.actuator_tau
    result: dict = {"starts": {}, "one_at_a_time": {}, "swingup": {}}
    print("| robust preset, typical rig " + HEADER)
    for name in ROBUST:
        for delay in (told, 0.0):
            label = f"{name} delay={delay:g}"
            result["starts"][label] = falls(run_all(_robust_runs(name, delay, seeds, **facts), jobs))
            print(_row(label, result["starts"][label]), flush=True)
    print("\n| robust preset told the rig | " + " | ".join(ONE_AT_A_TIME) + " |\n|" + " --- |" * 6)
    nominal = pdip_mj.Params()
    for name in ROBUST:
        counts = []
        for field in ONE_AT_A_TIME:
            per_scale = {}
            for scale in SCALES:
                plant = nominal.replace(**{field: getattr(nominal, field) * scale})
                runs = [pdip_mj.Run(name, options={"preset": "robust", "delay": told}, noise_snr_db=35.0, seed=seed,
                                    initial_state=tuple(paper.X_BARBAR), duration=10.0, stop_on_fall=True,
                                    params=plant, **facts) for seed in range(seeds // 2)]
                per_scale[f"{scale:g}"] = falls(run_all(runs, jobs))["falls"]
            result["one_at_a_time"][f"{name} {field}"] = per_scale
            counts.append(", ".join(f"x{s}: {n}" for s, n in per_scale.items() if n) or "0")
        print(f"| {name} ({len(ONE_AT_A_TIME) * len(SCALES) * (seeds // 2)} runs) | " + " | ".join(counts) + " |",
              flush=True)
    print("\n| swing-up, typical rig | settled | median | worst |\n| --- | --- | --- | --- |")
    swingup = scenarios.get("swingup")
    for delay in (told, 0.0):
        runs = [swingup.replace(seed=seed, options={**swingup.options, "delay": delay}, **facts) for seed in range(100)]
        settled = [o["settle_1cm"] for o in run_all(runs, jobs) if not o["fell"] and o["settle_1cm"] is not None]
        result["swingup"][f"delay={delay:g}"] = {"runs": 100, "settled": len(settled),
                                                 "median_s": float(np.median(settled)) if settled else None,
                                                 "worst_s": max(settled) if settled else None}
        r = result["swingup"][f"delay={delay:g}"]
        print(f"| delay={delay:g} | {r['settled']}/100 | {r['median_s']:.2f} s | {r['worst_s']:.2f} s |", flush=True)
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("part", nargs="?", default="all", choices=("table", "robust", "rig", "all"))
    parser.add_argument("--seeds", type=int, default=40)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    import mujoco

    import pdip_mj

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    result = json.loads(OUT.read_text()) if OUT.exists() else {}
    result.update({"commit": commit, "pdip_mj": pdip_mj.__version__, "mujoco": mujoco.__version__})
    for part, measure in (("table", lambda: table(args.jobs)), ("robust", lambda: robust(args.seeds, args.jobs)),
                          ("rig", lambda: rig(args.seeds, args.jobs))):
        if args.part in (part, "all"):
            result[part] = measure()
            print()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(result, indent=1))
    print(f"written {OUT}")


if __name__ == "__main__":
    main()
