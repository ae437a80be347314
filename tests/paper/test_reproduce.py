"""rdht reproduce: outputs, schema, the comparison table, noise streams, and the report."""

import dataclasses
import fcntl
import itertools
import json
import os
import re
import statistics
import struct
import subprocess
import sys
import termios

import pytest

from rdht.cli import main
from rdht.model.constants import TABLE_I
from rdht.model.plant import PlantModel
from rdht.paper import comparisons as CP
from rdht.paper import experiments as X
from rdht.paper import reproduce as R

FIGS = ["fig3.png", "linearity.png", "fig5.png", "fig6.png", "vibration.png", "fig7.png", "fig8.png", "fig9.png"]
# the registered "Beyond the paper" section (rdht.paper.beyond) draws these
BEYOND_FIGS = ["beyond_robust.png", "beyond_sweep.png", "beyond_disturbance.png", "beyond_postures.png"]
# and the coupled-stability section (rdht.paper.hri) these
BEYOND_FIGS += ["beyond_hri_port.png", "beyond_hri_region.png", "beyond_hri_zwidth.png", "beyond_hri_check.png"]
# and the adaptive predictor's section (rdht.paper.adaptive_report)
BEYOND_FIGS += ["beyond_adaptive.png"]
SEED = 1


def _beyond_section(ctx):
    """A stand-in for the beyond branch's section, registered through the hook."""
    assert isinstance(ctx.results, R.Results) and os.path.isdir(ctx.out_dir)
    return R.Section("beyond-test", "A test section", (), ("note from the hook",), {"x": 1.0})


@pytest.fixture(scope="module")
def outdir(tmp_path_factory):
    out = tmp_path_factory.mktemp("repro") / "results"
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(R, "BEYOND_THE_PAPER", [*R.BEYOND_THE_PAPER, _beyond_section])
        assert main(["reproduce", "--quick", "--out", str(out), "--seed", str(SEED), "--no-progress"]) == 0
    return out


@pytest.fixture(scope="module")
def metrics(outdir):
    return json.loads((outdir / "metrics.json").read_text())


def test_all_outputs_present(outdir):
    for name in [
        *FIGS,
        *BEYOND_FIGS,
        "metrics.json",
        "report.md",
        "report.html",
        "table1.csv",
        "fig5_step.csv",
        "fig5_frf.csv",
        "fig6_freq_frf.csv",
        "fig6_zeta_step.csv",
        "fig7.csv",
        "fig3_150cm.csv",
    ]:
        assert (outdir / name).stat().st_size > 0, name
    assert list(outdir.glob("fig8_*.csv")) and list(outdir.glob("fig9_*.csv"))
    html = (outdir / "report.html").read_text()
    assert html.count("data:image/png;base64,") == len(FIGS) + len(BEYOND_FIGS)  # self-contained
    assert os.listdir(outdir.parent) == ["results"]  # the scratch folder is gone


def test_metrics_schema(metrics):
    m = metrics
    assert [r["hose_cm"] for r in m["table1"]] == [100, 150, 200]
    for r in m["table1"]:
        for k in ("freq_hz", "zeta", "delay_ms"):
            assert isinstance(r[k], float)
        assert set(r["paper"]) == {"freq_hz", "zeta", "delay_ms"}
    assert {g["hose_cm"] for g in m["gains"]} == {100, 150, 200}
    for key in ("fig5", "fig6", "fig7", "fig8", "fig9", "settling", "run_time_s", "stage_time_s", "comparisons"):
        assert key in m
    assert len(m["settling"]["reduction_percent"]) == X.Config().settling_seeds
    assert set(m["fig6"]["vibration"]["by_target_hz"]) == {"20", "25", "30"}
    assert len(m["comparisons"]) == len(CP.TABLE)
    for c in m["comparisons"]:
        assert set(c) >= {"section", "quantity", "paper", "reproduced", "tolerance", "pass", "reason"}
        assert isinstance(c["pass"], bool) and c["reason"].strip()


def test_physical_sanity(metrics):
    m = metrics
    for r in m["table1"]:
        f, _, d = TABLE_I[r["hose_cm"]]
        assert abs(r["freq_hz"] / f - 1) < 0.1 and abs(r["delay_ms"] - d) < 1.0 and 0.02 < r["zeta"] < 0.3
    assert m["table1"][0]["freq_hz"] > m["table1"][1]["freq_hz"] > m["table1"][2]["freq_hz"]
    f5 = m["fig5"]["cases"]
    assert f5["smith"]["peak_abs_20_45_hz"] < f5["open"]["peak_abs_20_45_hz"]
    assert f5["smith"]["overshoot_percent"] < f5["no_smith"]["overshoot_percent"]
    s = m["settling"]
    assert all(c < o for o, c in zip(s["open_s"], s["closed_s"], strict=True))
    assert m["fig8"]["Tsp=0,f=0.25"]["closed_bound_nm"] < m["fig8"]["Tsp=0,f=0.25"]["open_bound_nm"]
    for v in m["fig9"].values():
        assert 0.5 < v["closed_amplitude_ratio"] < 1.2


def test_report_renders_every_verdict(outdir, metrics):
    md = (outdir / "report.md").read_text()
    html = (outdir / "report.html").read_text()
    comps = metrics["comparisons"]
    for c in comps:
        assert c["quantity"].replace("|", "\\|") in md
    n_diff = sum(not c["pass"] for c in comps)
    # rendered markdown: tables, strong text, no markdown syntax left over
    assert "**" not in html and "<table>" in html
    assert html.count("<strong>differs</strong>") == n_diff
    assert len(re.findall(r"<td>pass</td>", html)) == len(comps) - n_diff
    # opens with the summary of every difference, and the run time measured in this run
    first_h2 = html.index("<h2>")
    assert html[first_h2:].startswith(f"<h2>Where the twin differs from the paper ({n_diff} of {len(comps)})</h2>")
    assert f"{metrics['run_time_s']:.1f} s measured in this run" in html
    summary = html[first_h2 : html.index("<h2>", first_h2 + 1)]
    for c in comps:
        q = c["quantity"].replace("<", "&lt;").replace(">", "&gt;")
        assert (q in summary) == (not c["pass"]), c["quantity"]


class _Unread:
    """Stands in for a result no comparison may read: any use of it fails the test."""

    def _read(self, *args):
        raise AssertionError("a comparison reads the records' own fits (fits_each)")

    __iter__ = __len__ = __getitem__ = __bool__ = __getattr__ = _read


def test_quick_and_full_give_the_same_verdicts(metrics, monkeypatch):
    # the full run's families are fitted jointly only: a record's own fit (fits_each) goes to
    # metrics.json and no comparison reads it (the stand-in below fails on any use), and those 27
    # fits are half of the full run's cost; the joint fits are the same calls either way
    fit_family = X.fit_family
    monkeypatch.setattr(X, "fit_family", lambda frfs, band_hz, **kw: fit_family(frfs, band_hz, **{**kw, "each": False}))
    res = R.run_experiments(X.Config(quick=False, seed=SEED))
    assert all(len(f.family) == 9 and f.fits_each == () for f in res.table1.values())  # the full family
    table1 = {cm: dataclasses.replace(f, fits_each=_Unread()) for cm, f in res.table1.items()}
    full = CP.evaluate(dataclasses.replace(res, table1=table1))
    quick = {c["quantity"]: c["pass"] for c in metrics["comparisons"]}
    flips = [v.comparison.quantity for v in full if quick[v.as_dict()["quantity"]] != v.passed]
    assert not flips


def test_each_run_has_its_own_noise_stream():
    assert X.stream_seed(0, "fig5/open/step") == X.stream_seed(0, "fig5/open/step")
    seeds = {X.stream_seed(s, n) for s in (0, 1) for n in ("a", "b", "ab", "ba")}
    assert len(seeds) == 8
    # adding runs (more seeds) leaves the existing runs as they were
    plant = PlantModel(freq_hz=32.7, zeta=0.089, delay_s=3.1e-3)
    few = X.settling_study(plant, X.Config(seed=3, settling_seeds=2))
    more = X.settling_study(plant, X.Config(seed=3, settling_seeds=4))
    assert more.open_s[:2] == few.open_s and more.closed_s[:2] == few.closed_s
    assert len(set(more.open_s)) > 1  # and the seeds do differ


def test_rules_fire():
    assert CP.Near(0.1).check(1.05, 1.0, None) and not CP.Near(0.1).check(1.2, 1.0, None)
    rel = CP.Near(0.1, relative=True)
    assert rel.check(10.9, 10.0, None) and not rel.check(11.2, 10.0, None)
    assert CP.AtMost(1.0).check(1.0, None, None) and not CP.AtMost(1.0).check(1.01, None, None)
    assert CP.AtLeast(lambda r: r).check(2.0, None, 1.5) and not CP.AtLeast(lambda r: r).check(1.0, None, 1.5)
    spread = CP.CoveredBySpread(lambda r: r, 0.5)
    assert spread.check(0, 95.0, (90.0, 94.6)) and not spread.check(0, 95.0, (90.0, 94.4))
    assert "90-94.4" in spread.describe((90.0, 94.4))


def test_every_comparison_states_its_reason_and_a_reference():
    for c in CP.TABLE:
        assert c.reason.strip(), c.quantity
        numeric = isinstance(c.paper, (int, float))
        # a rule that compares against a reference needs a number: the paper's, G_t's or the words'
        if isinstance(c.rule, (CP.Near, CP.CoveredBySpread)):
            assert numeric or c.theory is not None or c.implied is not None, c.quantity
    assert len({c.quantity for c in CP.TABLE}) == len(CP.TABLE)


def test_table_i_tolerances_come_from_the_paper_scatter():
    # closed form for three equally spaced lengths: the residual of a straight line (1 dof)
    # has standard deviation |y1 - 2 y2 + y3| / sqrt(6)
    (w1, z1, d1), (w2, z2, d2), (w3, z3, d3) = (TABLE_I[k] for k in (100, 150, 200))
    assert pytest.approx(2 * abs(d1 - 2 * d2 + d3) / 6**0.5, rel=1e-12) == CP.TOL_TAU_MS
    inv = [1 / w**2 for w in (w1, w2, w3)]
    assert pytest.approx(abs(inv[0] - 2 * inv[1] + inv[2]) / 6**0.5 / statistics.mean(inv), rel=1e-12) == CP.TOL_W_REL
    assert (
        pytest.approx(2 * statistics.stdev((z1, z2, z3)) / statistics.mean((z1, z2, z3)), rel=1e-12) == CP.TOL_ZETA_REL
    )


def test_progress_bars_quiet_off_a_terminal_and_kept_on_one():
    code = "from rdht.paper.progress import bar\nwith bar(3, 'shown', True) as b:\n    b.update(3)\n"
    off = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert off.stderr == ""  # a pipe is not a terminal: quiet
    master, slave = os.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 80, 0, 0))  # a terminal has a size
    proc = subprocess.Popen([sys.executable, "-c", code], stderr=slave, stdout=subprocess.DEVNULL)
    os.close(slave)
    chunks = []
    while True:
        try:
            data = os.read(master, 10000)
        except OSError:  # the child closed the terminal
            break
        if not data:
            break
        chunks.append(data)
    os.close(master)
    assert proc.wait() == 0
    text = b"".join(chunks).decode()
    final = text.rstrip("\r\n").split("\r")[-1]
    assert "shown" in final and "3/3" in final and text.endswith("\n")  # left on screen when done


def test_beyond_hook_adds_a_section(outdir, metrics):
    # registered order: the real ones (robust/filtered, coupled stability, the adaptive predictor), then ours
    assert list(metrics["beyond"]) == ["beyond", "hri", "beyond_adaptive", "beyond-test"]
    assert metrics["beyond"]["beyond-test"] == {"x": 1.0}
    md = (outdir / "report.md").read_text()
    assert "## Beyond the paper" in md and "### A test section" in md and "note from the hook" in md
    assert md.index("## Beyond the paper") > md.index("Fig. 9")
    # an entry may name its function, so the beyond module can import from reproduce without a cycle
    assert R._beyond_function("os.path:join") is os.path.join
    assert R._beyond_function(_beyond_section) is _beyond_section


def test_bad_out_is_one_line_and_writes_nothing(tmp_path, capsys):
    target = tmp_path / "missing" / "results"
    assert main(["reproduce", "--quick", "--out", str(target)]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and err.count("\n") == 1
    assert not (tmp_path / "missing").exists()
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["reproduce", "--quick", "--out", str(f)]) == 2
    assert f.read_text() == "x"


def test_every_difference_names_its_cause(outdir, metrics):
    comps = metrics["comparisons"]
    differs = [c for c in comps if not c["pass"]]
    assert differs, "the twin still differs somewhere; this test checks how it says why"
    for c in comps:
        if c["pass"]:
            assert c["cause"] is None, c["quantity"]
        else:
            # a physical reason, not the placeholder for an unexplained difference
            assert c["cause"] and c["cause"] != CP.NO_CAUSE, c["quantity"]
    md = (outdir / "report.md").read_text()
    head = next(line for line in md.splitlines() if line.startswith("| section | quantity |"))
    assert head.rstrip().endswith("| cause |")
    for c in differs:
        assert c["cause"].replace("|", "\\|") in md


def test_beyond_figures_have_captions_distinct_alt_texts_and_no_empty_heading(outdir, metrics):
    md = (outdir / "report.md").read_text()
    beyond = md[md.index("## Beyond the paper") :]
    alts = {fig: alt for alt, fig in re.findall(r"!\[([^\]]*)\]\((beyond_\w+\.png)\)", beyond)}
    assert sorted(alts) == sorted(BEYOND_FIGS)
    assert len(set(alts.values())) == len(alts) and all(alts.values())
    for fig, alt in alts.items():
        after = beyond[beyond.index(f"]({fig})") :].split("\n\n", 2)[1]
        assert after.startswith("*Figure: ") and alt in after, fig
    # every heading has something under it before the next heading
    blocks = [b.strip() for b in md.split("\n\n") if b.strip()]
    for a, b in itertools.pairwise(blocks):
        if a.startswith("#") and b.startswith("#"):
            assert a.count("#", 0, a.index(" ")) < b.count("#", 0, b.index(" ")), f"empty heading: {a}"
    # each beyond table's two value columns say what they are, never "X or Y"
    for line in beyond.splitlines():
        if line.startswith("| quantity |"):
            assert " or " not in line, line
    assert "fig. 5's mean of noisy steps" in beyond
