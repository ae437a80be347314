"""The README's Python example runs as written, and its two commands are the ones CI runs."""

import pathlib
import re

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_readme_python_example_runs():
    text = (ROOT / "README.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    exec(compile(code, "README.md", "exec"), {})


def test_readme_first_screen_has_the_two_commands_ci_runs():
    text = (ROOT / "README.md").read_text()
    block = re.search(r"```bash\n(.*?)```", text, re.S).group(1).strip().splitlines()
    assert block == ["pip install . && rdht reproduce --out results/", "pip install '.[test]' && python -m pytest"]
    assert block[1] in (ROOT / ".ci" / "run").read_text()


def test_readme_pipeline_runs_as_pasted(tmp_path, monkeypatch, capsys):
    """The README's pipeline block (bench chirp -> identify --save -> tune --plant --save ->
    export c/st -> run on the twin -> identify the run's log) runs line by line as a user pastes
    it, and each step leaves the file the next one reads.

    The first line runs through bash and the installed console script, as pasted; the others
    are the same words given to :func:`rdht.cli.main` in this process (what the console script
    calls), because a fresh interpreter per line costs its imports and proves nothing more once
    one line has gone through the shell. A line is only run in process when the shell could not
    read it differently: no character bash treats specially beyond word splitting and quotes."""
    import shlex
    import shutil
    import subprocess

    from rdht.cli import main

    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- pipeline -->\n```bash\n(.*?)```", text, re.S).group(1).strip().splitlines()
    assert block and all(line.startswith("rdht ") for line in block)
    rdht = shutil.which("rdht")
    assert rdht, "the rdht console script is not installed"
    first, *rest = block
    proc = subprocess.run(["bash", "-c", first], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"{first!r} failed: {proc.stderr[-2000:]}"
    monkeypatch.chdir(tmp_path)
    for line in rest:
        assert not set(line) & set("$`\\*?[]{}~!|&;<>()#"), f"{line!r} needs the shell to be read"
        words = shlex.split(line)
        capsys.readouterr()
        code = main(words[1:])
        assert code == 0, f"{line!r} failed: {capsys.readouterr().err[-2000:]}"
    for made in (
        "log.csv",
        "plant.json",
        "fit.png",
        "ctl.json",
        "fw/rdht_ctl.c",
        "fw/rdht_ctl.h",
        "plc/FB_RdhtTorqueController.st",
        "plc/FB_RdhtTorqueController.TcPOU",
        "ol.csv",
        "plant_link.json",
        "ctl_link.json",
        "run.csv",
        "stats.json",
    ):
        assert (tmp_path / made).is_file(), made
    # the generated C compiles as the README says
    cc = shutil.which("cc") or shutil.which("gcc")
    assert cc, "no C compiler: the C export cannot be checked"
    subprocess.run(
        [cc, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-c", "rdht_ctl.c", "-o", "x.o"],
        cwd=tmp_path / "fw",
        check=True,
    )
    # the README's claim: tuned from the run's own open-loop log, the step on the twin overshoots
    # close to G_t's 4.3 % (tuned from the link-free bench chirp it is ~10 %); a 9-sample moving
    # median takes out the sensor noise (0.02 Nm RMS), and 7.5 % separates the two cases
    import numpy as np

    log = np.genfromtxt(tmp_path / "run.csv", delimiter=",", names=True)
    t, tp, sp = log["t"], log["T_p"], log["setpoint"]
    after = t >= 0.2
    smooth = np.array([np.median(tp[max(i - 4, 0) : i + 5]) for i in range(tp.size)])
    final = np.median(tp[t > 0.8])
    overshoot = (smooth[after].max() - final) / final * 100.0
    assert abs(final - 1.0) < 0.02 and sp[after].min() == 1.0
    assert 1.0 < overshoot < 7.5, overshoot


def test_readme_does_not_state_F_is_one_biquad():
    """Was a bug (README.md:163): the kernel section still gives F(z) as a single biquad; the
    kernel runs F = F1 F2, two biquad sections (and filtered_smith's F has degree 4)."""
    text = (ROOT / "README.md").read_text()
    assert "F(z) = (b0 + b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2)." not in text
