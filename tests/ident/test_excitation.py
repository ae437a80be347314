"""Excitation signals and their CSV writer (rdht.ident.excitation): bounded sizes and values,
units written beside the table."""

import csv
import io
import json
import os

import numpy as np
import pytest

from rdht._validate import InputError
from rdht.cli import main
from rdht.ident import excitation


def _one_line(capsys, needle):
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err, err


def test_write_columns_refuses_non_finite_and_writes_units(tmp_path):
    with pytest.raises(InputError, match="column 'T_d' has a non-finite value"):
        excitation.write_columns(tmp_path / "x.csv", {"t": [0.0, 1.0], "T_d": [1.0, np.inf]})
    assert not os.listdir(tmp_path)
    excitation.write_columns(
        tmp_path / "x.csv", {"t": [0.0, 1e-3], "T_d": [1.0, 2.0], "freq_hz": [1, 2], "odd": [0, 0]}
    )
    meta = json.loads((tmp_path / "x.csv.units.json").read_text())
    assert meta["units"] == {"t": "s", "T_d": "Nm", "freq_hz": "Hz", "odd": None}
    # the CSV itself stays a plain table any reader loads
    data = np.genfromtxt(tmp_path / "x.csv", delimiter=",", names=True)
    assert list(data.dtype.names) == ["t", "T_d", "freq_hz", "odd"]


def test_write_columns_writes_csv_writers_rows_of_shortest_reprs(tmp_path):
    """Every number as repr(float) (the shortest text that reads back to the same float), in
    the rows the csv module writes (a header that needs quoting is quoted, CRLF line ends)."""
    rng = np.random.default_rng(1)
    cols = {
        "t": np.arange(50) * 1e-3,
        "a, b": rng.normal(size=50) * 10.0 ** rng.integers(-300, 300, 50),
        "z": np.r_[-0.0, 0.0, 5e-324, -1.7976931348623157e308, 1 / 3, rng.normal(size=45)],
    }
    excitation.write_columns(tmp_path / "x.csv", cols)
    want = io.StringIO(newline="")
    w = csv.writer(want)
    w.writerow(list(cols))
    for row in np.column_stack(list(cols.values())):
        w.writerow([repr(float(x)) for x in row])
    raw = (tmp_path / "x.csv").read_bytes()
    assert raw == want.getvalue().encode()
    back = np.array([[float(c) for c in line.split(",")] for line in raw.decode().split("\r\n")[1:-1]])
    assert back.tobytes() == np.column_stack(list(cols.values())).tobytes()  # every number read back exactly


def test_chirp_refuses_infinite_values(tmp_path, capsys):
    out = tmp_path / "c.csv"
    assert main(["chirp", "--amplitude", "1e308", "--bias", "1e308", "--out", str(out)]) == 2
    _one_line(capsys, "--bias + --amplitude must stay at most 1e150 Nm")
    assert not os.listdir(tmp_path)
    with pytest.raises(InputError, match=r"\|bias\| \+ \|amplitude\| must be at most 1e150"):
        excitation.chirp(0, 10, 1, 1e308, bias=1e308)


def test_sizes_are_bounded_up_front(tmp_path, capsys):
    assert main(["chirp", "--duration", "1e7", "--out", str(tmp_path / "c.csv")]) == 2
    _one_line(capsys, "--duration 1e+07 s at 1000 Hz gives 1e+10 samples, more than the limit")
    with pytest.raises(InputError, match="gives 1e.10 samples; the limit is 10,000,000"):
        excitation.chirp(0, 10, 1e7, 1.0)
    with pytest.raises(InputError, match="samples; the limit"):
        excitation.sine(1.0, 1.0, 1e300)
