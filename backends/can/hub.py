"""A socketcand-compatible CAN hub on the loopback interface: the emulator's bus between processes.

python-can's ``socketcand`` interface speaks socketcand's ASCII protocol over TCP; this
hub implements the part of it that interface uses — ``< hi >`` on connect, ``< open
CHANNEL >`` and ``< rawmode >`` answered with ``< ok >``, then ``< send ID LEN B0 B1 .. >``
from a client becomes ``< frame ID SECONDS.MICROS DATAHEX >`` to every *other* client on
the same channel — so the emulator and the executive, each in its own process, share a
bus as two nodes do (round trip ~0.3 ms here). It binds 127.0.0.1 only: the machine's
valves are never reachable from the network.
"""

from __future__ import annotations

import socket
import socketserver
import threading
import time

DEFAULT_PORT = 29536  # socketcand's own default
LOOPBACK = ("127.0.0.1", "::1", "localhost")


class _Client(socketserver.BaseRequestHandler):
    server: "_Server"

    def setup(self) -> None:
        self.channel: str | None = None
        self.lock = threading.Lock()
        self.held: list[str] | None = None  # frames kept back just after "< ok >" (see _command's rawmode)
        self.request.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)

    def write(self, text: str) -> None:
        with self.lock:
            self.request.sendall(text.encode("ascii"))

    def relay(self, frame: str) -> None:
        """A frame from another client: sent now, or kept back while the client is still taking its "< ok >"."""
        with self.lock:
            if self.held is not None:
                self.held.append(frame)
                return
        self.write(frame)

    def release(self) -> None:
        """Send the frames kept back, and the rest as they come (on the join timer's thread: a client that has left
        meanwhile gets nothing, and its handler ends on its own)."""
        with self.lock:
            held, self.held = self.held or [], None
            if held:
                try:
                    self.request.sendall("".join(held).encode("ascii"))
                except OSError:
                    pass

    def handle(self) -> None:
        self.write("< hi >")
        buffer = ""
        try:
            while True:
                chunk = self.request.recv(65536)
                if not chunk:
                    return
                buffer += chunk.decode("ascii", errors="replace")
                while True:
                    start, end = buffer.find("<"), buffer.find(">")
                    if start < 0 or end < 0:
                        break
                    self._command(buffer[start + 1:end].split())
                    buffer = buffer[end + 1:]
        except OSError:
            return
        finally:
            self.server.leave(self)

    def _command(self, words: list[str]) -> None:
        if not words:
            return
        if words[0] == "open" and len(words) == 2:
            self.channel = words[1]
            self.write("< ok >")
        elif words[0] == "rawmode":
            self.write("< ok >")
            # python-can's socketcand client reads its "< ok >" with one recv() and compares it whole: frames
            # written right behind it land in the same read on a loaded host, and the client refuses the bus
            # (CanError "Expected '< ok >' got: '< ok >< frame ...'"). So the bus's frames from now on are kept
            # back a moment and then sent, none lost.
            with self.lock:
                self.held = []
            self.server.join(self)
            timer = threading.Timer(JOIN_DELAY_S, self.release)
            timer.daemon = True
            timer.start()
        elif words[0] == "send" and len(words) >= 3 and self.channel is not None:
            try:
                frame_id, length = words[1], int(words[2], 16)
                data = "".join(f"{int(b, 16):02X}" for b in words[3:3 + length])
            except ValueError:
                return
            now = time.time()
            self.server.broadcast(self, f"< frame {frame_id} {int(now)}.{int(now % 1 * 1e6):06d} {data} >")


#: how long after answering ``< rawmode >`` the frames for a client are kept back [s]
JOIN_DELAY_S = 0.2


class _Server(socketserver.ThreadingTCPServer):
    daemon_threads = True
    allow_reuse_address = True

    def __init__(self, address: tuple[str, int]):
        super().__init__(address, _Client)
        self._clients: list[_Client] = []
        self._lock = threading.Lock()

    def join(self, client: _Client) -> None:
        with self._lock:
            self._clients.append(client)

    def leave(self, client: _Client) -> None:
        with self._lock:
            if client in self._clients:
                self._clients.remove(client)

    def broadcast(self, sender: _Client, text: str) -> None:
        with self._lock:
            others = [c for c in self._clients if c is not sender and c.channel == sender.channel]
        for client in others:
            try:
                client.relay(text)
            except OSError:
                self.leave(client)


class SocketcandHub:
    """The hub, served from a daemon thread; ``port=0`` picks a free one."""

    def __init__(self, host: str = "127.0.0.1", port: int = DEFAULT_PORT):
        if host not in LOOPBACK:
            raise ValueError(f"the CAN hub binds the loopback interface only, not {host!r}")
        self._server = _Server((host, port))
        self.host, self.port = self._server.server_address[:2]
        self._thread = threading.Thread(target=self._server.serve_forever, name="earthcut-can-hub", daemon=True)

    def start(self) -> "SocketcandHub":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._server.shutdown()
        self._server.server_close()
