"""``rdht studio``'s server: 127.0.0.1 only, a foreign Host or Origin refused (DNS rebinding),
files only inside its folder (links resolved), an unreadable file's error the CLI's own on the
page and in the terminal; as a real process, it opens the default browser and stops cleanly on
Ctrl-C."""

from __future__ import annotations

import http.client
import json
import os
import socket
import sys
import time

import pytest
from studio_fixtures import (  # noqa: F401 (pytest fixtures)
    StudioProcess,
    StudioThread,
    browser_fixture,
    measured_dir_fixture,
    open_page,
    rdht,
    studio_fixture,
    wait_for,
    working_folder,
)

FIELDS = {"target_freq_hz": 25, "target_zeta": 0.7071, "structure": "smith", "dt_ms": 1, "torque_limit_nm": 19.6}


def request(port, method, path, body=None, host=None, origin=None):
    conn = http.client.HTTPConnection("127.0.0.1", port, timeout=60)
    headers = {"Host": host or f"127.0.0.1:{port}"}
    if origin:
        headers["Origin"] = origin
    data = None
    if body is not None:
        data = json.dumps(body).encode()
        headers["Content-Type"] = "application/json"
    conn.request(method, path, body=data, headers=headers)
    r = conn.getresponse()
    out = r.status, r.read()
    conn.close()
    return out


@pytest.mark.parametrize("host", ["evil.example", "evil.example:8765", "127.0.0.1", "localhost.evil.example:{port}"])
def test_a_foreign_host_header_is_refused(studio, host):
    h = host.format(port=studio.port)
    for method, path, body in (
        ("GET", "/", None),
        ("GET", "/api/state", None),
        ("POST", "/api/design", FIELDS),
        ("POST", "/api/delay_range", FIELDS),
    ):
        status, data = request(studio.port, method, path, body, host=h)
        assert status == 403, (method, path)
        assert b"refused" in data and b"<html" not in data.lower()


def test_its_own_host_names_are_served(studio):
    for host in (f"127.0.0.1:{studio.port}", f"localhost:{studio.port}"):
        status, data = request(studio.port, "GET", "/", host=host)
        assert status == 200 and b"rdht studio" in data
    status, data = request(studio.port, "POST", "/api/design", {"fields": FIELDS})
    assert status == 200 and "gains" in json.loads(data)
    status, data = request(studio.port, "POST", "/api/delay_range", {"fields": FIELDS})
    r = json.loads(data)
    assert status == 200 and r["delay_min_ms"] <= r["delay_model_ms"] <= r["delay_max_ms"], r
    status, data = request(studio.port, "POST", "/api/delay_range", {"fields": {**FIELDS, "target_zeta": 0.01}})
    assert status == 200 and set(json.loads(data)["errors"]) == {"target_zeta"}


def test_a_post_from_another_origin_is_refused(studio):
    status, data = request(
        studio.port, "POST", "/api/save", {"fields": FIELDS, "path": "x.json"}, origin="http://evil.example"
    )
    assert status == 403 and b"origin" in data
    status, _ = request(
        studio.port, "POST", "/api/design", {"fields": FIELDS}, origin=f"http://127.0.0.1:{studio.port}"
    )
    assert status == 200


def test_it_listens_on_127_0_0_1_only(studio):
    # another loopback address of this machine reaches a server bound to all interfaces
    with pytest.raises(OSError), socket.create_connection(("127.0.0.2", studio.port), timeout=5):
        pass


def test_a_browser_gone_before_the_reply_is_not_an_error(studio, capsys):
    """A page that goes away while its request is answered (a reload, a closed tab): nothing is
    printed, the handler ends quietly, and the server goes on serving. The request comes on a
    loopback connection whose browser end is reset (SO_LINGER 0) before the handler, run here
    synchronously on the served studio, reads or answers it."""
    import struct

    from rdht.studio.server import _Handler

    capsys.readouterr()
    body = json.dumps({"fields": FIELDS}).encode()
    head = (
        f"POST /api/design HTTP/1.1\r\nHost: 127.0.0.1:{studio.port}\r\n"
        f"Content-Type: application/json\r\nContent-Length: {len(body)}\r\n\r\n"
    )
    with socket.create_server(("127.0.0.1", 0)) as listener:
        browser_end = socket.create_connection(listener.getsockname(), timeout=10)
        mine, addr = listener.accept()
    browser_end.sendall(head.encode() + body)
    browser_end.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    browser_end.close()  # a reset, not an orderly close: the reply cannot be delivered
    try:
        _Handler(mine, addr, studio.server)  # the whole exchange, here
    finally:
        mine.close()
    assert capsys.readouterr().err == ""
    status, data = request(studio.port, "POST", "/api/design", {"fields": FIELDS})
    assert status == 200 and "gains" in json.loads(data)


def save(port, path):
    status, data = request(port, "POST", "/api/save", {"fields": FIELDS, "path": path})
    assert status == 200
    return json.loads(data)


def test_files_go_only_inside_the_folder_links_resolved(studio, measured_dir, tmp_path_factory, capsys):
    outside = tmp_path_factory.mktemp("outside")
    link_dir = measured_dir / "link_out"
    link_file = measured_dir / "link_file.json"
    if not link_dir.exists():
        os.symlink(outside, link_dir)
        os.symlink(outside / "target.json", link_file)
    for name in ("../up.json", str(outside / "abs.json"), "link_out/through.json", "link_file.json"):
        res = save(studio.port, name)
        assert "error" in res and "outside" in res["error"], name
    assert list(outside.iterdir()) == [] and not (measured_dir.parent / "up.json").exists()
    # the refusal is printed in the terminal too (before the reply is sent)
    assert "outside" in capsys.readouterr().err
    # inside: a sub-folder, and a wrong extension refused
    (measured_dir / "sub").mkdir(exist_ok=True)
    assert save(studio.port, "sub/ctl.json")["saved"] == str((measured_dir / "sub" / "ctl.json").resolve())
    assert "must end in .json" in save(studio.port, "ctl.txt")["error"]
    assert "NUL" in save(studio.port, "a\0.json")["error"]
    assert "must end in .json" in save(studio.port, ".")["error"]
    _, data = request(studio.port, "POST", "/api/open", {"path": str(outside / "p.json")})
    assert "outside" in json.loads(data)["error"]


BAD_FILES = {
    "bad.json": ('{"format": "rdht-plant", "version": 1, "model": {"freq_hz": 30}}', ["tune", "--plant"]),
    "broken.json": ("{not json", ["tune", "--plant"]),
    "nocol.csv": ("t,T_d\n0,0\n0.001,1\n", ["identify"]),
    "missing.csv": (None, ["identify"]),  # no such file: the OSError's sentence
}
TUNE_TAIL = ["--target-freq-hz", "25", "--target-zeta", "0.7071"]


@pytest.mark.parametrize("name", sorted(BAD_FILES))
def test_an_unreadable_file_shows_the_clis_error_in_the_terminal_and_on_the_page(name, tmp_path, browser, capsys):
    text, cli = BAD_FILES[name]
    if text is not None:
        (tmp_path / name).write_text(text)
    r = rdht([*cli, name, *(TUNE_TAIL if cli[0] == "tune" else [])], cwd=tmp_path)
    assert r.returncode == 2
    line = r.stderr.strip()
    assert line.startswith("rdht: error: ") and "\n" not in line
    capsys.readouterr()
    with StudioThread(name, tmp_path) as s, working_folder(tmp_path):
        assert line in capsys.readouterr().err.splitlines()  # the terminal: the CLI's sentence
        open_page(browser, s.url)
        err = browser.find_element("id", "error")
        assert err.get_attribute("hidden") is None
        assert err.text == line  # the page: the same sentence
        # the page still works: another file can be opened there (a plant file written by hand:
        # no stored FRF, so opening it certifies nothing, which is not what this test is about)
        from rdht.model.plant import PlantModel
        from rdht.model.plantfile import PlantFile

        PlantFile(PlantModel(32.02, 0.0831, 3.75e-3), "continuous", None).save(tmp_path / "plant.json")
        browser.find_element("id", "open-path").send_keys("plant.json")
        browser.find_element("id", "open-btn").click()
        wait_for(browser, "window.studio.design !== null")


def test_a_log_saves_what_identify_then_tune_write(measured_dir):
    """Started on the log itself, Save writes the ctl.json of ``rdht identify --save`` followed
    by ``rdht tune --plant``; the torque limit field is the file's limit."""
    with StudioThread("chirp.csv", measured_dir) as s:
        fields = {**FIELDS, "target_freq_hz": 28, "target_zeta": 0.9}
        status, data = request(s.port, "POST", "/api/save", {"fields": fields, "path": "from_log.json"})
        assert status == 200 and "saved" in json.loads(data)
        status, data = request(
            s.port, "POST", "/api/save", {"fields": {**fields, "torque_limit_nm": 7.5}, "path": "limited.json"}
        )
        assert "saved" in json.loads(data)
    r = rdht(
        ["tune", "--plant", "plant.json", "--target-freq-hz", "28", "--target-zeta", "0.9", "--save", "tuned.json"],
        cwd=measured_dir,
    )
    assert r.returncode == 0, r.stderr
    assert (measured_dir / "from_log.json").read_bytes() == (measured_dir / "tuned.json").read_bytes()
    limited = json.loads((measured_dir / "limited.json").read_text())
    assert limited["torque_limit_nm"] == 7.5 and limited["coefficients"]["u_max"] == 7.5
    assert limited["gains"] == json.loads((measured_dir / "tuned.json").read_text())["gains"]


def test_without_chromium_ci_fails_rather_than_skips(monkeypatch):
    import studio_fixtures

    # only the browser missing (the driver's presence pinned, so the message does not depend on
    # what this machine has installed)
    monkeypatch.setattr(studio_fixtures, "CHROMIUM", None)
    monkeypatch.setattr(studio_fixtures, "CHROMEDRIVER", "/usr/bin/chromedriver")
    monkeypatch.setenv("CI", "true")
    with pytest.raises(pytest.fail.Exception, match="CI=true but chromium not installed"):
        studio_fixtures._need_browser()
    monkeypatch.delenv("CI")
    with pytest.raises(pytest.skip.Exception, match="chromium not installed"):
        studio_fixtures._need_browser()


def test_port_errors_are_one_sentence(capsys):
    from rdht.cli import main

    assert main(["studio", "--port", "70000", "--no-browser"]) == 2
    assert capsys.readouterr().err.strip() == "rdht: error: --port must lie in 0-65535 (0: any free port), got 70000"
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        assert main(["studio", "--port", str(port), "--no-browser"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"rdht: error: cannot listen on 127.0.0.1:{port} (") and len(err) == 1


def test_as_a_process_it_opens_the_default_browser_and_stops_cleanly_on_ctrl_c(measured_dir, tmp_path):
    """``rdht studio`` as a user runs it: without --no-browser the address goes to the
    webbrowser module's default browser ($BROWSER here: a command that writes what it was
    given); Ctrl-C (a real SIGINT) stops it with exit code 0 and its last line, no traceback,
    the port closed."""
    opened = tmp_path / "opened.txt"
    cmd = f"{sys.executable} -c \"import sys; open({str(opened)!r}, 'w').write(sys.argv[1])\" %s"
    s = StudioProcess(["plant.json"], measured_dir, browser=True, env={**os.environ, "BROWSER": cmd})
    try:
        end = time.monotonic() + 30
        while not (opened.exists() and opened.read_text()) and time.monotonic() < end:
            time.sleep(0.05)
        assert opened.read_text() == s.url
        assert request(s.port, "GET", "/api/state")[0] == 200
    finally:
        code = s.stop()
    assert code == 0
    assert s.stdout_lines[-1] == "rdht studio: stopped"
    assert not any("Traceback" in line for line in s.stderr_lines)
    with pytest.raises(OSError), socket.create_connection(("127.0.0.1", s.port), timeout=5):
        pass
