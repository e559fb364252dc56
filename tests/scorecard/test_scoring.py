"""Scorecards through the API: the protocol's runs, the floors (a zero controller scores 0; a controller that
raises gets a card with its failures counted), the card as data, the same bytes whatever runs it, resumption."""

import csv
import json

import numpy as np
import pytest

import pdip_mj
from pdip_mj import InputError, Params, controllers, paper
from pdip_mj.params import PHYSICS_TIMESTEP
from pdip_mj.scorecard import QUICK, STANDARD, Protocol, Scorecard, cases, read_card, score
from pdip_mj.scorecard import protocol as P

PERFORMANCE = [name for name in P.PERFORMANCE]
CRITERIA = PERFORMANCE + list(P.ROBUSTNESS) + ["performance", "robustness", "overall"]


@pytest.fixture(scope="module")
def lqr_card(tmp_path_factory):
    """The quick card of the robust LQR, in a folder, with one worker."""
    out = tmp_path_factory.mktemp("card") / "lqr"
    return out, score("lqr", "balance", preset="robust", out=out, protocol=QUICK)


def test_the_standard_protocol_runs_what_it_says():
    """1018 runs for balance (10 performance, 840 model, 42 for each of the four rig criteria), every one a
    checked Run: the values, starts and pushes as the module docstring gives them."""
    made = cases(pdip_mj.Run("lqr", task="balance"), STANDARD)
    kinds = [c.criterion for c in made]
    assert len(made) == 1018 and kinds.count("performance") == 10 and kinds.count("model") == 20 * 21 * 2
    assert all(kinds.count(k) == 42 for k in ("noise", "force_noise", "lag", "delay"))
    assert len({c.run for c in made}) == 975  # the nominal run, shared by every criterion's nominal value
    perf = [c for c in made if c.criterion == "performance"]
    assert [c.start for c in perf] == ["xbar", "xbarbar"] + [f"random-{s}" for s in range(1, 9)]
    assert perf[0].run.initial_state == tuple(paper.X_BAR) and perf[2].run.initial_state is None
    assert [c.run.seed for c in perf] == [0, 0, *range(1, 9)]
    for c in made:
        assert c.run.duration == 10.0 and c.run.stop_on_fall and c.run.controller == "lqr"
        assert c.run.disturbance == (P.PUSH if c.pushed else None) and (c.start == "xbar") == c.pushed or \
            c.criterion == "performance"
    m1 = [c for c in made if c.parameter == "M1" and not c.pushed]
    assert [c.run.params.M1 for c in m1] == pytest.approx(1.096 * np.linspace(0.5, 1.5, 21))
    assert [c.run.params.Fc1 for c in made if c.parameter == "Fc1" and c.pushed] == pytest.approx(
        np.linspace(0, 0.5, 21))
    j1 = [c.run.params for c in made if c.parameter == "J1"]
    assert all(p.m1 == Params().m1 and p.l1 == Params().l1 for p in j1) and j1[0].J1 == pytest.approx(0.5 * Params().J1)
    delays = [c.run.input_delay for c in made if c.criterion == "delay" and not c.pushed]
    assert delays[0] == 0.0 and delays[-1] == pytest.approx(0.1) and all(
        abs(d / PHYSICS_TIMESTEP - round(d / PHYSICS_TIMESTEP)) < 1e-9 for d in delays)
    assert [c.run.noise_std for c in made if c.criterion == "noise"][-1] == 0.004
    assert {c.run.params for c in made if c.criterion != "model"} == {Params()}
    swing = cases(pdip_mj.Run("swingup", task="swingup"), STANDARD)
    assert len(swing) == 1017 and {c.start for c in swing if c.criterion != "performance"} == {"hanging"}


def test_a_card_counts_what_its_runs_did(lqr_card):
    """Every criterion from runs.csv, recomputed here from the rows; each run simulated again gives its row."""
    out, card = lqr_card
    assert [c.name for c in card.criteria] == CRITERIA and card.protocol["version"] == P.PROTOCOL_VERSION
    assert not card.standard and card.command == "pdip-mj score lqr --task balance --preset robust"
    rows = list(csv.DictReader((out / "runs.csv").open()))
    assert len(rows) == len(cases(pdip_mj.Run("lqr", options={"preset": "robust"}), QUICK)) == 39
    perf = [r for r in rows if r["criterion"] == "performance"]
    ok = [r["success"] == "true" for r in perf]
    assert card.criterion("success").score == sum(ok) / len(perf)
    for name, column in (("time", "time_s"), ("energy", "energy_J"), ("smoothness", "smoothness_N")):
        norm = P.NORMALISATION["balance"][name]
        expected = np.mean([1 - min(float(r[column]) / norm, 1) if r["success"] == "true" else 0 for r in perf])
        assert card.criterion(name).score == pytest.approx(expected, abs=1e-12)
    assert card.performance == pytest.approx(sum(card.criterion(n).score * P.PERFORMANCE_WEIGHTS[n]
                                                 for n in PERFORMANCE[1:]), abs=1e-12)
    for name in P.ROBUSTNESS:
        mine = [r["success"] == "true" for r in rows if r["criterion"] == name]
        assert card.criterion(name).score == sum(mine) / len(mine) and card.criterion(name).runs == len(mine)
    assert card.robustness == pytest.approx(np.mean([card.criterion(n).score for n in P.ROBUSTNESS]), abs=1e-12)
    assert card.overall == pytest.approx((card.performance + card.robustness) / 2, abs=1e-12)
    assert 0 < card.robustness < 1 and 0 < card.performance < 1  # measured 0.500 and 0.776
    xbarbar = next(r for r in perf if r["start"] == "xbarbar")
    tr = pdip_mj.simulate(pdip_mj.Run("lqr", options={"preset": "robust"}, initial_state=tuple(paper.X_BARBAR),
                                      stop_on_fall=True))
    assert (xbarbar["success"] == "true") == tr.stabilised() and float(xbarbar["time_s"]) == tr.settling_time()
    assert float(xbarbar["peak_force_N"]) == np.abs(tr.applied).max() == 5.0
    scores = list(csv.DictReader((out / "scores.csv").open()))
    assert [r["criterion"] for r in scores] == CRITERIA and float(scores[-1]["score"]) == card.overall


def test_a_card_is_data_both_ways(lqr_card, tmp_path):
    """scores.json reads back as the same Scorecard; reading one runs nothing, and anything else is refused."""
    out, card = lqr_card
    assert Scorecard.from_json(card.to_json()) == card == read_card(out) == read_card(out / "scores.json")
    data = json.loads((out / "scores.json").read_text())
    assert data["pdip_mj"] == pdip_mj.__version__ and data["protocol"]["version"] == 1
    assert data["settings"]["name"] == "lqr" and data["settings"]["cancel_disturbance"] is True
    data["controller"], data["options"] = "os:system", {"command": f"touch {tmp_path / 'ran'}"}
    assert Scorecard.from_dict(data).controller == "os:system" and not (tmp_path / "ran").exists()
    for bad, match in (({**data, "criteria": "none"}, "not a pdip-mj scorecard"), ({**data, "format": 9}, "format"),
                       ({**data, "extra": 1}, "unknown scorecard field")):
        with pytest.raises(InputError, match=match):
            Scorecard.from_dict(bad)
    with pytest.raises(InputError, match="not JSON"):
        Scorecard.from_json("{")


def test_a_controller_that_always_returns_zero_scores_zero():
    """The floor, on the quick protocol (tests/scorecard/test_slow.py holds the standard one): no run succeeds, so
    every performance criterion is 0 (a failed run scores 0 on each), and so is the robustness on balance."""
    card = score("tests.zero_controller:Zero", "balance", protocol=QUICK)
    assert set(card.scores().values()) == {0.0} and card.errors == 0 and card.runs == 28


def test_a_controller_that_raises_gets_a_card_with_its_failures_counted(userlaws, tmp_path):
    """Raising on its 10th call (the count survives reset, so each run's fresh controller raises at its 10th
    step), or returning NaN: every run fails, is counted and reported, and the card is made all the same."""
    card = score("userlaws:RaisesAtTen", "balance", out=tmp_path / "raises", protocol=QUICK)
    assert card.runs == card.errors == 28 and set(card.scores().values()) == {0.0}
    assert card.error_texts == (("RuntimeError: the 10th call (at __call__)", 28),)
    assert card.criterion("model").errors == 12 and card.criterion("success").errors == 3
    rows = list(csv.DictReader((tmp_path / "raises" / "runs.csv").open()))
    assert len(rows) == 39 and {r["error"] for r in rows} == {"RuntimeError: the 10th call (at __call__)"}
    nan = score("userlaws:NaNAtFive", "balance", protocol=QUICK)
    assert nan.errors == 28 and "finite" in nan.error_texts[0][0], nan.error_texts


def test_a_plugin_object_and_its_name_give_the_same_card(userlaws):
    """A controller object (each run a pickled copy of it), its class, its module:Class name: the same card, and
    the same scores as the robust LQR it wraps."""
    import userlaws as module

    by_name = score("userlaws:MyController", "balance", protocol=QUICK)
    assert score(module.MyController, "balance", protocol=QUICK) == by_name
    by_object = score(module.MyController(), "balance", protocol=QUICK)
    assert by_object.scores() == by_name.scores() and by_object.command is None and by_object.options is None
    assert by_name.scores() == score("lqr", "balance", preset="robust", protocol=QUICK).scores()
    made = score(controllers.make("lqr", preset="robust"), "balance", protocol=QUICK)
    assert made.scores() == by_name.scores() and made.label == "LQR + disturbance Kalman"


def test_the_card_is_the_same_bytes_rerun_with_two_workers_and_on_dask(lqr_card, tmp_path):
    """Rerun into the same folder (every run read back), into a new one, with two local workers and on a Dask
    cluster: scores.json and runs.csv are the same bytes."""
    from dask.distributed import LocalCluster

    out, card = lqr_card
    files = {name: (out / name).read_bytes() for name in ("scores.json", "runs.csv", "scores.csv")}
    log = (out / "runs.jsonl").read_bytes()
    assert score("lqr", "balance", preset="robust", out=out, protocol=QUICK) == card
    assert (out / "runs.jsonl").read_bytes() == log  # nothing computed again
    score("lqr", "balance", preset="robust", out=tmp_path / "two", jobs=2, protocol=QUICK)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        score("lqr", "balance", preset="robust", out=tmp_path / "dask", scheduler=cluster.scheduler_address,
              protocol=QUICK)
    for folder in (out, tmp_path / "two", tmp_path / "dask"):
        assert {name: (folder / name).read_bytes() for name in files} == files, folder


def test_a_killed_card_resumes_computing_only_what_is_missing(lqr_card, tmp_path):
    out, card = lqr_card
    lines = (out / "runs.jsonl").read_text().splitlines()
    folder = tmp_path / "resumed"
    folder.mkdir()
    (folder / "scorecard.json").write_text((out / "scorecard.json").read_text())
    (folder / "runs.jsonl").write_text("\n".join(lines[:20]) + "\n" + lines[20][:50])  # killed mid-line
    assert score("lqr", "balance", preset="robust", out=folder, protocol=QUICK) == card
    after = (folder / "runs.jsonl").read_text().splitlines()
    assert len(after) == len(lines) + 1 and after[:20] == lines[:20]  # the cut line is skipped, and redone
    assert (folder / "scores.json").read_bytes() == (out / "scores.json").read_bytes()


def test_runs_of_another_version_are_computed_again_never_mixed(lqr_card, tmp_path):
    """A folder whose runs another pdip-mj (or protocol) version made, each with a success flipped: one warning,
    every run computed again, the card as a fresh one."""
    out, card = lqr_card
    folder = tmp_path / "old"
    folder.mkdir()
    old = [json.loads(line) for line in (out / "runs.jsonl").read_text().splitlines()]
    stale = [{**row, "pdip_mj": "0.0.1", "success": not row["success"]} for row in old[:10]]
    stale += [{**row, "protocol": 0, "success": not row["success"]} for row in old[10:]]
    (folder / "runs.jsonl").write_text("".join(json.dumps(r) + "\n" for r in stale))
    marker = json.loads((out / "scorecard.json").read_text())
    (folder / "scorecard.json").write_text(json.dumps({**marker, "pdip_mj": "0.0.1"}))
    with pytest.warns(UserWarning) as caught:
        again = score("lqr", "balance", preset="robust", out=folder, protocol=QUICK)
    assert len(caught) == 1 and "computed again" in str(caught[0].message)
    assert "pdip-mj 0.0.1" in str(caught[0].message) and "protocol 0" in str(caught[0].message)
    assert again == card and (folder / "scores.json").read_bytes() == (out / "scores.json").read_bytes()


def test_the_swing_up_card():
    """The swing-up controller's quick card: it swings up from hanging and from the random start (success 1.0
    measured), settling in about 5.6 s."""
    card = score("swingup", "swingup", protocol=QUICK)
    assert card.criterion("success").score == 1.0 and 0 < card.performance < 1 and card.runs == 27
    assert card.criterion("time").mean == pytest.approx(5.6, abs=0.5)


@pytest.mark.parametrize("call, match", [
    (lambda: score("pid", "balance"), "unknown controller 'pid'"),
    (lambda: score("lqr", "walk"), "task is one of balance, swingup"),
    (lambda: score("lqr", "swingup_sparse"), "a registered task the protocol does not cover"),
    (lambda: score("lqr", preset="fast"), "has no preset 'fast'"),
    (lambda: score("lqr", options={"gain": 2}), r"takes no option\(s\) \['gain'\]"),
    (lambda: score("lqr", observer="oracle"), "unknown observer"),
    (lambda: score("lqr", jobs=0), "jobs must be"),
    (lambda: score(3.0), "a scorecard's controller is a name"),
    (lambda: score(lambda ts: np.zeros(2)), "cannot be sent to a run"),
    (lambda: score(controllers.make("lqr"), preset="robust"), "a controller object comes with its settings"),
    (lambda: score("lqr", protocol=Protocol(steps=1)), "steps must be an integer >= 2"),
    (lambda: score("lqr", protocol=Protocol(parameters=("g",))), "parameters: each of"),
    (lambda: score("lqr", protocol={"steps": 3}), "protocol must be a pdip_mj.scorecard.Protocol"),
])
def test_bad_input_is_one_input_error(call, match, tmp_path):
    with pytest.raises(InputError, match=match):
        call()
