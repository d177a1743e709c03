"""The kill tests' own redis-server is their own: a port another process took between
``free_port`` and the start is not mistaken for it."""

from __future__ import annotations

import socket

import pytest
import redis

from tests.e2e.redis_server import RedisServer


def _pid(server: RedisServer) -> int:
    client = redis.Redis(host="127.0.0.1", port=server.port)
    try:
        return client.info("server")["process_id"]
    finally:
        client.close()


def test_a_port_taken_meanwhile_moves_the_first_start_and_fails_a_restart(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        busy = taken.getsockname()[1]

        server = RedisServer(tmp_path / "moved")
        server.port = busy  # as if another process bound it after free_port
        server.start()
        try:
            assert server.port != busy
            assert _pid(server) == server.proc.pid
        finally:
            server.stop()

        fixed = RedisServer(tmp_path / "fixed", port=busy)
        with pytest.raises(RuntimeError, match=f"port {busy}"):
            fixed.start()
        assert fixed.proc is None


def test_another_redis_on_the_port_is_not_taken_for_its_own(tmp_path):
    other = RedisServer(tmp_path / "other").start()
    try:
        mine = RedisServer(tmp_path / "mine", port=other.port)
        with pytest.raises(RuntimeError):
            mine.start()
        assert _pid(other) == other.proc.pid  # the other one still serves
    finally:
        other.stop()
