import numpy as np
import pytest


def daqp_hard_qp(controller, x_tilde, u_prev):
    """Exact active-set (DAQP) solution z* of the OfMPC's *hard* QP (ε = 0) for the same data; None if infeasible."""
    import daqp

    P, q, A, l, u = controller.qp_data(x_tilde, u_prev)
    nz, nc = 2 * controller.Nu, 2 * controller.N
    H = np.triu(P.toarray())
    H = H + np.triu(H, 1).T
    A = A.toarray()
    rows = np.r_[0:nz, nz:nz + nc]
    upper = np.r_[u[:nz], u[nz:nz + nc]]
    lower = np.r_[l[:nz], l[nz + nc:nz + 2 * nc]]
    c = np.ascontiguousarray  # DAQP misreads non-contiguous slices
    z, _, flag, info = daqp.solve(c(H[:nz, :nz]), c(q[:nz]), c(A[rows, :nz]), c(upper), c(lower),
                                  np.zeros(len(rows), dtype=np.int32))
    return (z, info["lam"]) if flag >= 1 else (None, None)


@pytest.fixture
def hard_qp():
    return daqp_hard_qp
