"""Intervals marginal over the window states, and the identifiability screen.

The 95 % intervals of the parameters are `mujoco.sysid.calculate_intervals` on the Jacobian's parameter columns
with the window-state columns projected out window by window (G_i − B_i (B_iᵀB_i)⁻¹B_iᵀG_i: JᵀJ of the result is
the Schur complement of the state block, the information on the parameters marginal over the unknown starts),
the residuals rescaled so that s² counts every unknown.

`screen` decides, from one Jacobian and without new rollouts, which requested parameters the data cannot tell:

1. *not identifiable*: a 95 % half-width above ``rel_noise`` (50 %) of its value (of its scale for a value near
   0), e.g. the viscous cart friction beside a dry friction: fixed at its start, and the screen repeated;
2. *only a combination identifiable*: a pair with |ρ| > ``rho_pair`` (0.95) whose members are both worse than
   ``rel_pair`` (±10 %): the member a user can measure on the bench (`FIX_PRIORITY`) is fixed, and the
   combination the data determine is reported (the least-variance direction of the pair in log coordinates,
   e.g. ks · m1^−1.02: a pendulum's own equation fixes only ks / m_j).

The delay is not screened: its whole-step search (`pdip_mj.identification.fit`) gives its 95 % set.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from pdip_mj.identification.parameters import FIX_PRIORITY, PARAMETERS
from pdip_mj.identification.toolbox import sysid

__all__ = ["Combination", "marginal", "screen"]


@dataclasses.dataclass(frozen=True)
class Combination:
    """What the data determine of a pair they cannot tell apart: ``partner · fixed^exponent``, to ±``rel``
    (95 %, relative); ``fixed`` was fixed at its start value; rho their correlation."""

    fixed: str
    partner: str
    exponent: float
    rel: float
    rho: float

    @property
    def text(self) -> str:
        """The combination as text, e.g. ``ks · m1^-1.02``."""
        return f"{self.partner} · {self.fixed}^{self.exponent:+.2f}"

    def as_dict(self) -> dict:
        """The combination as JSON data, its text included."""
        return {**dataclasses.asdict(self), "text": self.text}


def project_out_states(J: np.ndarray, columns: list[int], ng: int, n: int, rows: int) -> np.ndarray:
    """The parameter ``columns`` of J with the window-state columns projected out, window by window."""
    G = J[:, columns].copy()
    for i in range(n):
        R = slice(i * rows, (i + 1) * rows)
        B = J[R, ng + 8 * i:ng + 8 * (i + 1)]
        coef, *_ = np.linalg.lstsq(B, G[R], rcond=None)
        G[R] -= B @ coef
    return G


def marginal(J: np.ndarray, r: np.ndarray, ng: int, n: int, rows: int,
             columns: list[int] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(covariance, 95 % half-widths) of the parameter ``columns`` (default all ng) in the Jacobian's units,
    marginal over the window states (module docstring)."""
    columns = list(range(ng)) if columns is None else list(columns)
    if not columns:
        return np.zeros((0, 0)), np.zeros(0)
    G = project_out_states(J, columns, ng, n, rows)
    dof = r.size - len(columns) - 8 * n
    adjusted = r * np.sqrt((r.size - len(columns)) / max(dof, 1))
    covariance, half = sysid().calculate_intervals([adjusted], G)
    return np.asarray(covariance), np.asarray(half)


def _correlation(covariance: np.ndarray) -> np.ndarray:
    d = np.sqrt(np.clip(np.diag(covariance), 1e-300, None))
    return covariance / np.outer(d, d)


def relative(names: list[str], values: np.ndarray, half: np.ndarray) -> np.ndarray:
    """Half-widths relative to the values (to the parameter's scale for a value below a fifth of it)."""
    out = np.empty(len(names))
    for i, name in enumerate(names):
        spec = PARAMETERS[name]
        v = abs(values[i])
        ref = v if spec.relative or v > 0.2 * spec.scale else max(v, spec.scale)
        out[i] = half[i] / ref if np.isfinite(half[i]) and ref > 0 else np.inf
    return out


def screen(J: np.ndarray, r: np.ndarray, names: list[str], values: np.ndarray, scale: np.ndarray, n: int,
           rows: int, rel_noise: float = 0.5, rel_pair: float = 0.10,
           rho_pair: float = 0.95) -> tuple[dict[str, str], list[Combination]]:
    """({name: why it is not identifiable}, [the combinations reported]) of the parameters ``names`` (J's first
    columns, scaled by ``scale``) at ``values`` (module docstring)."""
    ng = len(names)
    keep = list(range(ng))
    flagged: dict[str, str] = {}
    combos: list[Combination] = []

    def analyse() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        cov, half = marginal(J, r, ng, n, rows, keep)
        sc = scale[keep]
        cov_phys = cov * np.outer(sc, sc)
        hw = half * sc
        return cov_phys, hw, relative([names[i] for i in keep], values[keep], hw), _correlation(cov_phys)

    def pair(a: int, b: int, cov: np.ndarray, rel: np.ndarray, rho: float) -> int:
        """Fix the one of keep[a], keep[b] earlier in FIX_PRIORITY; record the combination; its index in keep."""
        fix, other = (a, b) if FIX_PRIORITY.index(names[keep[a]]) < FIX_PRIORITY.index(names[keep[b]]) else (b, a)
        idx = [keep[fix], keep[other]]
        v = np.abs(values[idx])
        S = cov[np.ix_([fix, other], [fix, other])] / np.outer(v, v)  # covariance of the log values
        w, V = np.linalg.eigh(S)
        c = V[:, 0] / V[1, 0]
        combos.append(Combination(names[idx[0]], names[idx[1]], float(c[0]),
                                  float(1.96 * np.sqrt(max(w[0], 0.0)) / abs(V[1, 0])), float(rho)))
        flagged[names[idx[0]]] = (f"correlated with {names[idx[1]]} (ρ {rho:+.3f}; each alone ±{100 * rel[fix]:.0f} % "
                                  f"/ ±{100 * rel[other]:.0f} %): the data determine only {combos[-1].text}; "
                                  "fixed at its start value")
        return fix

    while keep:
        cov, hw, rel, rho = analyse()
        worst = [i for i in range(len(keep)) if rel[i] > rel_noise]
        if not worst:
            break
        i = max(worst, key=lambda i: rel[i])
        partners = [j for j in range(len(keep)) if j != i and abs(rho[i, j]) > rho_pair and rel[j] > rel_pair]
        if partners and rel[i] <= 10 * rel_noise:  # a combination, unless hopeless on its own
            j = max(partners, key=lambda j: abs(rho[i, j]))
            keep.pop(pair(i, j, cov, rel, rho[i, j]))
            continue
        spec = PARAMETERS[names[keep[i]]]
        of = "its value" if spec.relative or abs(values[keep[i]]) > 0.2 * spec.scale else f"its scale {spec.scale:g}"
        flagged[names[keep[i]]] = (f"95 % half-width {hw[i]:.3g} {spec.unit} ({100 * rel[i]:.0f} % of {of}): "
                                   "fixed at its start value")
        keep.pop(i)
    while len(keep) > 1:
        cov, hw, rel, rho = analyse()
        pairs = [(abs(rho[i, j]), i, j) for i in range(len(keep)) for j in range(i + 1, len(keep))
                 if abs(rho[i, j]) > rho_pair and rel[i] > rel_pair and rel[j] > rel_pair]
        if not pairs:
            break
        _, i, j = max(pairs)
        keep.pop(pair(i, j, cov, rel, rho[i, j]))
    return flagged, combos
