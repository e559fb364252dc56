"""The files of an identification (`write`) and its figure (`plot_heldout`).

``params.json``: the fitted plant, `pdip_mj.Params` as JSON (`pdip_mj.Params.from_file`; ``--params``,
``--design-params``), data only.  ``identification.json``: the whole `Identification` (`Identification.from_json`);
it marks the folder as an identification's (`pdip_mj.output_folders.KINDS`).  ``heldout.png``: the held-out
windows, measured against the fitted model's prediction and the start model's (Table I unless given).
"""

from __future__ import annotations

import os
import pathlib
import tempfile
from typing import TYPE_CHECKING

import numpy as np

from pdip_mj import interrupts, output_folders
from pdip_mj.errors import InputError
from pdip_mj.identification.result import Identification

if TYPE_CHECKING:
    from matplotlib.figure import Figure

__all__ = ["FILES", "check_folder", "plot_heldout", "write"]

#: What `write` puts in the folder, the marker last.
FILES = ("params.json", "heldout.png", output_folders.IDENTIFICATION)
_LABELS = ("$x_1$ (mm)", r"$\theta_1$ (mrad)", "$x_2$ (mm)", r"$\theta_2$ (mrad)")


def check_folder(path: str | os.PathLike[str]) -> pathlib.Path:
    """``path`` as a folder an identification may write: new, empty, or holding an identification (replaced)."""
    return output_folders.check_kind(path, output_folders.IDENTIFICATION)


def plot_heldout(result: Identification, path: str | os.PathLike[str] | None = None) -> Figure:
    """The held-out windows one after the other: the measured positions (dots), the fitted model's prediction
    (line) and the start model's (dashed), each window from its own fitted start; saved as PNG at ``path``."""
    held = result.heldout
    if held is None:
        raise InputError("this identification held nothing out (holdout=0): there is nothing to plot")
    from matplotlib.figure import Figure  # here, not at the top: `import pdip_mj` stays without matplotlib (0.3 s)

    fig = Figure(figsize=(9, 8), layout="constrained")
    axes = fig.subplots(4, 1, sharex=True)
    W = held.measured.shape[1]
    for (_, t0), measured, fitted, start in zip(held.window_starts, held.measured, held.predicted,
                                                  held.start_predicted):
        t = t0 + held.Ts * np.arange(W)
        for i, ax in enumerate(axes):
            ax.plot(t, 1e3 * measured[:, i], ".", color="k", ms=3)
            ax.plot(t, 1e3 * fitted[:, i], "-", color="C0", lw=1.2)
            ax.plot(t, 1e3 * start[:, i], "--", color="C3", lw=0.9)
    for ax, label in zip(axes, _LABELS):
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    axes[0].legend(["measured", f"fitted ({held.rms_over_sigma:.2f} σ RMS)",
                    f"start model ({held.start_rms_over_sigma:.2f} σ)"], fontsize=8, loc="upper right")
    axes[-1].set_xlabel("t in the log (s); each window predicted from its own fitted start")
    fig.suptitle(f"held-out windows of {', '.join(log['name'] for log in result.logs)}")
    if path is not None:
        fig.savefig(pathlib.Path(path), dpi=110)
    return fig


def write(result: Identification, path: str | os.PathLike[str]) -> list[pathlib.Path]:
    """Write `FILES` into the folder ``path`` (`check_folder`) whole: into a hidden sibling first, then moved in
    with signals held back, so an error or Ctrl-C leaves the folder as it was.  Without held-out windows there
    is no heldout.png.  The paths written."""
    out = output_folders.writable_dir(check_folder(path))
    names = [name for name in FILES if name != "heldout.png" or result.heldout is not None]
    with tempfile.TemporaryDirectory(prefix=f".{out.name}.partial-", dir=out.parent) as temp:
        staging = pathlib.Path(temp)
        (staging / "params.json").write_text(result.params.to_json(indent=2) + "\n")
        if result.heldout is not None:
            plot_heldout(result, staging / "heldout.png")
        (staging / output_folders.IDENTIFICATION).write_text(result.to_json(indent=1) + "\n")
        with interrupts.deferred():
            for name in names:
                os.replace(staging / name, out / name)
            if result.heldout is None:
                (out / "heldout.png").unlink(missing_ok=True)
    return [out / name for name in names]

