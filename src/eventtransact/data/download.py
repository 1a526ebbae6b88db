"""``eventtransact download dvs-gesture --root PATH``: tonic's preprocessed DVS128 Gesture archives.

What comes from tonic and what is replaced:

* used as is: the archive names, the figshare file ids and the published md5 checksums
  (``tonic.datasets.DVSGesture``: ``train_url``/``test_url``, ``train_md5``/``test_md5``,
  ``train_filename``/``test_filename``), its md5 routine (``tonic.download_utils.calculate_md5``) and its
  layout (``root/DVSGesture/ibmGestureTrain/userNN_<lighting>/<label>.npy``, the one
  :class:`~eventtransact.data.DVSGestureDataModule` reads).
* replaced: the download. ``figshare.com/ndownloader/files/<id>`` now answers non-browser clients with a bot
  challenge (HTTP 202, ``x-amzn-waf-action: challenge``, no body), and tonic's ``download_url`` saves that
  empty answer as the archive. The same files are served by the API endpoint
  ``api.figshare.com/v2/file/download/<id>`` (:func:`api_url`); :func:`fetch` resumes a partial file with an
  HTTP Range request, shows a progress bar, refuses an HTML or challenge answer, and checks the md5.
  It never writes more than the archive's expected size (:attr:`Archive.max_bytes`, or the length the server
  announces when smaller: a mirror that streams without end is cut there), gives up at an overall deadline
  (``deadline_s``: a mirror that sends a byte every few seconds never trips a per-read timeout) and checks the
  free disk space before it starts.
* replaced: the extraction. tonic's ``extract_archive`` unpacks in place with no member filter; here each
  archive is unpacked with ``tarfile``'s ``data`` filter (no absolute paths, links or ``..``) into a
  temporary folder that is renamed into place only when complete (:func:`unpack`).

The original IBM release (AEDAT 3.1 sessions with label files) sits behind a licence page and is fetched
by hand: ``eventtransact download dvs-gesture --ibm --root PATH`` prints what to fetch and where to put it.
"""

from __future__ import annotations

import hashlib
import http.client
import re
import shutil
import tarfile
import time
import urllib.error
import urllib.request
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Archive", "DownloadError", "api_url", "dvs_gesture_archives", "download_dvs_gesture", "fetch", "unpack"]

FOLDER = "DVSGesture"  # tonic's folder under root (its location_on_system)
IBM_PAGE = "https://research.ibm.com/interactive/dvsgesture/"
USER_AGENT = "eventtransact-download"
CHUNK = 1 << 20
#: An archive's size cap when it states none (bytes).
DEFAULT_MAX_BYTES = 4 << 30
#: tonic's archives are about 2.4 GB (train) and 0.7 GB (test); the caps leave room for a repacked copy.
TRAIN_MAX_BYTES, TEST_MAX_BYTES = 3_200_000_000, 1_000_000_000
#: The overall time a download may take, retries included (seconds): 3.1 GB at about 250 kB/s.
DEFAULT_DEADLINE_S = 4 * 3600.0
#: Free space kept on the disk beyond the download (bytes).
DISK_MARGIN = 256 << 20


class DownloadError(RuntimeError):
    """A download that did not give the published file."""


@dataclass(frozen=True)
class Archive:
    """One published archive: its file name, URL, md5 checksum, the folder it unpacks to and the most bytes
    a download of it may write."""

    filename: str
    url: str
    md5: str
    folder: str
    max_bytes: int = DEFAULT_MAX_BYTES


def api_url(url: str) -> str:
    """A figshare ``ndownloader`` URL -> the API endpoint serving the same file (other URLs unchanged)."""
    m = re.fullmatch(r"https?://(?:www\.)?figshare\.com/ndownloader/files/(\d+)/?", url)
    return f"https://api.figshare.com/v2/file/download/{m.group(1)}" if m else url


def dvs_gesture_archives(mirror: str | None = None) -> tuple[Archive, Archive]:
    """tonic's two DVSGesture archives (train, test), fetched via the figshare API or from ``mirror``
    (a base URL holding files of the same names)."""
    try:
        from tonic.datasets.dvsgesture import DVSGesture as T
    except ImportError as err:
        raise ImportError(
            "downloading DVS Gesture needs tonic (its archive URLs and checksums): "
            "pip install 'eventtransact[tonic]' (or pip install 'tonic>=1.4')"
        ) from err

    def url(original: str, filename: str) -> str:
        return f"{mirror.rstrip('/')}/{filename}" if mirror else api_url(original)

    return (
        Archive(T.train_filename, url(T.train_url, T.train_filename), T.train_md5, "ibmGestureTrain", TRAIN_MAX_BYTES),
        Archive(T.test_filename, url(T.test_url, T.test_filename), T.test_md5, "ibmGestureTest", TEST_MAX_BYTES),
    )


def md5sum(path: Path) -> str:
    """The hex MD5 of a file (as tonic's published checksums)."""
    h = hashlib.md5()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _refuse_page(url: str, status: int, headers, first: bytes) -> None:
    """Raise when the answer is a bot challenge or a web page instead of the archive."""
    kind = None
    if headers.get("x-amzn-waf-action") or status == 202:
        kind = f"a bot challenge (HTTP {status}, x-amzn-waf-action: {headers.get('x-amzn-waf-action', '-')})"
    elif "html" in (headers.get("Content-Type") or "").lower() or first.lstrip()[:15].lower().startswith((b"<!doctype", b"<html")):
        kind = f"a web page (HTTP {status}, Content-Type {headers.get('Content-Type', '-')})"
    if kind:
        raise DownloadError(
            f"{url} answered with {kind} instead of the archive. The host refuses this client; fetch the file "
            "in a browser (or from a mirror: --mirror BASE_URL) and place it as shown below, then run the command again"
        )


def _open(url: str, offset: int, timeout: float):
    headers = {"User-Agent": USER_AGENT, "Accept": "application/octet-stream"}
    if offset:
        headers["Range"] = f"bytes={offset}-"
    return urllib.request.urlopen(urllib.request.Request(url, headers=headers), timeout=timeout)


def _total(response, offset: int) -> int | None:
    rng = response.headers.get("Content-Range") or ""
    m = re.match(r"bytes \d+-\d+/(\d+)", rng)
    if m:
        return int(m.group(1))
    length = response.headers.get("Content-Length")
    return offset + int(length) if length and length.isdigit() else None


def _left(deadline: float, url: str, part: Path) -> float:
    """Seconds left before ``deadline`` (``time.monotonic``); a :class:`DownloadError` when none are."""
    left = deadline - time.monotonic()
    if left <= 0:
        got = part.stat().st_size if part.exists() else 0
        raise DownloadError(f"{url}: the download did not finish within its deadline; {part} keeps the {got} bytes "
                            "received, run the command again to resume (or give a faster --mirror)")
    return left


def check_free_space(folder: Path, need: int) -> None:
    """Raise :class:`DownloadError` unless ``folder``'s disk has ``need`` bytes free (and :data:`DISK_MARGIN`)."""
    free = shutil.disk_usage(folder).free
    if free < need + DISK_MARGIN:
        raise DownloadError(f"{folder}: {free / 1e9:.2f} GB free, the download needs {need / 1e9:.2f} GB "
                            f"(and {DISK_MARGIN >> 20} MiB to spare); free some space or choose another --root")


def _read(response, n: int, url: str, part: Path, deadline: float) -> bytes:
    """Up to ``n`` bytes of ``response``, as they arrive (``read1``), checking the deadline between reads."""
    _left(deadline, url, part)
    return response.read1(n)


def _transfer(url: str, part: Path, *, timeout: float, progress: bool, max_bytes: int = DEFAULT_MAX_BYTES,
              deadline: float | None = None) -> None:
    """Append the rest of ``url`` to ``part`` (resumed with a Range request when ``part`` has bytes): never more
    than ``max_bytes`` in all (or the length the server announces), never past ``deadline`` (``time.monotonic``)."""
    from tqdm.auto import tqdm

    deadline = time.monotonic() + DEFAULT_DEADLINE_S if deadline is None else deadline
    offset = part.stat().st_size if part.exists() else 0
    if offset > max_bytes:
        part.unlink()
        raise DownloadError(f"{part}: {offset} bytes, more than the {max_bytes} expected; removed it, run again")
    try:
        response = _open(url, offset, min(timeout, _left(deadline, url, part)))
    except urllib.error.HTTPError as err:
        if err.code == 416 and offset:  # the partial file already holds everything
            return
        _refuse_page(url, err.code, err.headers, b"")
        raise DownloadError(f"{url}: HTTP {err.code} {err.reason}") from None
    with response:
        status = response.status
        first = _read(response, 4096, url, part, deadline)
        _refuse_page(url, status, response.headers, first)
        if status == 200 and offset:
            print(f"{url}: the server does not resume (no HTTP Range); starting {part.name} again", flush=True)
            offset = 0
        elif status not in (200, 206):
            raise DownloadError(f"{url}: unexpected HTTP {status}")
        total = _total(response, offset)
        if total is not None and total > max_bytes:
            raise DownloadError(f"{url}: the server announces {total} bytes, more than the {max_bytes} expected of "
                                f"{part.name.removesuffix('.part')}; not downloaded (another file?)")
        limit = max_bytes if total is None else total
        check_free_space(part.parent, limit - offset)
        written = offset
        with open(part, "ab" if offset else "wb") as fh, tqdm(
            total=total, initial=offset, unit="B", unit_scale=True, unit_divisor=1024, desc=part.name.removesuffix(".part"),
            disable=not progress,
        ) as bar:
            chunk = first
            while chunk:
                if written + len(chunk) > limit:
                    fh.close()
                    part.unlink(missing_ok=True)
                    raise DownloadError(f"{url}: the server sent more than the {limit} bytes "
                                        f"{'it announced' if total is not None else 'expected'} of "
                                        f"{part.name.removesuffix('.part')}; stopped there and removed the partial file")
                fh.write(chunk)
                written += len(chunk)
                bar.update(len(chunk))
                chunk = _read(response, CHUNK, url, part, deadline)
    if total is not None and part.stat().st_size < total:
        raise ConnectionError(f"the connection closed after {part.stat().st_size} of {total} bytes")


def fetch(url: str, dest: Path, md5: str, *, retries: int = 3, timeout: float = 60.0, progress: bool = True,
          max_bytes: int = DEFAULT_MAX_BYTES, deadline_s: float = DEFAULT_DEADLINE_S) -> Path:
    """Download ``url`` to ``dest`` and check its md5; a partial ``dest.part`` is resumed (HTTP Range),
    an interrupted transfer retried ``retries`` times. A file already at ``dest`` with the right md5 is kept.
    At most ``max_bytes`` are written, within ``deadline_s`` seconds in all (retries included), and only when
    the disk has room for them (:func:`check_free_space`)."""
    deadline = time.monotonic() + deadline_s
    dest = Path(dest)
    dest.parent.mkdir(parents=True, exist_ok=True)
    if dest.is_file():
        if md5sum(dest) == md5:
            print(f"{dest}: present, md5 verified", flush=True)
            return dest
        print(f"{dest}: present but its md5 is not the published {md5}; downloading it again", flush=True)
        dest.unlink()
    part = dest.with_name(dest.name + ".part")
    if part.exists():
        print(f"{part}: resuming after {part.stat().st_size} bytes", flush=True)
    for attempt in range(retries + 1):
        try:
            _transfer(url, part, timeout=timeout, progress=progress, max_bytes=max_bytes, deadline=deadline)
            break
        except (ConnectionError, TimeoutError, urllib.error.URLError, http.client.IncompleteRead) as err:
            if attempt == retries:
                raise DownloadError(
                    f"{url}: {err}; {part} keeps the {part.stat().st_size if part.exists() else 0} bytes received, "
                    "run the command again to resume"
                ) from None
            print(f"{url}: {err}; resuming (attempt {attempt + 2} of {retries + 1})", flush=True)
            time.sleep(min(2.0**attempt, 10.0, max(0.0, deadline - time.monotonic())))
        except OSError as err:  # the disk: full, read-only
            raise DownloadError(f"{part}: cannot be written ({err.strerror or err})") from None
    got = md5sum(part)
    if got != md5:
        part.unlink()
        raise DownloadError(
            f"{url}: the downloaded {dest.name} has md5 {got}, the published checksum is {md5}; the file was "
            "removed (run the command again; if it repeats, the host serves another file)"
        )
    part.rename(dest)
    return dest


def unpack(archive: Path, into: Path, folder: str) -> Path:
    """Unpack ``archive`` (which holds ``folder/``) into ``into``; the folder appears only when complete."""
    target = into / folder
    tmp = into / f".{folder}.unpacking"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    try:
        with tarfile.open(archive) as tar:
            tar.extractall(tmp, filter="data")
    except (tarfile.TarError, OSError) as err:
        shutil.rmtree(tmp, ignore_errors=True)
        raise DownloadError(f"{archive}: cannot be unpacked ({err})") from None
    if not (tmp / folder).is_dir():
        found = sorted(p.name for p in tmp.iterdir())
        shutil.rmtree(tmp, ignore_errors=True)
        raise DownloadError(f"{archive}: expected a top folder {folder}/, found {found}")
    (tmp / folder).rename(target)
    shutil.rmtree(tmp, ignore_errors=True)
    return target


def _unpacked(target: Path) -> bool:
    return target.is_dir() and any(target.glob("user*/*.npy"))


def download_dvs_gesture(root: str | Path, *, mirror: str | None = None, keep_archives: bool = True,
                         progress: bool = True, retries: int = 3, deadline_s: float = DEFAULT_DEADLINE_S) -> Path:
    """Fetch, verify and unpack tonic's DVSGesture archives under ``root/DVSGesture``; returns that folder.
    Folders already unpacked are kept as they are. ``deadline_s``: the whole download's time limit."""
    deadline = time.monotonic() + deadline_s
    base = Path(root).expanduser() / FOLDER
    for archive in dvs_gesture_archives(mirror):
        target = base / archive.folder
        if _unpacked(target):
            print(f"{target}: already unpacked", flush=True)
            continue
        if target.exists():
            raise DownloadError(f"{target} exists but holds no userNN_<lighting>/<label>.npy files; remove it and run again")
        path = base / archive.filename
        try:
            fetch(archive.url, path, archive.md5, retries=retries, progress=progress, max_bytes=archive.max_bytes,
                  deadline_s=max(0.0, deadline - time.monotonic()))
        except DownloadError as err:
            raise DownloadError(f"{err}\n{by_hand(root, archive)}") from None
        unpack(path, base, archive.folder)
        print(f"{target}: unpacked", flush=True)
        if not keep_archives:
            path.unlink()
    return base


def by_hand(root: str | Path, archive: Archive) -> str:
    """How to place one archive fetched by hand."""
    base = Path(root).expanduser().absolute() / FOLDER
    return (f"By hand: download {archive.url} (or tonic's {archive.filename} from any mirror), check "
            f"`md5sum {archive.filename}` = {archive.md5}, save it as {base / archive.filename} and run this command "
            "again: it verifies and unpacks it.")


def ibm_instructions(root: str | Path) -> str:
    """What to fetch by hand for the original IBM release and where it goes."""
    base = Path(root).expanduser().absolute()
    return (
        f"The original IBM DVS128 Gesture release is published at {IBM_PAGE} (behind a licence form, so it is "
        "fetched in a browser): download DvsGesture.tar.gz and unpack it with\n"
        f"  tar -xzf DvsGesture.tar.gz -C {base}\n"
        f"so that {base / 'DvsGesture' / 'user01_fluorescent.aedat'} and its user01_fluorescent_labels.csv exist "
        "(with trials_to_train.txt and trials_to_test.txt beside them). Then train with\n"
        f"  eventtransact fit --config configs/dvs_gesture_11.yaml --data.root {base} --data.layout ibm"
    )
