"""The monitor's bounds: viewers, idle connections, threads, and the Host header.

Once, 1200 idle connections made 1211 threads, 84 of 200 viewers got no byte in 8 s, and
any Host was served (a page of another site could read /api/games by DNS rebinding).
Real sockets on 127.0.0.1 only, every loop bounded, every socket closed.
"""

from __future__ import annotations

import re
import socket
import subprocess
import threading
import time
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager, suppress
from pathlib import Path
from typing import Any

import pytest
from process_cases import expected_trace, wait_for
from synthetic import synthetic_game

from chaincatch.deploy.processes import chaincatch_argv
from chaincatch.monitor.server import SPARE_CONNECTIONS, MonitorServer, Viewers, host_name
from chaincatch.monitor.sse_client import EventStream

pytestmark = pytest.mark.timeout(120)

IDLE = 500  # connections that send nothing


def request(port: int, host: str | None, path: str = "/api/games") -> str:
    """The status line of a GET with this Host header (None: no Host at all)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        head = f"GET {path} HTTP/1.1\r\n" + (f"Host: {host}\r\n" if host is not None else "")
        sock.sendall((head + "\r\n").encode())
        answer = sock.makefile("rb").read()
    return answer.split(b"\r\n", 1)[0].decode()


@pytest.mark.parametrize(
    ("host", "status"),
    [
        ("127.0.0.1:{port}", 200),
        ("localhost:{port}", 200),
        ("LocalHost", 200),
        ("[::1]:{port}", 200),
        ("192.0.2.7:{port}", 200),  # an address: DNS rebinding needs a name
        ("monitor.lan:{port}", 200),  # given with --allow-host
        ("evil.example:{port}", 403),
        ("evil.example", 403),
        ("127.0.0.1.evil.example", 403),
        ("localhost.evil.example:{port}", 403),
        ("", 403),
        (None, 403),
    ],
)
def test_only_requests_for_this_monitor_by_name_are_served(host: str | None, status: int) -> None:
    with MonitorServer(viewers=Viewers(allowed_hosts=("monitor.lan",))) as server:
        line = request(server.port, None if host is None else host.format(port=server.port))
        assert f" {status} " in line, line
        if status == 403:  # the event stream too
            shown = None if host is None else host.format(port=server.port)
            assert " 403 " in request(server.port, shown, "/events")


def test_host_names_lose_their_port_and_case() -> None:
    assert host_name("LOCALHOST:8080") == "localhost"
    assert host_name("[::1]:80") == "::1"
    assert host_name("example.com.") == "example.com"
    assert host_name("::1") == "::1"


def test_one_viewer_beyond_the_limit_is_answered_503_and_a_freed_place_is_taken() -> None:
    with MonitorServer(viewers=Viewers(max_viewers=2)) as server, ExitStack() as streams:
        first = streams.enter_context(EventStream(server.url + "events"))
        streams.enter_context(EventStream(server.url + "events"))
        wait_for(lambda: server.hub.viewers == 2, "two viewers")
        third = EventStream(server.url + "events")
        with pytest.raises(ConnectionError, match="503"):
            third.__enter__()
        third.__exit__()
        first.__exit__()
        frames = iter(synthetic_game(agents=4, width=20, height=20, steps=1000, catch_every=50))

        def gone() -> bool:  # the monitor learns of it when it next writes
            server.hub.publish(next(frames))
            return len(server.streams) == 1

        wait_for(gone, "the first viewer to go")
        with EventStream(server.url + "events") as again:
            assert next(again.events())[0] == "games"


def test_a_connection_that_sends_nothing_is_closed() -> None:
    with MonitorServer(viewers=Viewers(idle_timeout=0.3)) as server:
        for sent in (b"", b"GET / HTTP/1.1\r\n"):  # nothing, and a request never finished
            with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
                sock.sendall(sent)
                assert sock.recv(100) == b""  # closed by the monitor, long before 10 s
        wait_for(lambda: server.connections == 0, "the idle connections to be released")


def test_a_request_sent_a_byte_at_a_time_must_still_be_whole_within_the_idle_timeout() -> None:
    """Slowloris: one byte every 0.1 s never waits 0.5 s for a read, but the whole request
    head is due 0.5 s after the connection came; the monitor closes it then, and frees
    its slot."""
    head = b"GET /api/games HTTP/1.1\r\nHost: 127.0.0.1\r\n" + b"X-Slow: " + b"a" * 200
    with MonitorServer(viewers=Viewers(idle_timeout=0.5)) as server:
        with socket.create_connection(("127.0.0.1", server.port), timeout=10) as sock:
            started = time.monotonic()
            closed_after = None
            for byte in head:  # 240 bytes: 24 s, if the monitor let it go on
                try:
                    sock.sendall(bytes([byte]))
                except OSError:  # reset: the monitor closed it
                    closed_after = time.monotonic() - started
                    break
                sock.settimeout(0.1)
                with suppress(TimeoutError):
                    if sock.recv(100) == b"":
                        closed_after = time.monotonic() - started
                        break
            assert closed_after is not None, "a slow request kept its connection for 24 s"
            assert closed_after < 3.0, f"closed only after {closed_after:.1f} s"
        wait_for(lambda: server.connections == 0, "the slow connection's slot to be released")
        assert " 200 " in request(server.port, "127.0.0.1")  # and the monitor serves on


@contextmanager
def idle_connections(port: int, count: int) -> Iterator[list[socket.socket]]:
    """`count` connections to 127.0.0.1:`port` that send nothing; all closed on exit."""
    opened: list[socket.socket] = []
    try:
        for _ in range(count):
            with suppress(OSError):  # a full backlog may refuse one: that is fine too
                opened.append(socket.create_connection(("127.0.0.1", port), timeout=10))
        yield opened
    finally:
        for sock in opened:
            sock.close()


def test_500_idle_connections_neither_slow_the_first_viewers_nor_grow_the_threads() -> None:
    game = list(synthetic_game(agents=10, width=30, height=30, steps=300, catch_every=10))
    steps = game[1:-1]
    seen: list[list[dict[str, Any]]] = [[], [], []]
    with MonitorServer(max_rate=1000.0) as server, ExitStack() as stack:
        streams = [stack.enter_context(EventStream(server.url + "events")) for _ in seen]
        wait_for(lambda: server.hub.viewers == len(streams), "the first viewers")
        readers = [
            threading.Thread(target=read_steps, args=(stream, got), daemon=True)
            for stream, got in zip(streams, seen, strict=True)
        ]
        for reader in readers:
            reader.start()
        base = threading.active_count()  # the server's, the viewers' and their readers' threads
        peak = [base]
        with idle_connections(server.port, IDLE) as idle:
            peak.append(threading.active_count())
            for frame in game:  # the game goes on while 500 connections hang
                server.hub.publish(frame)
                peak.append(threading.active_count())
                time.sleep(0.002)
            for reader in readers:
                reader.join(timeout=30)
            assert len(idle) >= IDLE - 10, f"only {len(idle)} connections opened"
            turned_away = sum(1 for sock in idle if turned_away_at_once(sock))
    # each viewer read its 300 cycles while 500 connections hung: few folded, none lost
    for got in seen:
        assert got and got[-1]["step"] == steps[-1]["step"]
        assert sum(f.get("skipped", 0) for f in got) + len(got) == len(steps)
        assert [c for f in got for c in f["catches"]] == [c for s in steps for c in s["catches"]]
    # one thread per admitted connection, and no more connections than the limit
    assert max(peak) - base <= 64 + SPARE_CONNECTIONS - len(seen), max(peak) - base
    assert turned_away >= len(idle) - (64 + SPARE_CONNECTIONS)


def read_steps(stream: EventStream, got: list[dict[str, Any]]) -> None:
    for kind, frame in stream.events():
        if kind == "step":
            got.append(frame)
        elif kind == "result":
            return


def turned_away_at_once(sock: socket.socket) -> bool:
    """Whether the monitor answered this idle connection 503 or closed it unasked."""
    sock.setblocking(False)
    try:
        data = sock.recv(200)
    except BlockingIOError:
        return False  # still open: one of the admitted, waiting for its idle timeout
    except OSError:
        return True
    return data == b"" or data.startswith(b"HTTP/1.0 503")


@pytest.mark.process
def test_the_replay_command_stays_bounded_under_500_idle_connections(tmp_path: Path) -> None:
    """The real `chaincatch replay`: its threads stay under the limit, the idle connections
    are closed after --idle-timeout, and then the page and the trace are served."""
    trace = expected_trace(tmp_path, "--agents", "5", "--max-steps", "80", "--quiet")
    proc = subprocess.Popen(
        chaincatch_argv("replay", str(trace), "--max-viewers", "8", "--idle-timeout", "1"),
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    try:
        assert proc.stdout is not None
        match = re.search(r"http://127\.0\.0\.1:(\d+)/", proc.stdout.readline())
        assert match, "no URL printed"
        port = int(match.group(1))
        with idle_connections(port, IDLE) as idle:
            threads = [process_threads(proc.pid)]
            assert len(idle) >= IDLE - 10
            wait_for(lambda: all(closed(s) for s in idle), "the monitor to close them", 20)
            threads.append(process_threads(proc.pid))
        assert max(threads) <= 8 + SPARE_CONNECTIONS + 6, threads
        assert " 200 " in request(port, f"127.0.0.1:{port}", "/api/replay")
    finally:
        proc.terminate()
        proc.communicate(timeout=20)
    assert proc.returncode == 0


def process_threads(pid: int) -> int:
    status = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"^Threads:\s+(\d+)", status, re.M).group(1))  # type: ignore[union-attr]


def closed(sock: socket.socket) -> bool:
    sock.setblocking(False)
    try:
        sock.recv(200)  # b"" (closed), or a 503 before the close
    except BlockingIOError:
        return False
    except OSError:
        pass  # reset: closed too
    return True
