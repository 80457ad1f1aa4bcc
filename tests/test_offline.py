import socket

import pytest

from conftest import NetworkRefused


def test_outside_connections_are_refused():
    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        with pytest.raises(NetworkRefused):
            s.connect(("93.184.216.34", 80))
        with pytest.raises(NetworkRefused):
            s.connect_ex(("10.0.0.1", 80))
    finally:
        s.close()


def test_loopback_is_allowed():
    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    client = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    try:
        client.connect(server.getsockname())
        conn, _ = server.accept()
        conn.sendall(b"ok")
        assert client.recv(2) == b"ok"
        conn.close()
    finally:
        client.close()
        server.close()
