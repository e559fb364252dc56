"""The ``pdip-mj`` command line (also ``python -m pdip_mj``)."""

from __future__ import annotations

import argparse
import sys

import numpy as np


def _check_model(args) -> int:
    from pdip_mj import checks, lagrangian
    from pdip_mj.params import Params

    heavy = Params().replace(M1=2.0, M2=1.5, ks=60.0)
    print("MuJoCo against the analytic Lagrangian (exact 3-D spring geometry), 200 random states")
    print(f"  |x| <= 0.8 m, |theta| <= 0.5 rad, |qdot| <= 2, |u| <= 5 N")
    print(f"  max relative qacc error, Table I params:          {checks.max_relative_qacc_error():.2e}")
    print(f"  max relative qacc error, heavy carts, ks = 60:    {checks.max_relative_qacc_error(heavy):.2e}")
    print("Paper spring geometry l_d = sqrt(d^2 + w^2) against the exact one (ERRATA 6), max relative qacc:")
    print(f"  |x| <= 0.05 m, |theta| <= 0.05 rad:  {checks.paper_geometry_deviation(checks.NEAR_UPRIGHT):.2%}")
    print(f"  |x| <= 0.3 m,  |theta| <= 0.2 rad:   {checks.paper_geometry_deviation(checks.FAR_FROM_UPRIGHT):.2%}")
    A, B = lagrangian.linearize()
    A_fd, B_fd = checks.mujoco_linearization()
    Ap, _ = lagrangian.linearize(geometry="paper")
    print("Linearisation about the upright (analytic Jacobian)")
    print(f"  against MuJoCo finite differences: max |dA| = {np.abs(A - A_fd).max():.1e}, "
          f"max |dB| = {np.abs(B - B_fd).max():.1e}")
    print(f"  paper geometry against exact:      max |dA| = {np.abs(A - Ap).max():.1e}")
    cmp = checks.linearization_vs_paper()
    print(f"  against the paper's printed A, B:  stiffness columns {cmp.stiffness:.4f} (ERRATA 7 bound 0.02), "
          f"damping columns {cmp.damping:.4f}, B {cmp.B:.1e} (bound 1e-4)")
    with np.printoptions(precision=4, suppress=True, linewidth=120):
        print("  rows qddot = [x1'' th1'' x2'' th2''] of A, columns [x1 th1 x2 th2 x1' th1' x2' th2']:")
        print("  " + str(A[4:]).replace("\n", "\n  "))
        print(f"  B lower block: {B[4:, 0][:2]} (per cart)")
        poles = np.linalg.eigvals(A)
        print("  open-loop poles:", np.array2string(poles[np.argsort(-poles.real)], precision=4))
    return 0


def _export_model(args) -> int:
    from pdip_mj.model import export

    print(f"wrote {export(args.out)}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="pdip-mj", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    check = sub.add_parser("check-model", help="cross-check MuJoCo against the analytic model and the paper")
    check.set_defaults(run=_check_model)
    export = sub.add_parser("export-model", help="write the MJCF of the default Params (models/pdip.xml)")
    export.add_argument("--out", default=None, help="path to write (default: the packaged models/pdip.xml)")
    export.set_defaults(run=_export_model)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    return args.run(args)


if __name__ == "__main__":
    sys.exit(main())
