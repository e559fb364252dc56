import numpy as np
import pytest


def daqp_hard_qp(controller, x_tilde, u_prev):
    """A reference: DAQP's cold solution (z*, λ) of the OfMPC's *hard* QP (no slack, ε = 0) for the same data,
    or (None, None) if that QP is infeasible.  λ holds the input rows' multipliers, then the cart rows'."""
    import daqp

    qp = controller.qp_data(x_tilde, u_prev)
    nz = qp["A"].shape[1] - 1
    rows = qp["rows"]
    inputs, upper, lower = (np.arange(qp["A"].shape[0])[rows[k]] for k in ("input", "cart_upper", "cart_lower"))
    A = qp["A"][np.r_[inputs, upper], :nz]
    bu = np.r_[qp["u"][inputs], qp["u"][upper]]
    bl = np.r_[qp["l"][inputs], qp["l"][lower]]
    c = np.ascontiguousarray  # DAQP misreads non-contiguous slices
    z, _, flag, info = daqp.solve(c(qp["H"][:nz, :nz]), c(qp["q"][:nz]), c(A), c(bu), c(bl),
                                  np.zeros(len(bu), dtype=np.int32))
    return (z, info["lam"]) if flag >= 1 else (None, None)


@pytest.fixture
def hard_qp():
    return daqp_hard_qp
