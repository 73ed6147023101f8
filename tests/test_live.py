"""The live view: the server's safety (bind address, token, Host, 404s), `track --serve` and `view` end to end,
and the page in a real headless browser (Debian's chromium driven by playwright)."""

from __future__ import annotations

import http.client
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import pytest

import mmbvel
from mmbvel.cli.main import main
from mmbvel.live import LiveServer, LiveState, is_loopback, parse_address
from mmbvel.tracking import Tracker, track_frames

CHROMIUM = "/usr/bin/chromium"
SRC = Path(mmbvel.__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def frames():
    from mmbvel.bench.speed import make_frames

    return make_frames(16)


def _get(server, path, *, host=None, headers=None):
    """(status, headers, body) of a GET of the raw ``path`` (not normalised by a client)."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
    try:
        conn.putrequest("GET", path, skip_host=True)
        conn.putheader("Host", host or f"127.0.0.1:{server.port}")
        for k, v in (headers or {}).items():
            conn.putheader(k, v)
        conn.endheaders()
        r = conn.getresponse()
        return r.status, dict(r.getheaders()), r.read()
    finally:
        conn.close()


def _track_into(state, frames, n, *, pause=0.0):
    """Run a Tracker over ``n`` frames (cycling ``frames``) into ``state``, as track's loop does; the rows."""
    tracker = Tracker(mmbvel.Estimator(25.0))
    rows = []
    items = ((k / 30, frames[k % len(frames)], None) for k in range(n))
    for step in track_frames(tracker, items):
        state.add(step.row, step.frame, tracker.estimator.previous if step.row.raw_u is not None else None)
        rows.append(step.row)
        if pause:
            time.sleep(pause)
    return rows


# ------------------------------------------------------------------ addresses and safety
def test_parse_address_defaults_to_loopback_and_refuses_bad_ports():
    assert parse_address("8765") == ("127.0.0.1", 8765)
    assert parse_address(":9000") == ("127.0.0.1", 9000)
    assert parse_address("0.0.0.0:80") == ("0.0.0.0", 80)
    assert parse_address("[::1]:8000") == ("::1", 8000)
    for bad in ("x", "host:", "1:2:3", "70000", "-1"):
        with pytest.raises(ValueError):
            parse_address(bad)
    assert is_loopback("127.0.0.5") and is_loopback("::1") and not is_loopback("192.168.1.2")


def test_server_binds_to_loopback_by_default_and_serves_only_its_routes():
    with LiveServer(LiveState(), port=0) as server:
        assert server._httpd.server_address[0] == "127.0.0.1" and server.token is None
        for path in ("/", "/static/live.js", "/static/live.css", "/api/state"):
            assert _get(server, path)[0] == 200, path
        assert _get(server, "/")[1]["Content-Type"].startswith("text/html")
        for path in ("/static/", "/static", "/index.html", "/api", "/static/../_server.py", "/static/%2e%2e/_server.py",
                     "/../../etc/passwd", "//etc/passwd", "/static/live.js/..", "/favicon.ico", "/live/_state.py"):
            status, _, body = _get(server, path)
            assert status == 404 and b"import" not in body, path
        # GET only: nothing on the page can change the run
        conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=5)
        conn.request("POST", "/api/state", body=b"{}")
        assert conn.getresponse().status >= 400
        conn.close()


def test_loopback_server_refuses_a_foreign_host_header():
    """Without a token, a request must name a loopback host (a rebound DNS name is refused)."""
    with LiveServer(LiveState(), port=0) as server:
        assert _get(server, "/", host=f"localhost:{server.port}")[0] == 200
        assert _get(server, "/api/state", host="evil.example:80")[0] == 403


def test_non_loopback_host_needs_the_token():
    with pytest.raises(ValueError, match="needs a token"):
        LiveServer(LiveState(), host="0.0.0.0", port=0, token=None)
    with LiveServer(LiveState(), host="0.0.0.0", port=0) as server:
        token = server.token
        assert token and len(token) >= 16 and f"?token={token}" in server.url
        for path in ("/", "/api/state", "/api/events", "/static/live.js", "/nowhere"):
            assert _get(server, path)[0] == 401, path
        assert _get(server, "/?token=wrong")[0] == 401
        status, headers, _ = _get(server, f"/?token={token}")
        assert status == 200 and f"mmbvel_token={token}" in headers["Set-Cookie"]
        assert _get(server, f"/api/state?token={token}")[0] == 200
        assert _get(server, "/api/state", headers={"Cookie": f"mmbvel_token={token}"})[0] == 200
        assert _get(server, f"/nowhere?token={token}")[0] == 404
    with LiveServer(LiveState(), host="0.0.0.0", port=0, token="given-token") as server:
        assert server.token == "given-token" and _get(server, "/api/state?token=given-token")[0] == 200


def test_events_stream_the_rows_the_loop_adds(frames):
    """A viewer's stream starts with the state so far, then carries the new rows and the picture."""
    state = LiveState(info={"speed_unit": "km/h"})
    with LiveServer(state, port=0) as server:
        rows = _track_into(state, frames, 10)
        server.tick()
        stream = urllib.request.urlopen(server.url + "api/events", timeout=5)
        events = {}
        try:
            more = _track_into(state, frames, 5)
            server.tick()
            while "rows" not in events or "image" not in events:
                line = stream.readline().decode()
                if line.startswith("event:"):
                    name = line.split(":", 1)[1].strip()
                    events[name] = json.loads(stream.readline().decode().split(":", 1)[1])
        finally:
            stream.close()
    assert [r[0] for r in events["hello"]["recent"]] == [r.t for r in rows]
    assert len(events["rows"]["rows"]) == 5 and events["rows"]["rows"][-1][1] == more[-1].u
    assert events["image"]["frame"].startswith("data:image/jpeg;base64,") and events["image"]["gamma1"] is not None


# ------------------------------------------------------------------ the commands
def test_bad_serve_arguments_exit_2_without_a_traceback(tmp_path, capsys):
    base = ["track", str(tmp_path), "--vc", "25", "-o", str(tmp_path / "out")]
    assert main(base + ["--serve", "localhost:port"]) == 2
    assert "--serve localhost:port" in capsys.readouterr().err
    assert main(base + ["--token", "abc"]) == 2
    assert "--token is for --serve" in capsys.readouterr().err
    with LiveServer(LiveState(), port=0) as busy:
        assert main(base + ["--serve", str(busy.port)]) == 2
        err = capsys.readouterr().err
        assert "cannot listen" in err and "Traceback" not in err
    assert main(["view", str(tmp_path)]) == 2
    assert "has no velocity.csv" in capsys.readouterr().err


@pytest.mark.parametrize("finished", [0, 1, None])
def test_a_ctrl_c_between_the_runs_end_and_the_serving_stops_the_view(tmp_path, monkeypatch, capsys, finished):
    """Ctrl-C may come after the run has finished (the view says so) but before the serving began: the server
    stops (no thread of it is left to keep the process alive) and the run's own exit status stands; before the
    run has finished it is an interrupt (130)."""
    import mmbvel.cli.track as track_cli

    def run(args, live):
        if finished is not None:
            live.finish("done", finished)
        raise KeyboardInterrupt  # (as if Ctrl-C came while the estimator's process closed)

    monkeypatch.setattr(track_cli, "_run", run)
    before = set(threading.enumerate())
    code = main(["track", str(tmp_path), "--vc", "25", "-o", str(tmp_path / "out"), "--serve", "127.0.0.1:0"])
    assert code == (130 if finished is None else finished)
    assert "Traceback" not in capsys.readouterr().err
    left = [t for t in set(threading.enumerate()) - before if t.is_alive() and not t.daemon]
    assert not left


def _ctrl_c_as_in_a_terminal():
    """The child takes SIGINT as a command run in a terminal does (a test run in the background, as from a script,
    would hand down SIGINT ignored)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="module")
def tracked(tmp_path_factory, frames):
    """A folder of 40 PNG frames and track's output folder for it (written by `track --serve` in a process)."""
    from mmbvel.io import write_frame

    root = tmp_path_factory.mktemp("live")
    for k in range(40):
        write_frame(root / "frames" / f"frame_{k:04d}.png", frames[k % len(frames)])
    proc = subprocess.Popen([sys.executable, "-c", "import sys; from mmbvel.cli.main import main; "
                             "sys.exit(main(sys.argv[1:]))", "track", str(root / "frames"), "--vc", "25", "-o",
                             str(root / "out"), "--serve", "127.0.0.1:0"],
                            env={**os.environ, "PYTHONPATH": str(SRC)}, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, preexec_fn=_ctrl_c_as_in_a_terminal)
    try:
        url = None
        while url is None:
            line = proc.stderr.readline()
            assert line, "track --serve ended before printing its address"
            m = re.search(r"live view at (http://\S+)", line)
            url = m.group(1) if m else None
        deadline = time.monotonic() + 60
        while True:
            state = json.load(urllib.request.urlopen(url + "api/state", timeout=5))
            if state["status"]["finished"] is not None and state["counts"]["frames"] == 40:
                break
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.2)
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    return {"root": root, "state": state, "returncode": proc.returncode, "stdout": out, "stderr": err}


def test_track_serve_shows_the_run_and_serves_until_ctrl_c(tracked):
    from mmbvel.io import read_velocity

    assert tracked["returncode"] == 0
    assert "press Ctrl-C to stop serving" in tracked["stderr"] and "Traceback" not in tracked["stderr"]
    vel = read_velocity(tracked["root"] / "out" / "velocity.csv")
    last = tracked["state"]["last"]
    assert len(vel) == 40 and last[0] == pytest.approx(vel["t"][-1], abs=1e-6)
    assert last[1] == pytest.approx(vel["u"][-1], rel=1e-5) and last[2] == pytest.approx(vel["v"][-1], rel=1e-5, abs=1e-9)
    assert "processing" in tracked["state"]["status"]["finished"]


def test_view_reads_a_track_folder(tracked):
    from mmbvel.cli.view import read_run
    from mmbvel.io import read_tum

    records, notes = read_run(tracked["root"] / "out")
    tum = read_tum(tracked["root"] / "out" / "trajectory.tum")
    assert len(records) == 40 and records[-1][9] == pytest.approx(tum[-1, 1])
    assert records[-1][1] == pytest.approx(tracked["state"]["last"][1], rel=1e-5)
    assert notes[0].endswith("valid (100.0 %)") or "rows not valid" in " ".join(notes)


# ------------------------------------------------------------------ in a browser
def _browser():
    """A headless chromium, or a skip saying what is missing."""
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("the browser tests need playwright (pip install playwright; no `playwright install`)")
    if not (os.path.exists(CHROMIUM) or shutil.which("chromium")):
        pytest.skip("the browser tests need Debian's chromium (apt-get install chromium)")
    return sync_playwright


# the pixels of a canvas that are drawn (opaque), coloured (a plot's series: the grid, axes and text are grey) or
# dark (the path's line: its grid is light)
_PIXELS = """([id, kind]) => { const c = document.getElementById(id); const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
  let n = 0;
  for (let i = 0; i < d.length; i += 4) {
    const r = d[i], g = d[i + 1], b = d[i + 2], a = d[i + 3];
    if (kind === 'coloured' ? a > 128 && Math.max(r, g, b) - Math.min(r, g, b) > 80
        : kind === 'dark' ? a > 128 && r < 90 && g < 90 : a > 0) n++;
  }
  return [n, c.width * c.height]; }"""
# (which pixels, how many: a count, or a share of the canvas below 1); a 2 s run fills 1/30 of a plot's width
_KIND = {"plot-u": ("coloured", 40), "plot-v": ("coloured", 40), "plot-slip": ("coloured", 40),
         "path": ("dark", 40), "frame": ("opaque", 0.95), "spectrum": ("opaque", 0.95)}


def _drawn(page, canvas, *, timeout=15.0) -> bool:
    """Whether the canvas comes to show its content (:data:`_KIND`: which pixels, on what share of it), read back."""
    kind, share = _KIND[canvas]
    deadline = time.monotonic() + timeout
    while True:
        drawn, total = page.evaluate(_PIXELS, [canvas, kind])
        if total > 0 and drawn > (share * total if share < 1 else share):
            return True
        if time.monotonic() > deadline:
            return False
        time.sleep(0.1)


def _wait_text(page, selector, ok, *, timeout=15.0):
    """Poll the text of ``selector`` until ``ok(text)`` (from Python: the page's policy allows no eval)."""
    deadline = time.monotonic() + timeout
    while True:
        text = page.inner_text(selector)
        if ok(text):
            return text
        assert time.monotonic() < deadline, f"{selector}: {text!r}"
        time.sleep(0.1)


def _page(pw):
    browser = pw.chromium.launch(executable_path=CHROMIUM if os.path.exists(CHROMIUM) else shutil.which("chromium"),
                                 args=["--no-sandbox", "--headless=new"])
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)  # a CSP violation too
    return browser, page, errors


def test_page_updates_while_frames_arrive_and_shows_the_last_row(frames):
    sync_playwright = _browser()
    state = LiveState(info={"speed_unit": "km/h", "input": "synthetic", "mode": "live"})
    with LiveServer(state, port=0) as server, sync_playwright() as pw:
        browser, page, errors = _page(pw)
        try:
            page.goto(server.url)
            rows = []
            runner = threading.Thread(target=lambda: rows.extend(_track_into(state, frames, 60, pause=0.03)))
            runner.start()
            seen = set()
            while runner.is_alive():
                seen.add(page.inner_text("#clock"))
                time.sleep(0.15)
            runner.join()
            state.finish("done")
            _wait_text(page, "#runstate", lambda text: text == "finished")
            _wait_text(page, "#clock", lambda text: text == f"t = {rows[-1].t:.2f} s")
            assert len({s for s in seen if s}) >= 3, seen  # the time shown moved on while the frames came
            last = rows[-1]
            assert last.valid
            assert abs(float(page.inner_text("#u")) - last.u) <= 0.005 + 1e-9
            assert abs(float(page.inner_text("#v")) - last.v) <= 0.005 + 1e-9
            assert page.inner_text("#valid") == "valid"
            assert abs(float(page.inner_text("#distance")) - last.distance) <= 0.05 + 1e-9
            _wait_text(page, "#frame-caption", lambda text: "t =" in text)
            for canvas in ("plot-u", "plot-v", "plot-slip", "path", "frame", "spectrum"):
                assert _drawn(page, canvas), canvas
            assert not errors
        finally:
            browser.close()


def test_page_with_a_token_and_the_view_of_a_finished_folder(tracked):
    sync_playwright = _browser()
    from mmbvel.cli.view import read_run

    records, notes = read_run(tracked["root"] / "out")
    state = LiveState(info={"mode": "view", "input": "out", "speed_unit": "km/h"})
    for rec in records:
        state.add(rec)
    state.status = lambda: notes
    state.finish("40 rows")
    with LiveServer(state, host="0.0.0.0", port=0, window=float("inf")) as server, sync_playwright() as pw:
        browser, page, errors = _page(pw)
        try:
            page.goto(f"http://127.0.0.1:{server.port}/?token={server.token}")
            _wait_text(page, "#runstate", lambda text: text == "finished")
            _wait_text(page, "#u", lambda text: text != "\u2013")
            assert abs(float(page.inner_text("#u")) - records[-1][1]) <= 0.005 + 1e-9
            assert page.inner_text("#mode") == "view" and notes[0] in page.inner_text("#lines")
            assert _drawn(page, "plot-u") and _drawn(page, "path")
            assert not errors
        finally:
            browser.close()
