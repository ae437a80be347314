"""The README's Python example runs as written, and its two commands are the ones CI runs."""

import pathlib
import re
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]


class _VirtualTime:
    """The :mod:`time` module as the runner sees it, with a virtual ``perf_counter_ns``: it
    advances only by what ``sleep`` is asked to wait, so a runner-clocked run computes its
    schedule, jitter and latencies as if every wait were exact, at no real time. Everything
    else is the real module's."""

    def __init__(self) -> None:
        self._time = time
        self._now_ns = time.perf_counter_ns()
        self.slept_s = 0.0

    def __getattr__(self, name):
        return getattr(self._time, name)

    def perf_counter_ns(self) -> int:
        return self._now_ns

    def perf_counter(self) -> float:
        return self._now_ns * 1e-9

    def sleep(self, seconds: float) -> None:
        self.slept_s += seconds
        self._now_ns += round(seconds * 1e9)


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

    One line runs through bash and the installed console script, as pasted: the first export,
    whose process costs little more than the console script's start-up (the twin's and the
    fit's imports are paid once, in this process, by the lines that need them); the others are
    the same words given to :func:`rdht.cli.main` in this process (what the console script
    calls), because a fresh interpreter per line costs its imports and proves nothing more once
    one line has gone through the shell. A line is only run in process when the shell could not
    read it differently: no character bash treats specially beyond word splitting and quotes.

    The two ``rdht run --io twin`` lines run on the runner's clock made virtual (:class:`_VirtualTime`):
    the runner ticks the twin once per period and the twin's samples depend only on the commands,
    never on when they were sent, so the logs are the ones a paced run writes; only the waits are
    skipped (the runs' whole durations, idle real time). The pacing itself is tests/run's."""
    import shlex
    import shutil
    import subprocess

    from rdht.cli import main
    from rdht.run import runner

    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- pipeline -->\n```bash\n(.*?)```", text, re.S).group(1).strip().splitlines()
    assert block and all(line.startswith("rdht ") for line in block)
    rdht = shutil.which("rdht")
    assert rdht, "the rdht console script is not installed"
    shell = next((line for line in block if line.startswith("rdht export ")), block[0])
    rest = [line for line in block if line != shell]
    monkeypatch.chdir(tmp_path)
    clock = _VirtualTime()
    monkeypatch.setattr(runner, "time", clock)
    for line in block:
        if line == shell:
            proc = subprocess.run(["bash", "-c", line], cwd=tmp_path, capture_output=True, text=True, timeout=300)
            assert proc.returncode == 0, f"{line!r} failed: {proc.stderr[-2000:]}"
            continue
        assert not set(line) & set("$`\\*?[]{}~!|&;<>()#"), f"{line!r} needs the shell to be read"
        words = shlex.split(line)
        capsys.readouterr()
        code = main(words[1:])
        assert code == 0, f"{line!r} failed: {capsys.readouterr().err[-2000:]}"
    # every twin run went through the virtual clock, each of its ticks waited for (to well under
    # one 1 ms period: the waits are whole periods of integer nanoseconds)
    runs = [shlex.split(line) for line in rest if line.startswith("rdht run ")]
    assert runs and all("--duration" in w for w in runs)
    paced_s = sum(float(w[w.index("--duration") + 1]) for w in runs)
    assert clock.slept_s == pytest.approx(paced_s, abs=1e-4), (clock.slept_s, paced_s)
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
