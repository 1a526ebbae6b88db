"""``eventtransact download dvs-gesture`` against a local HTTP server (127.0.0.1): resume, checksum, HTML refusal."""

from __future__ import annotations

import hashlib
import io
import tarfile
import threading
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer

import numpy as np
import pytest

from eventtransact.cli import main as cli_main
from eventtransact.data import download as dl
from eventtransact.data.dvs_gesture import DVSGestureDataModule


def _archive(folder: str, subjects: tuple[int, ...]) -> bytes:
    """A tonic-layout archive: folder/userNN_led/<label>.npy holding (N, 4) x, y, p, t (ms)."""
    buf = io.BytesIO()
    rng = np.random.default_rng(0)
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for subject in subjects:
            for label in (0, 1):
                ev = np.stack([rng.integers(0, 128, 50), rng.integers(0, 128, 50), rng.integers(0, 2, 50),
                               np.sort(rng.integers(0, 1500, 50))], axis=1).astype(np.float64)
                data = io.BytesIO()
                np.save(data, ev)
                info = tarfile.TarInfo(f"{folder}/user{subject:02d}_led/{label}.npy")
                info.size = data.tell()
                data.seek(0)
                tar.addfile(info, data)
    return buf.getvalue() + b"\0" * 300_000  # padding past the gzip end: big enough to be cut in the middle


class Server:
    """Files by name; ``mode`` per name: ``ok``, ``truncate-once`` (the first answer stops halfway),
    ``html`` (a web page), ``challenge`` (figshare's empty 202), ``no-range`` (Range ignored)."""

    def __init__(self) -> None:
        self.files: dict[str, bytes] = {}
        self.mode: dict[str, str] = {}
        self.ranges: list[str | None] = []
        outer = self

        class Handler(BaseHTTPRequestHandler):
            def log_message(self, *args) -> None:
                pass

            def do_GET(self) -> None:
                name = self.path.strip("/")
                mode = outer.mode.get(name, "ok")
                rng = self.headers.get("Range")
                outer.ranges.append(rng)
                if mode == "challenge":
                    self.send_response(202)
                    self.send_header("x-amzn-waf-action", "challenge")
                    self.send_header("Content-Length", "0")
                    self.end_headers()
                    return
                if mode == "html":
                    body = b"<!DOCTYPE html><html><body>Please verify you are human</body></html>"
                    self.send_response(200)
                    self.send_header("Content-Type", "text/html; charset=utf-8")
                    self.send_header("Content-Length", str(len(body)))
                    self.end_headers()
                    self.wfile.write(body)
                    return
                data = outer.files[name]
                start = int(rng.removeprefix("bytes=").split("-")[0]) if rng and mode != "no-range" else 0
                if start >= len(data) and rng:
                    self.send_response(416)
                    self.end_headers()
                    return
                self.send_response(206 if start else 200)
                if start:
                    self.send_header("Content-Range", f"bytes {start}-{len(data) - 1}/{len(data)}")
                self.send_header("Content-Type", "application/gzip")
                self.send_header("Content-Length", str(len(data) - start))
                self.end_headers()
                if mode == "truncate-once":
                    outer.mode[name] = "ok"
                    self.wfile.write(data[start : len(data) // 2])
                    self.wfile.flush()
                    self.close_connection = True
                    return
                self.wfile.write(data[start:])

        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()


@pytest.fixture
def server(monkeypatch):
    srv = Server()
    srv.files["ibmGestureTrain.tar.gz"] = _archive("ibmGestureTrain", (1, 2, 21))
    srv.files["ibmGestureTest.tar.gz"] = _archive("ibmGestureTest", (24, 25))
    sums = {name: hashlib.md5(data).hexdigest() for name, data in srv.files.items()}
    real = dl.dvs_gesture_archives

    def archives(mirror=None):  # the real names and folders, the served files' checksums
        return tuple(dl.Archive(a.filename, a.url, sums[a.filename], a.folder) for a in real(mirror))

    monkeypatch.setattr(dl, "dvs_gesture_archives", archives)
    monkeypatch.setattr(dl.time, "sleep", lambda s: None)
    yield srv
    srv.httpd.shutdown()


def test_api_url_and_published_archives():
    assert dl.api_url("https://figshare.com/ndownloader/files/38022171") == "https://api.figshare.com/v2/file/download/38022171"
    train, test = dl.dvs_gesture_archives()
    assert (train.filename, train.md5, train.folder) == ("ibmGestureTrain.tar.gz", "3a8f0d4120a166bac7591f77409cb105", "ibmGestureTrain")
    assert test.url == "https://api.figshare.com/v2/file/download/38020584" and test.md5 == "56070e45dadaa85fff82e0fbfbc06de5"


def test_download_unpacks_the_layout_the_data_module_reads(server, tmp_path, capsys):
    server.mode["ibmGestureTrain.tar.gz"] = "truncate-once"
    assert cli_main(["download", "dvs-gesture", "--root", str(tmp_path), "--mirror", server.url, "--no-progress"]) == 0
    assert any(r and r.startswith("bytes=") for r in server.ranges)  # the cut transfer was resumed, not restarted
    base = tmp_path / "DVSGesture"
    assert (base / "ibmGestureTrain" / "user21_led" / "1.npy").is_file()
    assert not list(base.glob("*.part")) and not list(base.glob(".*unpacking"))
    dm = DVSGestureDataModule(root=str(tmp_path), cache_dir=None, val_subjects=(21,), num_workers=0)
    assert {g.subject for g in dm.gestures("train")} == {1, 2} and {g.subject for g in dm.gestures("test")} == {24, 25}
    served = len(server.ranges)
    assert cli_main(["download", "dvs-gesture", "--root", str(tmp_path), "--mirror", server.url]) == 0
    assert len(server.ranges) == served and "already unpacked" in capsys.readouterr().out  # nothing fetched again


def test_a_partial_file_is_resumed(server, tmp_path):
    data = server.files["ibmGestureTest.tar.gz"]
    part = tmp_path / "ibmGestureTest.tar.gz.part"
    part.write_bytes(data[:1000])
    dl.fetch(f"{server.url}/ibmGestureTest.tar.gz", tmp_path / "ibmGestureTest.tar.gz", hashlib.md5(data).hexdigest(),
             progress=False)
    assert server.ranges == ["bytes=1000-"] and (tmp_path / "ibmGestureTest.tar.gz").read_bytes() == data


def test_a_server_without_range_restarts_cleanly(server, tmp_path):
    data = server.files["ibmGestureTest.tar.gz"]
    server.mode["ibmGestureTest.tar.gz"] = "no-range"
    (tmp_path / "x.part").write_bytes(b"garbage" * 10)
    dl.fetch(f"{server.url}/ibmGestureTest.tar.gz", tmp_path / "x", hashlib.md5(data).hexdigest(), progress=False)
    assert (tmp_path / "x").read_bytes() == data


def test_bad_checksum_is_refused_and_removed(server, tmp_path):
    with pytest.raises(dl.DownloadError, match="published checksum is 0{32}"):
        dl.fetch(f"{server.url}/ibmGestureTest.tar.gz", tmp_path / "t.tar.gz", "0" * 32, progress=False)
    assert not (tmp_path / "t.tar.gz").exists() and not (tmp_path / "t.tar.gz.part").exists()


@pytest.mark.parametrize("mode, what", [("html", "a web page"), ("challenge", "a bot challenge")])
def test_html_or_challenge_answer_is_refused(server, tmp_path, capsys, mode, what):
    server.mode["ibmGestureTrain.tar.gz"] = mode
    assert cli_main(["download", "dvs-gesture", "--root", str(tmp_path), "--mirror", server.url, "--no-progress"]) == 1
    err = capsys.readouterr().err
    assert what in err and "instead of the archive" in err
    assert str(tmp_path.absolute() / "DVSGesture" / "ibmGestureTrain.tar.gz") in err  # where to put it by hand
    assert not (tmp_path / "DVSGesture" / "ibmGestureTrain.tar.gz").exists()


def test_unpack_refuses_paths_outside(tmp_path):
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        info = tarfile.TarInfo("../evil.txt")
        info.size = 1
        tar.addfile(info, io.BytesIO(b"x"))
    (tmp_path / "a.tar.gz").write_bytes(buf.getvalue())
    with pytest.raises(dl.DownloadError, match="cannot be unpacked"):
        dl.unpack(tmp_path / "a.tar.gz", tmp_path / "out", "ibmGestureTrain")
    assert not (tmp_path / "evil.txt").exists()


def test_ibm_instructions_name_the_page_and_place(tmp_path, capsys):
    assert cli_main(["download", "dvs-gesture", "--ibm", "--root", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert dl.IBM_PAGE in out and str(tmp_path.absolute() / "DvsGesture" / "user01_fluorescent.aedat") in out
