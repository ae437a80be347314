"""Reading logs (rdht.ident.io): malformed, oversized or non-regular inputs are refused with one
message naming the file and the problem, before anything large is loaded."""

import io as pyio
import os
import time
import zipfile

import numpy as np
import pytest
from conftest import one_line_error
from scipy.io import savemat

from rdht.cli import main
from rdht.ident import io as logs
from rdht.ident.io import LogError, read_columns, read_log


def _one_line(capsys, needle):
    err = capsys.readouterr().err
    assert needle in err and err.count("\n") == 1 and "Traceback" not in err, err


def _npz_with_header(path, shape):
    """A .npz whose member declares ``shape`` float64 but stores a few bytes: what a
    compressed bomb looks like to a reader that trusts the header."""
    buf = pyio.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": shape})
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("T_d.npy", buf.getvalue() + b"\0" * 64)


def test_log_errors_show_plain_numbers_not_numpy_reprs(tmp_path):
    """'does not increase at data row 2 (np.float64(1.999) then np.float64(1.998))'."""
    from rdht.ident.io import LogError, read_log

    p = tmp_path / "back.csv"
    p.write_text("t,T_d,T_p\n1.999,0,0\n1.998,1,1\n1.997,0,0\n")
    with pytest.raises(LogError, match=r"data row 2 \(1\.999 then 1\.998\)$"):
        read_log(p, ["T_d", "T_p"])
    p.write_text("t,T_d,T_p\n0,0,0\n0.001,1,nan\n0.002,0,0\n")
    with pytest.raises(LogError, match=r"non-finite value \(nan\) at data row 2$"):
        read_log(p, ["T_d", "T_p"])


def test_csv_field_longer_than_the_csv_module_limit(tmp_path, capsys):
    p = tmp_path / "long.csv"
    p.write_text('t,T_d,T_p\n0,1,"' + "9" * 140_000 + '"\n')
    with pytest.raises(LogError, match="is not valid CSV"):
        read_log(p, ["T_d", "T_p"])
    assert main(["identify", str(p)]) == 2
    one_line_error(capsys, "not valid CSV")


def test_not_utf8_is_one_line(tmp_path, capsys):
    p = tmp_path / "latin.csv"
    p.write_bytes("t,T_d,T_p\n0,1,1\n0.001,\xe9,1\n".encode("latin-1"))
    assert main(["identify", str(p)]) == 2
    one_line_error(capsys, "not a UTF-8 text file")


def test_utf8_bom_is_not_part_of_the_first_name(tmp_path):
    p = tmp_path / "bom.csv"
    p.write_bytes(b"\xef\xbb\xbft,T_d,T_p\n0,1,2\n0.001,3,4\n")
    log = read_log(p, ["T_d", "T_p"])
    assert log.fs_hz == 1000.0 and list(log["T_p"]) == [2.0, 4.0]


def test_npz_bomb_is_refused_before_loading(tmp_path):
    bomb = tmp_path / "bomb.npz"
    _npz_with_header(bomb, (1_200_000_000,))  # 9.6 GB declared
    t0 = time.process_time()
    with pytest.raises(LogError, match=r"array 'T_d' of shape \(1200000000,\) brings the declared data to 9155 MiB"):
        read_columns(bomb)
    assert time.process_time() - t0 < 5  # generous: it must not have decompressed anything
    np.savez_compressed(tmp_path / "ok.npz", T_d=np.ones(10), T_p=np.zeros(10))
    assert set(read_columns(tmp_path / "ok.npz")) == {"T_d", "T_p"}


def test_npz_real_compressed_zeros_beyond_the_limit(tmp_path, monkeypatch):
    np.savez_compressed(tmp_path / "z.npz", T_d=np.zeros(300_000))
    monkeypatch.setattr(logs, "MAX_ARRAY_BYTES", 2**20)
    with pytest.raises(LogError, match="more than the 1 MiB a log may hold; nothing was loaded"):
        read_columns(tmp_path / "z.npz")


@pytest.mark.parametrize("compress", [True, False])
def test_mat_bomb_is_refused_before_loading(tmp_path, monkeypatch, compress):
    savemat(tmp_path / "z.mat", {"t": np.arange(10.0), "T_d": np.zeros(300_000)}, do_compression=compress)
    assert set(read_columns(tmp_path / "z.mat")) == {"t", "T_d"}
    monkeypatch.setattr(logs, "MAX_ARRAY_BYTES", 2**20)
    with pytest.raises(LogError, match="more than 1 MiB once loaded"):
        read_columns(tmp_path / "z.mat")
    # counted while streaming: bounded memory, stops at the limit
    assert logs._mat_declared_bytes(str(tmp_path / "z.mat"), 2**20) >= 2**20


def test_csv_size_limit(tmp_path, monkeypatch):
    p = tmp_path / "big.csv"
    p.write_text("t,T_d\n" + "0.0,1.0\n" * 200_000)
    monkeypatch.setattr(logs, "MAX_CSV_BYTES", 2**20)
    with pytest.raises(LogError, match="more than the 1 MiB a CSV log may hold"):
        read_columns(p)


def test_devices_and_fifos_are_refused(tmp_path, capsys):
    link = tmp_path / "zero.csv"
    os.symlink("/dev/zero", link)
    with pytest.raises(LogError, match="is a character device, not a regular log file"):
        read_columns(link)
    fifo = tmp_path / "pipe.csv"
    os.mkfifo(fifo)
    assert main(["identify", str(fifo)]) == 2  # returns at once: the FIFO is never opened
    _one_line(capsys, "is a FIFO, not a regular log file")
    with pytest.raises(LogError, match="is a directory"):
        read_columns(tmp_path)


def test_duplicated_header_is_refused(tmp_path):
    p = tmp_path / "d.csv"
    p.write_text("t,T_d,T_p,T_d\n0,1,2,3\n0.001,1,2,3\n")
    with pytest.raises(LogError, match="names column 'T_d' more than once"):
        read_log(p, ["T_d", "T_p"])
