"""Reading logs: the package's trajectory.csv as is, a rig's CSV at any rate (forces held, positions
interpolated), and every bad log refused with its row and column."""

import numpy as np
import pytest

from pdip_mj import InputError
from pdip_mj.identification import LOG_COLUMNS, log_from_arrays, read_log

HEADER = ",".join(LOG_COLUMNS)


def rig_csv(path, t, u, y, header=HEADER):
    rows = [header] + [",".join(f"{v:.10g}" for v in (tk, *uk, *yk)) for tk, uk, yk in zip(t, u, y)]
    path.write_text("\n".join(rows) + "\n")
    return path


def test_a_trajectory_csv_is_read_by_its_measured_positions_and_commanded_forces(log_path):
    import csv

    rows = list(csv.DictReader(log_path.open()))
    log = read_log(log_path)
    assert log.source == "trajectory.csv" and log.steps == 20 and len(log) == len(rows) == 321
    assert log.resampled_from is None
    np.testing.assert_array_equal(log.y[7], [float(rows[7][f"{n}_measured"]) for n in ("x1", "theta1", "x2",
                                                                                        "theta2")])
    np.testing.assert_array_equal(log.u[7], [float(rows[7]["u1"]), float(rows[7]["u2"])])
    assert float(rows[7]["x1"]) != log.y[7, 0]  # the true state is not what it reads


def test_a_rig_csv_at_20_hz_is_used_as_it_is_with_its_columns_in_any_order(tmp_path):
    rng = np.random.default_rng(0)
    t, u, y = np.arange(40) * 0.05, rng.normal(size=(40, 2)), rng.normal(size=(40, 4))
    order = ["theta2", "u2", "t", "x1", "u1", "theta1", "x2", "extra"]
    table = {"t": t, "u1": u[:, 0], "u2": u[:, 1], "x1": y[:, 0], "theta1": y[:, 1], "x2": y[:, 2],
             "theta2": y[:, 3], "extra": np.zeros(40)}
    lines = [",".join(order)] + [",".join(f"{table[c][k]:.17g}" for c in order) for k in range(40)]
    (tmp_path / "rig.csv").write_text("\n".join(lines))
    log = read_log(tmp_path / "rig.csv")
    assert log.source == "rig csv" and log.steps == 20 and log.resampled_from is None
    np.testing.assert_array_equal(log.u, u)
    np.testing.assert_array_equal(log.y, y)


def test_another_rate_is_resampled_the_forces_held_and_the_positions_interpolated(tmp_path):
    # 30 Hz (33.3 ms): onto the grid of 13 physics steps (32.5 ms); a force holds from its sample to the next
    t = np.arange(31) / 30.0
    u = np.column_stack([np.arange(31.0), -np.arange(31.0)])
    y = np.column_stack([t, 2 * t, 3 * t, 4 * t])
    log = read_log(rig_csv(tmp_path / "rig.csv", t, u, y))
    assert log.steps == 13 and log.resampled_from == pytest.approx(1 / 30)
    held = np.floor(log.t * 30.0 + 1e-9)  # the sample in force at each grid time
    np.testing.assert_array_equal(log.u[:, 0], held)
    np.testing.assert_allclose(log.y[:, 1], 2 * log.t, atol=1e-9)  # linear positions: exact on a line


@pytest.mark.parametrize("row, column, cell, message", [
    (6, "theta1", "nan", "row 6, column 'theta1': nan (NaN or infinite)"),
    (4, "u2", "", "row 4, column 'u2': empty"),
    (9, "x2", "abc", "row 9, column 'x2': not a number ('abc')"),
    (5, "t", "0.1", "row 5, column 't': time 0.1 s does not increase (the row before has 0.1 s)"),
])
def test_a_bad_cell_is_refused_naming_its_row_and_column(tmp_path, row, column, cell, message):
    t, u, y = np.arange(20) * 0.05, np.zeros((20, 2)), np.zeros((20, 4))
    path = rig_csv(tmp_path / "rig.csv", t, u, y)
    lines = path.read_text().splitlines()
    cells = lines[row - 1].split(",")
    cells[LOG_COLUMNS.index(column)] = cell
    lines[row - 1] = ",".join(cells)
    path.write_text("\n".join(lines))
    with pytest.raises(InputError) as error:
        read_log(path)
    assert message in str(error.value) and "\n" not in str(error.value)


def test_a_gap_and_a_missing_column_are_refused(tmp_path):
    t = np.concatenate([np.arange(10) * 0.05, 0.7 + np.arange(10) * 0.05])
    path = rig_csv(tmp_path / "gap.csv", t, np.zeros((20, 2)), np.zeros((20, 4)))
    with pytest.raises(InputError, match=r"row 12, column 't': a gap of 0\.25 s after 0\.45 s"):
        read_log(path)
    path = rig_csv(tmp_path / "missing.csv", np.arange(5) * 0.05, np.zeros((5, 2)), np.zeros((5, 3)),
                   header="t,u1,u2,x1,theta1,x2")
    with pytest.raises(InputError, match="missing column.s. theta2"):
        read_log(path)
    with pytest.raises(InputError, match=r"row 2, column 'u1': nan"):
        log_from_arrays(np.arange(5) * 0.05, [[0, 0], [0, 0], [np.nan, 0], [0, 0], [0, 0]], np.zeros((5, 4)))
