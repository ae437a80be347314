"""twin.json: the twin's parameters in a file, read back exactly, refused when wrong, and used
by the commands that run the twin."""

import json
import math
from dataclasses import fields

import numpy as np
import pytest

from rdht._validate import InputError
from rdht.cli import main
from rdht.twin import Bench, paper_bench, twinfile
from rdht.twin.params import RANGES


def _write(path, d):
    path.write_text(json.dumps(d))
    return str(path)


def test_round_trip_is_exact(tmp_path):
    p = paper_bench(1.23)
    f = tmp_path / "twin.json"
    twinfile.save(f, p, calibration={"note": "x"})
    assert twinfile.load(f) == p
    assert twinfile.calibration_of(f) == {"note": "x"}


def test_every_field_has_a_range_holding_the_paper_bench():
    base = paper_bench()
    for g in twinfile.GROUPS:
        for f in fields(getattr(base, g)):
            lo, hi, source = RANGES[f"{g}.{f.name}"]
            assert lo <= getattr(getattr(base, g), f.name) <= hi and source
    for name in twinfile.TOP_FIELDS:
        assert RANGES[name][0] <= getattr(base, name) <= RANGES[name][1]


def test_a_partial_file_keeps_the_paper_bench_elsewhere(tmp_path):
    f = _write(tmp_path / "t.json", {"format": "rdht-twin", "version": 1, "transmission": {"hose_length_m": 2.0}})
    assert twinfile.load(f) == paper_bench(2.0)


@pytest.mark.parametrize(
    "content, match",
    [
        ({"format": "rdht-twin", "version": 1, "motr": {}}, "unknown key 'motr'"),
        ({"format": "rdht-twin", "version": 1, "motor": {"inertia": 1.0}}, r"unknown key motor.'inertia'"),
        ({"format": "rdht-twin", "version": 2}, "version 2 is not supported"),
        ({"format": "other", "version": 1}, "format must be 'rdht-twin'"),
        ({"format": "rdht-twin", "version": 1, "motor": {"coulomb_friction_nm": "0.1"}}, "must be a number"),
        ({"format": "rdht-twin", "version": 1, "motor": {"coulomb_friction_nm": True}}, "must be a number"),
        (
            {"format": "rdht-twin", "version": 1, "transmission": {"effective_bulk_modulus_pa": 5e9}},
            r"outside its physical range \[1e\+07, 2.3e\+09\]",
        ),
        ({"format": "rdht-twin", "version": 1, "motor": {"coulomb_friction_nm": -0.1}}, "outside its physical range"),
        ({"format": "rdht-twin", "version": 1, "sensors": {"encoder_bits": 20.5}}, "must be an integer"),
        ({"format": "rdht-twin", "version": 1, "substeps": 0}, "outside its physical range"),
        ({"format": "rdht-twin", "version": 1, "transmission": {"line_segments_min": 10.0}}, "must be an integer"),
        ({"format": "rdht-twin", "version": 1, "transmission": {"line_segments_min": "10"}}, "must be an integer"),
        ({"format": "rdht-twin", "version": 1, "transmission": {"line_segments_min": True}}, "must be an integer"),
        ({"format": "rdht-twin", "version": 1, "transmission": {"line_segments_min": 1}}, "outside its physical range"),
        (
            {"format": "rdht-twin", "version": 1, "transmission": {"line_segments_min": 65}},
            "outside its physical range",
        ),
        ([1, 2], "must hold a JSON object"),
    ],
)
def test_bad_files_are_refused_in_one_sentence(tmp_path, content, match):
    f = _write(tmp_path / "t.json", content)
    with pytest.raises(InputError, match=match) as e:
        twinfile.load(f)
    assert "\n" not in str(e.value)


def test_non_finite_literals_are_refused(tmp_path):
    f = tmp_path / "t.json"
    f.write_text('{"format": "rdht-twin", "version": 1, "motor": {"coulomb_friction_nm": NaN}}')
    with pytest.raises(InputError, match="not a finite number"):
        twinfile.load(f)
    assert not math.isfinite(float("nan"))


def test_bench_from_file_is_the_bench_of_its_parameters(tmp_path):
    p = paper_bench(1.0)
    f = tmp_path / "twin.json"
    twinfile.save(f, p)
    a = Bench.from_file(f, seed=3).chirp(0, 50, 0.3, 0.5)
    b = Bench(p, seed=3).chirp(0, 50, 0.3, 0.5)
    np.testing.assert_array_equal(a["T_p"], b["T_p"])


def test_bench_chirp_uses_the_twin_file_and_its_hose(tmp_path):
    twin = tmp_path / "twin.json"
    twinfile.save(twin, paper_bench(1.0))
    common = ["bench", "chirp", "--duration", "0.3", "--f1", "50", "--no-noise"]
    assert main([*common, "--twin", str(twin), "--out", str(tmp_path / "a.csv")]) == 0
    assert main([*common, "--hose-cm", "100", "--out", str(tmp_path / "b.csv")]) == 0
    assert main([*common, "--out", str(tmp_path / "c.csv")]) == 0
    a, b, c = (np.loadtxt(tmp_path / f"{k}.csv", delimiter=",", skiprows=1) for k in "abc")
    np.testing.assert_array_equal(a, b)  # the file's 100 cm hose, as --hose-cm 100 on the paper's bench
    assert not np.array_equal(a, c)  # the paper's 150 cm
    # --hose-cm replaces the file's hose
    assert main([*common, "--twin", str(twin), "--hose-cm", "150", "--out", str(tmp_path / "d.csv")]) == 0
    np.testing.assert_array_equal(np.loadtxt(tmp_path / "d.csv", delimiter=",", skiprows=1), c)


def test_a_bad_twin_file_is_one_line_exit_2(tmp_path, capsys):
    bad = _write(tmp_path / "t.json", {"format": "rdht-twin", "version": 1, "output": {"lever_m": 1e9}})
    out = tmp_path / "a.csv"
    assert main(["bench", "chirp", "--duration", "0.1", "--twin", bad, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rdht: error: --twin: twin file") and "output.lever_m" in err and err.count("\n") == 1
    assert not out.exists()
    assert main(["serve-twin", "--port", "9", "--twin", bad, "--duration", "0.01"]) == 2
    assert main(["reproduce", "--quick", "--twin", bad, "--out", str(tmp_path / "r")]) == 2
    assert not (tmp_path / "r").exists()


def test_run_refuses_a_twin_file_on_udp(tmp_path, capsys):
    twin = tmp_path / "twin.json"
    twinfile.save(twin, paper_bench())
    code = main(
        [
            "run",
            "--open-loop",
            "--io",
            "udp:127.0.0.1:0",
            "--setpoint",
            "step:0.1",
            "--duration",
            "0.01",
            "--twin",
            str(twin),
        ]
    )
    assert code == 2
    assert "applies to --io twin only" in capsys.readouterr().err


def test_run_on_the_twin_reads_the_twin_file(tmp_path):
    twin = tmp_path / "twin.json"
    twinfile.save(twin, paper_bench(1.0))
    stats = tmp_path / "s.json"
    argv = ["run", "--open-loop", "--io", "twin", "--setpoint", "step:0.1", "--duration", "0.05", "--rt-priority", "0"]
    assert main([*argv, "--twin", str(twin), "--stats-json", str(stats)]) == 0
    assert stats.exists()
