"""``pdip-mj check-model`` (the cross-checks of MuJoCo against the analytic model and the paper, as one text:
`model_report`) and ``pdip-mj export-model``."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from pdip_mj import crosschecks, lagrangian, paper
from pdip_mj.controllers import design
from pdip_mj.model import export
from pdip_mj.params import STATES, Params

__all__ = ["add_parsers", "model_report"]


def add_parsers(sub: Any) -> None:
    """The ``check-model`` and ``export-model`` subcommands."""
    check = sub.add_parser("check-model", help="cross-check MuJoCo against the analytic model and the paper")
    check.set_defaults(run=_check_model)
    exporting = sub.add_parser("export-model", help="write the MJCF of the default Params (models/pdip.xml)")
    exporting.add_argument("--out", default=None,
                        help="path to write (default: models/pdip.xml of the source checkout; required when installed)")
    exporting.set_defaults(run=_export_model)


def model_report() -> str:
    """The cross-checks' report, as ``pdip-mj check-model`` prints it: MuJoCo's q̈ against the analytic model,
    the paper geometry's deviation (ERRATA 6), the linearisation against finite differences and the printed A
    and B (ERRATA 7), the open-loop poles, and the Kalman gain beside the printed one (ERRATA 12)."""
    heavy = Params().replace(M1=2.0, M2=1.5, ks=60.0)
    lines = ["MuJoCo against the analytic Lagrangian (exact 3-D spring geometry), 200 random states",
             f"  {crosschecks.describe_box()}",
             f"  max relative qacc error, Table I params:          {crosschecks.max_relative_qacc_error():.2e}",
             f"  max relative qacc error, heavy carts, ks = 60:    {crosschecks.max_relative_qacc_error(heavy):.2e}",
             "Paper spring geometry l_d = sqrt(d^2 + w^2) against the exact one (ERRATA 6), max relative qacc:"]
    for box in (crosschecks.NEAR_UPRIGHT, crosschecks.FAR_FROM_UPRIGHT):
        lines.append(f"  {crosschecks.describe_box(box)}:  {crosschecks.paper_geometry_deviation(box):.2%}")
    A, B = lagrangian.linearize()
    A_fd, B_fd = crosschecks.mujoco_linearization()
    Ap, _ = lagrangian.linearize(geometry="paper")
    cmp = crosschecks.linearization_vs_paper()
    lines += ["Linearisation about the upright (analytic Jacobian)",
              f"  against MuJoCo finite differences: max |dA| = {np.abs(A - A_fd).max():.1e}, "
              f"max |dB| = {np.abs(B - B_fd).max():.1e}",
              f"  paper geometry against exact:      max |dA| = {np.abs(A - Ap).max():.1e}",
              f"  against the paper's printed A, B:  stiffness columns {cmp.stiffness:.4f}, B {cmp.B:.1e}: "
              f"{'agree' if cmp.agrees else 'DISAGREE'} within {crosschecks.PRINTED_STIFFNESS_RTOL:.2%} plus the "
              f"printed rounding (ERRATA 7); damping columns {cmp.damping:.4f} off"]
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        poles = np.linalg.eigvals(A)
        lines += ["  rows qddot = [x1'' th1'' x2'' th2''] of A, columns [x1 th1 x2 th2 x1' th1' x2' th2']:",
                  "  " + str(A[4:]).replace("\n", "\n  "),
                  f"  B lower block: {B[4:, 0][:2]} (per cart)",
                  "  open-loop poles: " + np.array2string(poles[np.argsort(-poles.real)], precision=4)]
    L_f, L_p, _ = design.kalman_gains(design.Plant.from_params())  # Q_n = I8, R_n = I4, T_s = 0.05 s
    lines.append("Kalman gain L (ERRATA 12), columns: filter form (used) | predictor form | printed (25), first "
                 "column:")
    lines += [f"  {name:>10s}: {L_f[i, 0]:8.4f} | {L_p[i, 0]:8.4f} | {paper.L_KALMAN[i, 0]:8.4f}"
              for i, name in enumerate(STATES)]
    lines.append(f"  L[5,1] (theta1' from theta1): filter {L_f[5, 1]:.4f}, predictor {L_p[5, 1]:.4f}, "
                 f"printed {paper.L_KALMAN[5, 1]:.4f}")
    return "\n".join(lines) + "\n"


def _check_model(args: argparse.Namespace) -> int:
    print(model_report(), end="")
    return 0


def _export_model(args: argparse.Namespace) -> int:
    print(f"wrote {export(args.out)}")
    return 0
