"""The UDP wire protocol (rdht.run.protocol): the struct formats byte for byte, sequence numbers that wrap."""

import math
import struct

from rdht.run import protocol


def test_measurement_bytes_are_the_contract():
    data = protocol.pack_measurement(7, 0.007, 1.25, float("nan"))
    assert len(data) == 32
    assert data[:20] == struct.pack("<4sIddd", b"RDHM", 7, 0.007, 1.25, 0.0)[:20]
    m = protocol.unpack_measurement(data)
    assert (m.seq, m.t_device_s, m.T_p_nm) == (7, 0.007, 1.25) and math.isnan(m.T_o_nm)
    assert protocol.unpack_measurement(data[:-1]) is None
    assert protocol.unpack_measurement(b"XDHM" + data[4:]) is None


def test_command_bytes_are_the_contract():
    data = protocol.pack_command(2**32 + 5, -3.5, 2)  # seq wraps modulo 2**32
    assert data == struct.pack("<4sIdI", b"RDHC", 5, -3.5, 2)
    assert len(data) == 20
    assert protocol.unpack_command(data) == (5, -3.5, 2)
    assert protocol.unpack_command(data + b"\0") is None
    assert protocol.unpack_command(b"RDHM" + data[4:]) is None


def test_seq_not_older_wraps():
    assert protocol.seq_newer_or_equal(3, 3)
    assert protocol.seq_newer_or_equal(1, 2**32 - 2)
    assert not protocol.seq_newer_or_equal(2**32 - 2, 1)
