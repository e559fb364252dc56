"""Presets (`pdip_mj.controllers.presets`): the paper's configuration and the robust one, through
`controllers.make(name, preset=...)` and a `Run`; the LQR that cancels d̂; the disturbance EKF.

The full robustness floors (every parameter over ×[0.5, 1.5], 20 seeds, the joint Monte-Carlo) are in
``pdip-mj robustness`` and the slow tests here; the fast ones check a corner of each."""

import numpy as np
import pytest

import pdip_mj
from pdip_mj import Disturbance, InputError, Params, Run, controllers, paper
from pdip_mj.controllers.presets import DESIGN_SCALES, PRESETS

P0 = Params()
BAND = 0.02  # m and rad: the band of Figs 8-9 (the 1 cm band is noise-limited from x̿, ERRATA 14)


def _outcome(tr, hold=2.0):
    """'fell', 'held' (up, outside the band over the last ``hold`` s) or 'ok'."""
    if tr.fell_at is not None or tr.off_rails_at is not None or tr.diverged:
        return "fell"
    return "ok" if np.abs(tr.goal_error[tr.t >= tr.t[-1] - hold]).max() <= BAND else "held"


def test_every_mpc_and_the_lqr_has_both_presets():
    assert {name: sorted(p) for name, p in PRESETS.items()} == {n: ["paper", "robust"]
                                                                for n in ("ofmpc", "nmpc", "lqr")}
    for name in PRESETS:
        assert "preset" in controllers.describe(name)[1]
        paper_one = controllers.make(name, preset="paper")
        assert paper_one.label.endswith("+ Kalman") and paper_one.observer.options == {
            "Qn": np.eye(8).tolist(), "Rn": np.eye(4).tolist()}
        robust = controllers.make(name, preset="robust")
        assert robust.observer.name == ("disturbance-ekf" if name == "nmpc" else "disturbance")
        assert robust.settings["preset"] == "robust"
        for field, k in DESIGN_SCALES[(name, "robust")].items():
            assert getattr(robust.params, field) == pytest.approx(getattr(P0, field) * k)


def test_the_paper_preset_is_the_paper_configuration_bit_for_bit():
    a = pdip_mj.simulate(controllers.make("ofmpc", preset="paper"), paper.X_BARBAR, duration=3, noise_snr_db=35, seed=1)
    b = pdip_mj.simulate(controllers.make("ofmpc", observer="kalman"), paper.X_BARBAR, duration=3, noise_snr_db=35,
                         seed=1)
    np.testing.assert_array_equal(a.u, b.u)


def test_a_preset_is_defaults_under_the_given_options():
    c = controllers.make("ofmpc", preset="robust", N=20, params=P0.replace(M1=2.0))
    assert c.N == 20 and c.params.M1 == pytest.approx(2.0 * 1.5)  # params: the rig's nominal, scaled
    assert controllers.make("ofmpc", preset="robust", observer="kalman").observer.name == "kalman"  # its Qd dropped
    with pytest.raises(InputError, match="no preset 'fast'; its presets: paper, robust"):
        controllers.make("ofmpc", preset="fast")
    with pytest.raises(InputError, match="has no presets"):
        controllers.make("swingup", preset="robust")


def test_a_run_with_a_preset_reruns_exactly(tmp_path):
    run = Run(controller="lqr", options={"preset": "robust"}, initial_state=paper.X_BARBAR, duration=3,
              noise_snr_db=35, seed=2)
    tr = pdip_mj.simulate(run)
    assert tr.label == "LQR + disturbance Kalman"
    again = pdip_mj.closed_loop.rerun(tr.summary())
    np.testing.assert_array_equal(tr.u, again.u)


@pytest.mark.parametrize("name", ["ofmpc", "nmpc", "lqr"])
def test_the_robust_preset_holds_the_range_corners_offset_free(name):
    """From x̿ at 35 dB: M1, M2, m2 and k_s at ×0.7 and ×1.3, 2 seeds: none falls (the robust presets' floor over
    ×[0.7, 1.3]) and at least 15 of the 16 end inside 2 cm / 0.02 rad over the last 2 s (measured: 16, 16 and 15
    for the OfMPC, the LQR and the NMPC); a 0.5 N push on cart 2 with every mass ×1.2 leaves a mean output
    ≤ 3e-3 over the last 2 s."""
    c = controllers.make(name, preset="robust")
    outcomes = {}
    for field in ("M1", "M2", "m2", "ks"):
        for scale in (0.7, 1.3):
            for seed in (0, 1):
                tr = pdip_mj.simulate(c, paper.X_BARBAR, duration=10, noise_snr_db=35, seed=seed,
                                      params=P0.replace(**{field: getattr(P0, field) * scale}), stop_on_fall=True)
                outcomes[(field, scale, seed)] = _outcome(tr)
    misses = {k: v for k, v in outcomes.items() if v != "ok"}
    assert "fell" not in misses.values() and len(misses) <= 1, misses
    tr = pdip_mj.simulate(c, paper.X_BAR, duration=15, noise_snr_db=35, seed=3, params=P0.scaled_masses(1.2),
                          disturbance=Disturbance((0, 0, 0.5, 0), "step", start=1.0))
    offset = np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max()
    assert _outcome(tr) == "ok" and offset <= 3e-3, offset


def test_the_paper_configuration_falls_where_the_robust_one_holds():
    """The reason for the preset (M1 = 0.99 kg): with one cart 10 % lighter or heavier than its
    model, the paper's Kalman-filter OfMPC falls from x̿ (measured: at 6.1-7.0 s, every seed); the robust preset
    settles."""
    outcomes = {preset: [_outcome(pdip_mj.simulate(controllers.make("ofmpc", preset=preset), paper.X_BARBAR,
                                                   duration=10, noise_snr_db=35, seed=s, params=P0.replace(M1=M1),
                                                   stop_on_fall=True))
                         for M1 in (0.99, 1.21) for s in range(2)] for preset in ("paper", "robust")}
    assert outcomes == {"paper": ["fell"] * 4, "robust": ["ok"] * 4}, outcomes


def test_the_lqr_cancels_the_estimated_push_only_when_told():
    kw = dict(preset="robust")
    push = Disturbance((0.5, 0, 0, 0), "step", start=1.0)
    offsets = {}
    for cancel in (False, True):
        tr = pdip_mj.simulate(controllers.make("lqr", cancel_disturbance=cancel, **kw), paper.X_BAR, duration=15,
                              noise_snr_db=35, seed=0, disturbance=push)
        offsets[cancel] = np.abs(tr.y[tr.t >= 13.0].mean(axis=0)).max()
    assert offsets[True] <= 3e-3 and offsets[False] > 10 * 3e-3, offsets  # measured 9e-5 against 6e-2
    with pytest.raises(InputError, match="needs an observer that estimates the push"):
        controllers.make("lqr", cancel_disturbance=True)
    with pytest.raises(InputError, match="True or False"):
        controllers.make("lqr", observer="disturbance", cancel_disturbance="yes")


def test_the_disturbance_ekf_estimates_the_push_and_keeps_the_nmpc_offset_free():
    push = Disturbance((0.5, 0, 0, 0), "step", start=1.0)
    results = {}
    for observer in ("ekf", "disturbance-ekf"):
        c = controllers.make("nmpc", observer=observer)
        tr = pdip_mj.simulate(c, paper.X_BAR, duration=12, noise_std=0.002, seed=0, disturbance=push)
        results[observer] = (np.abs(tr.y[tr.t >= 10.0].mean(axis=0)).max(), tr.d_hat[-1])
    offset, d_hat = results["disturbance-ekf"]
    assert offset <= 2e-3 < results["ekf"][0], results  # the plain EKF is biased by the push
    np.testing.assert_allclose(d_hat, [0.5, 0.0], atol=0.03)  # the nominal plant: d̂ is the push itself
    assert np.isnan(results["ekf"][1]).all()
    with pytest.raises(InputError, match="disturbance_std"):
        controllers.make("nmpc", observer="disturbance-ekf", observer_options={"disturbance_std": -1})


def test_a_preset_keeps_the_given_design_model_and_the_observer_options_key_by_key():
    """``params`` with any preset is the design model (scaled only by a preset that has scales); another
    observer drops the preset's settings of its own (the LQR's cancel_disturbance too); observer options given
    are merged into the preset's, key by key."""
    rig = P0.replace(M1=2.0)
    for name in PRESETS:
        assert controllers.make(name, preset="paper", params=rig).params.M1 == 2.0
    assert controllers.make("lqr", preset="robust", observer="kalman").label == "LQR + Kalman"
    nmpc = controllers.make("nmpc", preset="robust", observer_options={"noise_std": 0.003})
    assert nmpc.observer.options["noise_std"] == 0.003
    assert nmpc.observer.options["disturbance_std"] == PRESETS["nmpc"]["robust"]["observer_options"]["disturbance_std"]


def test_a_sweep_with_a_bad_option_is_refused_before_it_runs(tmp_path):
    from pdip_mj.sweep import Sweep

    with pytest.raises(InputError, match="N must be an integer"):
        Sweep.build("ofmpc", samples=1, options={"preset": "robust", "N": "abc"})


def test_the_disturbance_ekf_predicts_with_its_push():
    c = controllers.make("nmpc", observer="disturbance-ekf")
    z = np.r_[paper.X_BAR, 0.5, 0.0]
    pushed = c.observer.predict(z, [0.0, 0.0])
    np.testing.assert_allclose(pushed[:8], c.observer.predict(np.r_[paper.X_BAR, 0.0, 0.0], [0.5, 0.0])[:8])
    np.testing.assert_array_equal(pushed[8:], [0.5, 0.0])
