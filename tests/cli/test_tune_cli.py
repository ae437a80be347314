"""rdht tune and identify on the edges a user reaches: long delays, a poor plant file, an output
that is one of the inputs."""

import json

from rdht.cli import main
from rdht.model.plant import PlantModel
from rdht.model.plantfile import PlantFile

TUNE = ["tune", "--freq-hz", "32.02", "--zeta", "0.0831", "--target-freq-hz", "25", "--target-zeta", "0.7071"]


def test_a_long_delay_gives_valid_json_and_an_honest_settling(capsys):
    # 1 s of delay: the disturbance step is simulated past the delay, and JSON carries no NaN
    assert main([*TUNE, "--delay-ms", "1000", "--delay-convention", "sampled", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    for s in out["structures"]:
        assert s["input_disturbance_settling_ms"] is None or s["input_disturbance_settling_ms"] > 1000.0
        assert s["delay_min_ms"] < 1000.0 < s["delay_max_ms"]


def _plant_file(path, quality):
    PlantFile(
        plant=PlantModel(32.0, 0.08, 3e-3),
        convention="sampled",
        sample_period_s=1e-3,
        std={"freq_hz": 0.1, "zeta": 0.01, "delay_s": 1e-4, "gain": 0.0},
        fit={
            "band_hz": [1, 80],
            "residual_std": 0.9,
            "fit_quality": quality,
            "reasons": ["residual too large for the model"],
            "n_points": 100,
        },
        source={"path": "x.csv", "input": "T_d", "output": "T_p", "sha256": "0"},
    ).save(path)


def test_a_poor_plant_file_warns_and_a_good_one_does_not(tmp_path, capsys):
    args = ["tune", "--target-freq-hz", "25", "--target-zeta", "0.7071", "--plant"]
    _plant_file(tmp_path / "poor.json", "poor")
    assert main([*args, str(tmp_path / "poor.json")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "poor" in err and "residual too large" in err
    _plant_file(tmp_path / "good.json", "good")
    assert main([*args, str(tmp_path / "good.json")]) == 0
    assert "warning" not in capsys.readouterr().err


def test_saving_over_the_plant_file_is_refused(tmp_path, capsys):
    plant = tmp_path / "p.json"
    _plant_file(plant, "good")
    before = plant.read_bytes()
    assert (
        main(["tune", "--target-freq-hz", "25", "--target-zeta", "0.7071", "--plant", str(plant), "--save", str(plant)])
        == 2
    )
    err = capsys.readouterr().err
    assert "is the --plant file" in err and err.count("\n") == 1
    assert plant.read_bytes() == before


def test_identify_refuses_to_save_over_its_log_or_its_units_sidecar(tmp_path, capsys):
    from rdht.ident.excitation import chirp

    log = tmp_path / "log.csv"
    chirp(0, 100, 2, 0.5).to_csv(str(log))
    sidecar = tmp_path / "log.csv.units.json"
    before = sidecar.read_bytes()
    assert main(["identify", str(log), "--input", "T_d", "--output", "T_d", "--save", str(log)]) == 2
    capsys.readouterr()
    assert main(["identify", str(log), "--input", "t", "--output", "T_d", "--save", str(sidecar)]) == 2
    err = capsys.readouterr().err
    assert "units sidecar" in err and err.count("\n") == 1
    assert sidecar.read_bytes() == before
