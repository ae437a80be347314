"""User errors at the command line: one line on stderr naming the flag or file and what would be
right, exit 2, nothing half-written; a genuine bug keeps its traceback; the library's messages
name no CLI flag."""

import ast
import os
import pathlib
import re
import subprocess
import sys

import pytest
from conftest import one_line_error

import rdht
from rdht.cli import main, os_error_message
from rdht.control.controller import TorqueController
from rdht.ident import excitation
from rdht.model.plant import PlantModel


@pytest.fixture
def ctl_json(tmp_path):
    path = tmp_path / "ctl.json"
    TorqueController.design(PlantModel.from_table1(150), 25.0, 0.7071, dt=1e-3).save(path)
    return path


SRC = pathlib.Path(rdht.__file__).parent


def _raise_messages(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for sub in ast.walk(node.exc):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    yield node.lineno, sub.value


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "0.01", "--seed", "-1"],
        ["serve-twin", "--port", "47998", "--duration", "0.01", "--seed", "-1"],
    ],
)
def test_negative_seed_is_a_one_line_error_naming_the_flag(capsys, argv):
    """numpy's 'expected non-negative integer' traceback came out of rdht run / serve-twin."""
    assert main(argv) == 2
    one_line_error(capsys, "--seed must be an integer >= 0")


def test_cli_run_duration_beyond_the_limit(capsys):
    assert main(["run", "--open-loop", "--io", "twin", "--setpoint", "step:1", "--duration", "1e9"]) == 2
    one_line_error(capsys, "more than the limit")


def test_run_refuses_to_overwrite_its_own_inputs(tmp_path, ctl_json, capsys):
    """rdht run ctl.json --stats-json ctl.json replaced the controller with the statistics."""
    before = ctl_json.read_bytes()
    argv = ["run", str(ctl_json), "--io", "twin", "--setpoint", "step:1", "--duration", "0.01"]
    assert main([*argv, "--stats-json", str(ctl_json)]) == 2
    one_line_error(capsys, "is the controller file this run reads")
    link = tmp_path / "link.json"
    os.link(ctl_json, link)  # the same file under another name
    assert main([*argv, "--stats-json", str(link)]) == 2
    one_line_error(capsys, "is the controller file this run reads")
    sp = tmp_path / "sp.csv"
    sp.write_text("t,setpoint\n0,0\n0.001,1\n0.002,1\n")
    sp_before = sp.read_bytes()
    assert main(["run", "--open-loop", "--io", "twin", "--setpoint", f"file:{sp}", "--log", str(sp)]) == 2
    one_line_error(capsys, "is the setpoint file this run reads")
    assert ctl_json.read_bytes() == before and sp.read_bytes() == sp_before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ctl.json", "link.json", "sp.csv"]


def test_run_torque_limit_with_a_controller_is_refused_not_ignored(ctl_json, capsys):
    """--torque-limit 5 with ctl.json was silently ignored (the controller ran at its 19.6 Nm)."""
    argv = ["run", str(ctl_json), "--io", "twin", "--setpoint", "step:1", "--duration", "0.01"]
    assert main([*argv, "--torque-limit", "5"]) == 2
    one_line_error(capsys, "--torque-limit applies to --open-loop only")


def test_export_empty_out_is_an_error_not_the_current_directory(tmp_path, ctl_json, capsys, monkeypatch):
    """--out '' wrote rdht_ctl.c/.h into the current directory."""
    work = tmp_path / "cwd"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["export", str(ctl_json), "--target", "c", "--out", ""]) == 2
    one_line_error(capsys, "--out is empty")
    assert list(work.iterdir()) == []
    assert main(["export", str(ctl_json), "--target", "c", "--out", str(ctl_json / "sub")]) == 2
    one_line_error(capsys, "is a file, not a directory")


def test_udp_host_that_does_not_resolve_is_named(monkeypatch, capsys):
    """'rdht: error: Name or service not known' named neither the host nor the flag's value."""
    import socket

    def no_such_host(host, *a, **k):
        raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")

    monkeypatch.setattr(socket, "getaddrinfo", no_such_host)  # no DNS query from the tests
    assert (
        main(["run", "--open-loop", "--io", "udp:bench.invalid:5000", "--setpoint", "step:1", "--duration", "0.01"])
        == 2
    )
    one_line_error(capsys, "udp:bench.invalid:5000: host 'bench.invalid' does not resolve")


def test_write_errors_name_the_requested_file_not_a_temporary_one(tmp_path, capsys):
    """'rdht: error: /x/.c.csv.units.json.pagmaig0.tmp.json -> c.csv.units.json: Is a directory'
    and '/proc/tmpp8xp8pzh: No such file or directory' named files the user never asked for."""
    (tmp_path / "c.csv.units.json").mkdir()  # the sidecar cannot replace a directory
    assert main(["chirp", "--duration", "1", "--out", str(tmp_path / "c.csv")]) == 2
    err = one_line_error(capsys, f"{tmp_path / 'c.csv.units.json'}: Is a directory")
    assert ".tmp" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["c.csv.units.json"]  # and no c.csv
    assert (
        main(
            [
                "run",
                "--open-loop",
                "--io",
                "twin",
                "--setpoint",
                "step:1",
                "--duration",
                "0.01",
                "--log",
                "/proc/rdht-unwritable.csv",
            ]
        )
        == 2
    )
    err = one_line_error(capsys, "/proc/rdht-unwritable.csv")
    assert "/proc/tmp" not in err


@pytest.mark.parametrize(
    "argv",
    [
        ["run", "--open-loop", "--io", "twin:1e9", "--setpoint", "step:1", "--duration", "0.01"],
        ["serve-twin", "--port", "47998", "--duration", "0.01", "--hose-cm", "1e9"],
        ["serve-twin", "--port", "47998", "--duration", "0.01", "--hose-cm", "1"],
    ],
)
def test_twin_hose_length_is_bounded_like_bench_chirp(argv, capsys):
    """--io twin:1e9 and serve-twin --hose-cm 1e9 hung (the twin's settling never finished);
    bench chirp already refused lengths outside 10-2000 cm."""
    assert main(argv) == 2
    one_line_error(capsys, "must lie between 10 and 2000 cm")


def test_deeply_nested_json_is_a_one_line_error(tmp_path, capsys):
    """'[' * 100000 was a RecursionError traceback from json.loads."""
    p = tmp_path / "deep.json"
    p.write_text("[" * 100_000 + "]" * 100_000)
    assert main(["export", str(p), "--target", "c", "--out", str(tmp_path / "o")]) == 2
    one_line_error(capsys, "is not valid JSON (nested too deeply)")
    assert main(["tune", "--plant", str(p), "--target-freq-hz", "25", "--target-zeta", "0.7071"]) == 2
    one_line_error(capsys, "is not valid JSON (nested too deeply)")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("column", ["t", "", " ", " T_d"])
def test_chirp_column_cannot_hide_the_time_column_or_be_blank(tmp_path, capsys, column):
    """rdht chirp --column t wrote a one-column file: the chirp under the header 't', no time."""
    out = tmp_path / "c.csv"
    assert main(["chirp", "--duration", "1", "--column", column, "--out", str(out)]) == 2
    one_line_error(capsys, "column must be a non-empty name")
    assert list(tmp_path.iterdir()) == []


def test_version_flag(capsys):
    import pathlib
    import tomllib

    import rdht

    assert main(["--version"]) == 0
    assert re.fullmatch(r"rdht \d+\.\d+\S*\n", capsys.readouterr().out)
    # one version: the package's and the distribution's (pyproject.toml)
    pyproject = tomllib.loads((pathlib.Path(__file__).resolve().parents[2] / "pyproject.toml").read_text())
    assert pyproject["project"]["version"] == rdht.__version__


def test_os_error_shows_reason_and_path_not_errno(capsys):
    assert os_error_message(PermissionError(13, "Permission denied", "/x/y.csv")) == "/x/y.csv: Permission denied"
    assert os_error_message(IsADirectoryError(21, "Is a directory", "/tmp")) == "/tmp: Is a directory"
    # a real failure: /proc takes no new files
    assert main(["chirp", "--duration", "1", "--out", "/proc/rdht-test.csv"]) == 2
    err = one_line_error(capsys, "/proc/rdht-test.csv")
    assert not re.search(r"error: \d+$", err.strip())


def test_bench_seed_names_the_flag(tmp_path, capsys):
    assert main(["bench", "chirp", "--seed", "-1", "--out", str(tmp_path / "b.csv")]) == 2
    one_line_error(capsys, "--seed must be an integer >= 0")


def test_a_genuine_bug_keeps_its_traceback(monkeypatch, tmp_path):
    import rdht.cli.chirp as chirp_cli

    def broken(*a, **k):
        raise ValueError("operands could not be broadcast")  # what a bug deep inside looks like

    monkeypatch.setattr(excitation, "chirp", broken)
    with pytest.raises(ValueError, match="broadcast"):
        main(["chirp", "--duration", "1", "--out", str(tmp_path / "c.csv")])
    monkeypatch.setattr(excitation, "chirp", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        main(["chirp", "--duration", "1", "--out", str(tmp_path / "c.csv")])
    assert chirp_cli  # the subcommand module looks the function up at call time


def test_bug_traceback_reaches_the_console():
    code = (
        "import rdht.ident.excitation as e, sys\n"
        "e.chirp = lambda *a, **k: (_ for _ in ()).throw(TypeError('bug'))\n"
        "from rdht.cli import main\nsys.exit(main(['chirp', '--out', '/tmp/x-never.csv']))"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 1 and "Traceback" in proc.stderr and "TypeError: bug" in proc.stderr


@pytest.mark.parametrize(
    "rel",
    [
        "_validate.py",
        "_files.py",
        "ident/io.py",
        "ident/fit.py",
        "ident/frf.py",
        "ident/excitation.py",
        "ident/identify.py",
    ],
)
def test_library_never_names_cli_flags(rel):
    bad = [(line, s) for line, s in _raise_messages(SRC / rel) if re.search(r"--[a-z]", s)]
    assert not bad, bad


@pytest.mark.parametrize(
    "flags, needle",
    [
        (["--fs", "0"], "--fs must be a sample rate > 0 Hz"),
        (["--segment-s", "-1"], "--segment-s must be a segment length > 0 s"),
        (["--fs", "1e400"], "--fs must be finite"),
    ],
)
def test_identify_flags_are_named(tmp_path, capsys, flags, needle):
    p = tmp_path / "x.csv"
    p.write_text("t,T_d,T_p\n0,1,2\n")
    assert main(["identify", str(p), *flags]) == 2
    one_line_error(capsys, needle)
