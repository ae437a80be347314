"""Save refuses what ``rdht tune --save`` refuses: one rule (:func:`rdht.workflow.save_refusal`),
the same sentence, nothing written unless forced ("force": true, the page's "save anyway"); a
forced save writes the file ``rdht tune --force --save`` writes."""

from __future__ import annotations

import functools
import json

import pytest
from studio_fixtures import (  # noqa: F401 (pytest fixtures)
    StudioThread,
    browser_fixture,
    open_page,
    rdht,
    settled,
    type_over,
    wait_for,
)

# a lightly damped plant (Table I's frequency, a tenth of critical damping) and a 60 Hz target:
# far beyond its resonance, the loop is stable on the model but not with the frequency 10 % off
PLANT = ["--freq-hz", "32.02", "--zeta", "0.0831", "--delay-ms", "3.75"]
TARGET = ["--target-freq-hz", "60", "--target-zeta", "0.7071"]
FIELDS = {"target_freq_hz": 60, "target_zeta": 0.7071, "structure": "smith", "dt_ms": 1, "torque_limit_nm": 19.6}
TUNE_SUFFIX = "; --force saves it anyway"
STUDIO_SUFFIX = "; tick 'save anyway' to save it anyway"


@functools.cache
def _refusal():
    """The library's refusal of the 60 Hz design (computed once: three tests compare with it)."""
    from rdht import workflow
    from rdht.control.controller import TorqueController
    from rdht.model.plant import PlantModel

    plant = PlantModel.from_continuous(32.02, 0.0831, 3.75e-3, 1e-3)
    ctl = TorqueController.design(plant, 60.0, 0.7071, dt=1e-3, design_only=True)
    return workflow.save_refusal(ctl, plant, 60.0, 0.7071)


@pytest.fixture(scope="module", name="hand_dir")
def hand_dir_fixture(tmp_path_factory):
    """A folder with the reproducer's plant written by hand (plant.json, no measured FRF)."""
    from rdht.model.plant import PlantModel
    from rdht.model.plantfile import PlantFile

    d = tmp_path_factory.mktemp("refusal")
    PlantFile(PlantModel(32.02, 0.0831, 3.75e-3), "continuous", None).save(d / "plant.json")
    return d


@pytest.fixture(scope="module", name="hand_studio")
def hand_studio_fixture(hand_dir):
    """``rdht studio plant.json``'s server in ``hand_dir``, served in this process."""
    with StudioThread("plant.json", hand_dir) as s:
        yield s


def test_the_library_rule_is_tunes_on_the_60_hz_reproducer(tmp_path):
    refusal = _refusal()
    assert refusal is not None and "10 % " in refusal and "robust maximum" in refusal
    r = rdht(["tune", *PLANT, *TARGET, "--save", "x.json"], cwd=tmp_path)
    assert r.returncode == 2 and not (tmp_path / "x.json").exists()
    assert r.stderr.strip() == f"rdht: error: not saved: {refusal}{TUNE_SUFFIX}"
    # the plant file of the same numbers: the same refusal
    from rdht.model.plant import PlantModel
    from rdht.model.plantfile import PlantFile

    PlantFile(PlantModel(32.02, 0.0831, 3.75e-3), "continuous", None).save(tmp_path / "plant.json")
    r = rdht(["tune", "--plant", "plant.json", *TARGET, "--save", "x.json"], cwd=tmp_path)
    assert r.returncode == 2 and not (tmp_path / "x.json").exists()
    assert r.stderr.strip().endswith(f"rdht: error: not saved: {refusal}{TUNE_SUFFIX}")
    # a target the rule accepts is saved by both
    from rdht import workflow
    from rdht.control.controller import TorqueController

    plant = PlantModel.from_continuous(32.02, 0.0831, 3.75e-3, 1e-3)
    ctl = TorqueController.design(plant, 25.0, 0.7071, dt=1e-3, design_only=True)
    assert workflow.save_refusal(ctl, plant, 25.0, 0.7071) is None


def test_studio_refuses_it_without_force_and_writes_tunes_file_with_force(hand_dir, hand_studio):
    from test_studio_server import request

    refusal = _refusal()
    s = hand_studio
    status, data = request(s.port, "POST", "/api/save", {"fields": FIELDS, "path": "studio.json"})
    res = json.loads(data)
    assert status == 200 and res == {"error": f"rdht: error: not saved: {refusal}{STUDIO_SUFFIX}"}
    assert not (hand_dir / "studio.json").exists()
    body = {"fields": FIELDS, "path": "studio.json", "force": "yes"}
    status, data = request(s.port, "POST", "/api/save", body)
    assert "force" in json.loads(data)["errors"] and not (hand_dir / "studio.json").exists()
    status, data = request(s.port, "POST", "/api/save", {**body, "force": True})
    res = json.loads(data)
    assert res["saved"].endswith("studio.json") and res["refused_without_force"] == refusal
    r = rdht(["tune", "--plant", "plant.json", *TARGET, "--force", "--save", "tuned.json"], cwd=hand_dir)
    assert r.returncode == 0, r.stderr
    assert (hand_dir / "studio.json").read_bytes() == (hand_dir / "tuned.json").read_bytes()


def test_a_verdict_is_kept_per_settings(hand_dir, hand_studio, monkeypatch):
    """Save judges each settings once: "save anyway" after a refusal writes the refused design
    without judging it again, with the verdict a fresh judgement gives; other settings are
    judged afresh."""
    from rdht._validate import InputError
    from rdht.studio import session

    studio = hand_studio.server.studio
    judged = []
    judge = session.Studio.save_refusal
    monkeypatch.setattr(session.Studio, "save_refusal", lambda self, st, *a: judged.append(st) or judge(self, st, *a))
    st, _ = session.parse_settings({**FIELDS, "target_freq_hz": 61})
    with pytest.raises(InputError, match="not saved: "):
        studio.save_ctl(st, str(hand_dir / "kept.json"))
    assert not (hand_dir / "kept.json").exists()
    refusal = studio.save_ctl(st, str(hand_dir / "kept.json"), force=True)
    assert judged == [st] and (hand_dir / "kept.json").exists()
    assert refusal is not None and refusal == judge(studio, st)
    st25, _ = session.parse_settings({**FIELDS, "target_freq_hz": 25})
    assert studio.save_ctl(st25, str(hand_dir / "kept25.json")) is None and judged == [st, st25]


def test_the_page_shows_the_refusal_and_saves_anyway_when_ticked(hand_dir, hand_studio, browser):
    refusal = _refusal()
    open_page(browser, hand_studio.url)
    type_over(browser.find_element("id", "target_freq_hz"), "60")
    browser.execute_script("document.getElementById('target_freq_hz').dispatchEvent(new Event('change'))")
    wait_for(browser, "window.studio.design && window.studio.design.settings.target_freq_hz === 60")
    settled(browser)
    path = browser.find_element("id", "save-path")
    type_over(path, "page.json")
    browser.find_element("id", "save-btn").click()
    wait_for(browser, "document.getElementById('file-status').textContent.startsWith('rdht:')")
    text = browser.find_element("id", "file-status").text
    assert text == f"rdht: error: not saved: {refusal}{STUDIO_SUFFIX}"
    assert not (hand_dir / "page.json").exists()
    browser.find_element("id", "save-force").click()
    browser.find_element("id", "save-btn").click()
    wait_for(browser, "document.getElementById('file-status').textContent.startsWith('wrote')")
    assert refusal in browser.find_element("id", "file-status").text
    assert (hand_dir / "page.json").exists()
