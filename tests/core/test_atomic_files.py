"""rdht._files: atomic writes and folder swaps that keep the old content on failure, and the end
signals turned into an interrupt."""

import os
import signal
import time

import pytest

from rdht import _files
from rdht._validate import InputError
from rdht.cli import main
from rdht.ident import excitation


@pytest.fixture
def log_csv(chirp_log):
    """The path of the shared chirp log (read only)."""
    return chirp_log[3]


def test_writing_leaves_unrelated_part_files_alone(tmp_path, log_csv):
    (tmp_path / "mine.csv.part").write_text("precious")
    (tmp_path / "fit.part.png").write_text("precious too")
    excitation.chirp(0, 10, 1, 0.5).to_csv(tmp_path / "mine.csv")
    assert main(["identify", str(log_csv), "--plot", str(tmp_path / "fit.png")]) == 0
    assert (tmp_path / "mine.csv.part").read_text() == "precious"
    assert (tmp_path / "fit.part.png").read_text() == "precious too"
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "fit.part.png",
        "fit.png",
        "mine.csv",
        "mine.csv.part",
        "mine.csv.units.json",
    ]


def test_atomic_write_keeps_the_old_file_on_error_and_interrupt(tmp_path):
    target = tmp_path / "a.txt"
    target.write_text("old")
    for exc in (RuntimeError("disk full"), KeyboardInterrupt()):
        with pytest.raises(type(exc)), _files.atomic_write(target) as fh:
            fh.write("new, half")
            raise exc
        assert target.read_text() == "old" and os.listdir(tmp_path) == ["a.txt"]
    _files.write_text(target, "new")
    assert target.read_text() == "new" and os.listdir(tmp_path) == ["a.txt"]
    assert (os.stat(target).st_mode & 0o777) == 0o666 & ~_files._umask()


def test_swap_folder_is_whole_and_keeps_user_files(tmp_path):
    out = tmp_path / "results"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    (out / "report.md").write_text("old")
    (out / "notes.txt").write_text("the user's")
    new = _files.scratch_dir(out)
    for name in ("metrics.json", "report.md"):
        (tmp_path / new / name).write_text("new")
    _files.swap_folder(new, out)
    assert {p.name: p.read_text() for p in out.iterdir()} == {
        "metrics.json": "new",
        "report.md": "new",
        "notes.txt": "the user's",
    }
    assert sorted(os.listdir(tmp_path)) == ["results"]


def test_swap_folder_puts_everything_back_when_the_rename_fails(tmp_path, monkeypatch):
    out = tmp_path / "results"
    out.mkdir()
    (out / "metrics.json").write_text("old")
    (out / "notes.txt").write_text("mine")
    new = _files.scratch_dir(out)
    (tmp_path / new / "metrics.json").write_text("new")
    real = os.rename

    def rename(a, b):
        if os.fspath(a) == new:
            raise OSError(28, "No space left on device", a)
        return real(a, b)

    monkeypatch.setattr(os, "rename", rename)
    with pytest.raises(OSError, match="No space"):
        _files.swap_folder(new, out)
    assert {p.name: p.read_text() for p in out.iterdir()} == {"metrics.json": "old", "notes.txt": "mine"}


def test_output_folder_check(tmp_path, monkeypatch):
    (tmp_path / "stuff").mkdir()
    (tmp_path / "stuff" / "thesis.tex").write_text("x")
    with pytest.raises(InputError, match="holds files but no metrics.json of an earlier run"):
        _files.check_output_folder(tmp_path / "stuff", "metrics.json")
    monkeypatch.chdir(tmp_path / "stuff")
    with pytest.raises(InputError, match="is the working folder or holds it"):
        _files.check_output_folder(tmp_path, "metrics.json")
    assert _files.check_output_folder(tmp_path / "new", "metrics.json") == str(tmp_path / "new")


def test_sighup_and_sigterm_become_interrupted():
    before = signal.getsignal(signal.SIGHUP)  # SIG_DFL, or SIG_IGN under nohup
    restore = _files.end_signals_raise()
    try:
        for sig in (signal.SIGHUP, signal.SIGTERM):
            with pytest.raises(_files.Interrupted) as info:
                os.kill(os.getpid(), sig)
                time.sleep(1)  # the handler runs at the next bytecode
            assert info.value.signum == sig and isinstance(info.value, KeyboardInterrupt)
    finally:
        restore()
    assert signal.getsignal(signal.SIGHUP) is before  # the disposition it found, given back
