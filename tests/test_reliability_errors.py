"""Issue 8 section 4: every user error is one clear line naming what is wrong; bugs keep their
traceback; the library never names CLI flags."""

import ast
import pathlib
import re
import subprocess
import sys
import warnings

import pytest

import rdht
from rdht import _validate
from rdht._validate import InputError
from rdht.cli import main, os_error_message
from rdht.ident import excitation
from rdht.ident.io import LogError, read_log
from rdht.model.plant import PlantModel

SRC = pathlib.Path(rdht.__file__).parent


def _one_line_error(capsys, needle):
    err = capsys.readouterr().err
    assert err.startswith("rdht: error:") and needle in err, err
    assert err.count("\n") == 1 and "Traceback" not in err
    return err


def test_version_flag(capsys):
    import pathlib
    import tomllib

    import rdht

    assert main(["--version"]) == 0
    assert re.fullmatch(r"rdht \d+\.\d+\S*\n", capsys.readouterr().out)
    # one version: the package's and the distribution's (pyproject.toml)
    pyproject = tomllib.loads((pathlib.Path(__file__).resolve().parents[1] / "pyproject.toml").read_text())
    assert pyproject["project"]["version"] == rdht.__version__


def test_os_error_shows_reason_and_path_not_errno(capsys):
    assert os_error_message(PermissionError(13, "Permission denied", "/x/y.csv")) == "/x/y.csv: Permission denied"
    assert os_error_message(IsADirectoryError(21, "Is a directory", "/tmp")) == "/tmp: Is a directory"
    # a real failure: /proc takes no new files
    assert main(["chirp", "--duration", "1", "--out", "/proc/rdht-test.csv"]) == 2
    err = _one_line_error(capsys, "/proc/rdht-test.csv")
    assert not re.search(r"error: \d+$", err.strip())


def test_csv_field_longer_than_the_csv_module_limit(tmp_path, capsys):
    p = tmp_path / "long.csv"
    p.write_text('t,T_d,T_p\n0,1,"' + "9" * 140_000 + '"\n')
    with pytest.raises(LogError, match="is not valid CSV"):
        read_log(p, ["T_d", "T_p"])
    assert main(["identify", str(p)]) == 2
    _one_line_error(capsys, "not valid CSV")


def test_not_utf8_is_one_line(tmp_path, capsys):
    p = tmp_path / "latin.csv"
    p.write_bytes("t,T_d,T_p\n0,1,1\n0.001,\xe9,1\n".encode("latin-1"))
    assert main(["identify", str(p)]) == 2
    _one_line_error(capsys, "not a UTF-8 text file")


def test_utf8_bom_is_not_part_of_the_first_name(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbft,T_d,T_p\n0,1,2\n0.001,3,4\n")
    log = read_log(p, ["T_d", "T_p"])
    assert log.fs_hz == 1000.0 and list(log["T_p"]) == [2.0, 4.0]


def test_values_near_1e300_give_one_message_and_no_runtime_warning(tmp_path, capsys):
    ex = excitation.chirp(0, 100, 20, 0.5)
    p = tmp_path / "huge.csv"
    excitation.write_columns(p, {"t": ex.t_s, "T_d": ex.value * 1e300, "T_p": ex.value * 1e300})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert main(["identify", str(p)]) == 2
    _one_line_error(capsys, "too large for its spectra")


@pytest.mark.parametrize(
    "value, needle",
    [
        (10**400, "freq_hz must be a finite number, got an integer of 401 digits"),
        ("abc", "freq_hz must be a number, got str"),
        (None, "freq_hz must be a number, got NoneType"),
        (True, "freq_hz must be a number, got bool"),
        (float("nan"), "freq_hz must be a finite number > 0"),
    ],
)
def test_wrong_types_and_big_ints_name_the_parameter(value, needle):
    with pytest.raises(InputError, match=re.escape(needle)):
        PlantModel(freq_hz=value, zeta=0.1, delay_s=0.0)


def test_validate_functions_fire():
    with pytest.raises(InputError, match="x must be a finite number >= 0"):
        _validate.non_negative("x", -1.0)
    with pytest.raises(InputError, match="x must be a finite number, got inf"):
        _validate.finite("x", float("inf"))
    assert issubclass(InputError, ValueError) and issubclass(LogError, InputError)


def test_bench_seed_names_the_flag(tmp_path, capsys):
    assert main(["bench", "chirp", "--seed", "-1", "--out", str(tmp_path / "b.csv")]) == 2
    _one_line_error(capsys, "--seed must be an integer >= 0")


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


def _raise_messages(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            for sub in ast.walk(node.exc):
                if isinstance(sub, ast.Constant) and isinstance(sub.value, str):
                    yield node.lineno, sub.value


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
    _one_line_error(capsys, needle)
