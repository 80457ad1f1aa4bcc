"""Test-wide settings: the course runs offline, so its tests do too.

Every test (unit tests and notebook cells run by nbval alike) gets the hub variables that keep the
text encoder offline, and the unit tests get a socket guard that refuses any connection that is not
to loopback.
"""
import os
import socket

import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")
os.environ.setdefault("TRANSFORMERS_OFFLINE", "1")
os.environ.setdefault("TT_PROFILE", "ci")
os.environ.setdefault("MPLBACKEND", "Agg")

_LOOPBACK_HOSTS = {"localhost", "::1", "0.0.0.0", ""}


def _is_loopback(address) -> bool:
    if isinstance(address, (str, bytes)):  # a Unix socket path is local
        return True
    host = address[0] if isinstance(address, tuple) and address else address
    if isinstance(host, bytes):
        host = host.decode()
    return host in _LOOPBACK_HOSTS or str(host).startswith("127.")


class NetworkRefused(RuntimeError):
    """The tests tried to reach the network."""


@pytest.fixture(autouse=True)
def no_network(monkeypatch):
    """Refuse every socket connection that is not to loopback (tests run offline)."""
    real_connect, real_connect_ex = socket.socket.connect, socket.socket.connect_ex

    def guarded_connect(sock, address):
        if sock.family in (socket.AF_INET, socket.AF_INET6) and not _is_loopback(address):
            raise NetworkRefused(f"tests run offline: refused a connection to {address!r}")
        return real_connect(sock, address)

    def guarded_connect_ex(sock, address):
        if sock.family in (socket.AF_INET, socket.AF_INET6) and not _is_loopback(address):
            raise NetworkRefused(f"tests run offline: refused a connection to {address!r}")
        return real_connect_ex(sock, address)

    monkeypatch.setattr(socket.socket, "connect", guarded_connect)
    monkeypatch.setattr(socket.socket, "connect_ex", guarded_connect_ex)
    yield


@pytest.fixture
def one_torch_thread():
    """Tiny models run fastest on one thread, and far faster when other jobs share the cores.

    Test files that train or run small networks use it with
    ``pytestmark = pytest.mark.usefixtures("one_torch_thread")``.
    """
    import torch

    old = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(old)


@pytest.fixture
def yaw_controls(monkeypatch):
    """``yaw_controls({"video-vlg": "chunk", ...})`` makes the active profile's policy.yaw_control
    that mapping (None: no entries) for the rest of the test."""
    from ttlib import config

    real = config.profile_dict

    def choose(mapping):
        def profile_dict(name=None):
            prof = real(name)
            prof["policy"]["yaw_control"] = mapping
            return prof
        monkeypatch.setattr(config, "profile_dict", profile_dict)

    return choose
