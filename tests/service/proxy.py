"""A TCP proxy in front of a database, for the tests of a store that goes away."""

from __future__ import annotations

import socket
import threading

from tests.service.servers import free_port


class Proxy:
    """Forwards 127.0.0.1:`port` to `target`; `drop` cuts every connection and refuses new
    ones until `restore`; `stall` keeps every connection open, and accepts new ones, but
    forwards nothing until `resume` (a database that accepts and never answers)."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.port = free_port()
        self._open: list[socket.socket] = []
        self._lock = threading.Lock()
        self._listener: socket.socket | None = None
        self._flowing = threading.Event()
        self._flowing.set()
        self.restore()

    def stall(self) -> None:
        """Forward nothing more, in either direction, until `resume`."""
        self._flowing.clear()

    def resume(self) -> None:
        """Forward again what was held."""
        self._flowing.set()

    def restore(self) -> None:
        """Listen and forward again."""
        listener = socket.create_server(("127.0.0.1", self.port), reuse_port=False)
        self._listener = listener
        threading.Thread(target=self._accept, args=(listener,), daemon=True).start()

    def drop(self) -> None:
        """Close the listener and every forwarded connection: the database is gone."""
        with self._lock:
            assert self._listener is not None
            try:  # wakes the thread blocked in accept (a plain close does not, on Linux)
                self._listener.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            self._listener.close()
            self._listener = None
            for s in self._open:
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
                s.close()
            self._open.clear()

    def close(self) -> None:
        if self._listener is not None:
            self.drop()

    def _accept(self, listener: socket.socket) -> None:
        while True:
            try:
                client, _ = listener.accept()
            except OSError:
                return  # dropped
            upstream = socket.create_connection(self.target)
            with self._lock:
                self._open += [client, upstream]
            for a, b in ((client, upstream), (upstream, client)):
                threading.Thread(target=self._pipe, args=(a, b), daemon=True).start()

    def _pipe(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while data := src.recv(65536):
                self._flowing.wait()
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.shutdown(socket.SHUT_RDWR)
                except OSError:
                    pass
