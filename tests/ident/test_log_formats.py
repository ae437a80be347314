import json

import numpy as np
import pytest
from scipy.io import savemat

from rdht.cli import main
from rdht.ident.io import LogError, read_frf, read_log
from rdht.model.plant import PlantModel


def _write(path, text):
    path.write_text(text)
    return path


def test_formats_agree(chirp_log, tmp_path):
    _d, ex, y, path = chirp_log
    savemat(tmp_path / "log.mat", {"t": ex.t_s, "T_d": ex.value, "T_p": y})
    np.savez(tmp_path / "log.npz", T_d=ex.value, T_p=y)
    a = read_log(path, ["T_d", "T_p"])
    b = read_log(tmp_path / "log.mat", ["T_d", "T_p"])
    c = read_log(tmp_path / "log.npz", ["T_d", "T_p"], fs_hz=1000.0)
    for log in (b, c):
        np.testing.assert_allclose(log["T_p"], a["T_p"])
        assert log.fs_hz == pytest.approx(1000.0)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("t,T_d,T_p\n0,1,x\n", "row 2, column 'T_p': 'x' is not a number"),
        ("t,T_d,T_p\n0,1,nan\n0.001,1,1\n", "non-finite value"),
        ("t,T_d,T_p\n0,1,1\n0,1,1\n", "does not increase at data row 2"),
        ("t,T_d,T_p\n0,1,1\n0.001,1,1\n0.003,1,1\n", "not uniformly sampled"),
        ("t,T_d\n0,1\n0.001,1\n", "no column 'T_p'"),
        ("", "empty"),
        ("0,1,2\n", "header"),
        ("t,T_d,T_p\n0,1\n", "row 2 has 2 cells"),
    ],
)
def test_log_errors(tmp_path, text, needle):
    with pytest.raises(LogError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        read_log(_write(tmp_path / "bad.csv", text), ["T_d", "T_p"])


def test_missing_file_and_unknown_format(tmp_path):
    with pytest.raises(LogError, match="no such file"):
        read_log(tmp_path / "nope.csv", ["T_d"])
    with pytest.raises(LogError, match="unknown log format"):
        read_log(_write(tmp_path / "x.xlsx", "a"), ["T_d"])


def test_identify_json_and_plot(chirp_log, tmp_path, capsys):
    _, _, _, path = chirp_log
    png = tmp_path / "fit.png"
    assert main(["identify", str(path), "--input", "T_d", "--output", "T_p", "--json", "--plot", str(png)]) == 0
    out = json.loads(capsys.readouterr().out)
    for k in ("freq_hz", "zeta", "delay_ms", "freq_hz_std", "zeta_std", "delay_ms_std", "residual_std"):
        assert k in out
    assert out["freq_hz"] == pytest.approx(32.02, rel=0.005)
    assert out["delay_ms"] == pytest.approx(3.25, abs=0.1)  # Table I's 150 cm plant, sampled convention
    assert out["continuous_model"]["delay_ms"] == pytest.approx(3.75, abs=0.1)  # + half a sample: Table I's
    assert png.stat().st_size > 10000


def test_identify_frf_file(tmp_path, capsys):
    p = PlantModel.from_table1(100)
    f = np.linspace(1, 80, 200)
    h = p.frequency_response(f)
    path = tmp_path / "frf.csv"
    from rdht.ident.excitation import write_columns

    write_columns(path, {"freq_hz": f, "re": h.real, "im": h.imag})
    assert read_frf(path).response.size == 200
    assert main(["identify", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["freq_hz"] == pytest.approx(40.86, rel=1e-6)


@pytest.mark.parametrize(
    "make, args, needle",
    [
        (
            lambda d: _write(d / "c.csv", "t,T_d,T_p\n" + "".join(f"{k / 1000},1,1\n" for k in range(5000))),
            [],
            "constant",
        ),
        (
            lambda d: _write(d / "s.csv", "t,T_d,T_p\n" + "".join(f"{k / 1000},{k % 7},1\n" for k in range(500))),
            [],
            "too short",
        ),
        (lambda d: d / "missing.csv", [], "no such file"),
    ],
)
def test_identify_errors_one_line_nothing_written(tmp_path, capsys, make, args, needle):
    path = make(tmp_path)
    png = tmp_path / "out.png"
    assert main(["identify", str(path), "--plot", str(png), *args]) == 2
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1
    assert not png.exists()


def test_identify_bad_band_and_plot_dir(chirp_log, tmp_path, capsys):
    _, _, _, path = chirp_log
    assert main(["identify", str(path), "--band", "80", "1"]) == 2
    assert "--band" in capsys.readouterr().err
    assert main(["identify", str(path), "--plot", str(tmp_path / "no" / "x.png")]) == 2
    assert "does not exist" in capsys.readouterr().err


def test_chirp_command(tmp_path, capsys):
    out = tmp_path / "chirp.csv"
    assert (
        main(
            [
                "chirp",
                "--f0",
                "0",
                "--f1",
                "100",
                "--duration",
                "2",
                "--amplitude",
                "0.5",
                "--bias",
                "0",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    data = np.genfromtxt(out, delimiter=",", names=True)
    assert data["T_d"].size == 2000
    assert main(["chirp", "--f1", "700", "--out", str(tmp_path / "c2.csv")]) == 2
    assert "Nyquist" in capsys.readouterr().err
    assert not (tmp_path / "c2.csv").exists()


def test_identify_save_plant_json_round_trip(chirp_log, tmp_path, capsys):
    from rdht.ident.identify import file_sha256
    from rdht.model.plantfile import load_plant

    _, _, _, path = chirp_log
    plant_json = tmp_path / "plant.json"
    assert main(["identify", str(path), "--save", str(plant_json), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    pf = load_plant(plant_json)
    assert pf.convention == "sampled" and pf.sample_period_s == pytest.approx(1e-3, rel=1e-12)
    assert pf.plant.freq_hz == pytest.approx(out["freq_hz"], rel=1e-12)
    assert pf.plant.delay_s * 1e3 == pytest.approx(out["delay_ms_sampled"], rel=1e-12)
    assert pf.std["freq_hz"] == pytest.approx(out["freq_hz_std"], rel=1e-12)
    assert pf.fit["fit_quality"] == "good" and pf.fit["reasons"] == [] and pf.fit["band_hz"] == [1.0, 80.0]
    assert pf.source == {
        "path": str(path),
        "input": "T_d",
        "output": "T_p",
        "sha256": file_sha256(str(path)),
        "time_column": "t",
        "fs_hz": None,
        "fill_gaps": False,
    }
    # the conventions differ by half a sample, and every delay key says which it is
    assert out["convention"] == "sampled"
    assert out["delay_ms_continuous"] == pytest.approx(out["delay_ms_sampled"] + 0.5, abs=1e-9)
    assert out["continuous_model"]["convention"] == "continuous"
    assert out["continuous_model"]["delay_ms_continuous"] == pytest.approx(out["delay_ms_continuous"], abs=0.02)
    # rdht tune reads it back without a number retyped
    assert (
        main(["tune", "--plant", str(plant_json), "--target-freq-hz", "25", "--target-zeta", "0.7071", "--json"]) == 0
    )
    assert json.loads(capsys.readouterr().out)


def test_save_refuses_a_bad_name_and_writes_nothing_on_an_error(chirp_log, tmp_path, capsys):
    _, _, _, path = chirp_log
    assert main(["identify", str(path), "--save", str(tmp_path / "plant.txt")]) == 2
    assert "--save" in capsys.readouterr().err
    assert (
        main(["identify", str(path), "--save", str(tmp_path / "p.json"), "--band", "1", "80", "--segment-s", "0.05"])
        == 2
    )  # 20 Hz resolution: too few points in the band
    assert not (tmp_path / "p.json").exists()


def test_every_csv_the_tool_writes_carries_units(tmp_path):
    assert main(["chirp", "--duration", "1", "--column", "T_sp", "--out", str(tmp_path / "c.csv")]) == 0
    assert json.loads((tmp_path / "c.csv.units.json").read_text())["units"] == {"t": "s", "T_sp": "Nm"}
    assert main(["bench", "chirp", "--duration", "1", "--no-noise", "--out", str(tmp_path / "b.csv")]) == 0
    units = json.loads((tmp_path / "b.csv.units.json").read_text())["units"]
    assert units == {"t": "s", "T_d": "Nm", "T_p": "Nm", "T_o": "Nm", "p_A": "bar", "p_B": "bar", "theta_m": "rad"}
    # the log reads back with the same column names (users pass them to --input/--output)
    assert set(read_log(tmp_path / "b.csv", ["T_d", "T_p", "p_A"]).columns) == {"T_d", "T_p", "p_A"}
