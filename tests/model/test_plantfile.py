"""plant.json (rdht.model.plantfile): round trips, the two delay conventions, and every validator firing."""

import json
import os

import pytest
from conftest import plant_file as _plantfile
from numpy.testing import assert_allclose

from rdht.model.plant import PlantModel
from rdht.model.plantfile import PlantFile, load_plant, to_sampled_delay


def test_plant_file_round_trip(tmp_path):
    pf = _plantfile()
    path = tmp_path / "plant.json"
    pf.save(path)
    back = load_plant(path)
    assert back == pf
    assert os.listdir(tmp_path) == ["plant.json"]  # no temporary left behind


def test_sampled_plant_converts_conventions():
    # sampled at 1 ms: 3.25 ms sampled = 3.75 ms continuous (the half-sample of the ZOH)
    assert_allclose(_plantfile("sampled").sampled_plant(1e-3).delay_s, 3.25e-3, rtol=1e-12)
    assert_allclose(_plantfile("sampled").sampled_plant(0.5e-3).delay_s, 3.5e-3, rtol=1e-12)
    assert_allclose(_plantfile("continuous").sampled_plant(1e-3).delay_s, 2.75e-3, rtol=1e-12)
    assert to_sampled_delay(3.75e-3, "continuous", 1e-3) == pytest.approx(3.25e-3, rel=1e-12)
    with pytest.raises(ValueError, match="shorter than half the sample period"):
        to_sampled_delay(0.1e-3, "continuous", 1e-3)
    with pytest.raises(ValueError, match="delay convention"):
        to_sampled_delay(1e-3, "ct", 1e-3)


@pytest.mark.parametrize(
    "mutate, match",
    [
        (lambda d: d.update(format="rdht-controller"), '"format" must be "rdht-plant"'),
        (lambda d: d.update(version=3), '"version" 3 is not supported'),
        (lambda d: d["model"].pop("zeta"), '"model.zeta" is missing'),
        (lambda d: d["model"].update(freq_hz="x"), "model.freq_hz must be a number"),
        (lambda d: d["model"].update(freq_hz=-1.0), "freq_hz must be a finite number > 0"),
        (lambda d: d.update(convention="discrete"), '"convention" must be one of'),
        (lambda d: d.update(sample_period_s=None), "needs sample_period_s"),
        (lambda d: d["std"].update(zeta=-1.0), "std.zeta must be >= 0"),
        (lambda d: d["fit"].update(fit_quality="ok"), "fit_quality"),
        (lambda d: d.update(model=[1, 2]), '"model" must be an object'),
    ],
)
def test_plant_file_validation(tmp_path, mutate, match):
    d = _plantfile().to_dict()
    mutate(d)
    path = tmp_path / "plant.json"
    path.write_text(json.dumps(d))
    with pytest.raises(ValueError, match=match):
        load_plant(path)


def test_plant_file_bad_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        load_plant(tmp_path / "missing.json")
    p = tmp_path / "nan.json"
    d = _plantfile().to_dict()
    p.write_text(json.dumps(d).replace('"zeta": 0.0831', '"zeta": NaN'))
    with pytest.raises(ValueError, match="not valid JSON"):
        load_plant(p)
    p.write_text("{")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_plant(p)
    with pytest.raises(ValueError, match="non-finite"):
        PlantFile(
            plant=PlantModel(30, 0.1, 0.0), convention="continuous", sample_period_s=None, std={"zeta": float("nan")}
        ).save(tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()
