"""store.redis_client: the one place Redis clients are made (password and TLS from the URL)."""

from __future__ import annotations

import pytest

from store import redis_client


def test_a_url_that_is_not_redis_is_refused_without_its_password():
    with pytest.raises(ValueError, match="redis://, rediss://") as caught:
        redis_client("http://:secret@cache:6379/0")
    assert "secret" not in str(caught.value)


def test_a_ca_file_that_is_missing_is_named(tmp_path):
    missing = tmp_path / "ca.pem"
    with pytest.raises(ValueError, match="REDIS_CA_CERT names .*ca.pem"):
        redis_client("rediss://cache:6379/0", ca_cert=str(missing))


def test_rediss_takes_the_ca_and_redis_ignores_it(tmp_path):
    ca = tmp_path / "ca.pem"
    ca.write_text("-----BEGIN CERTIFICATE-----\n")
    tls = redis_client("rediss://:pw@cache:6380/0", ca_cert=str(ca))
    assert tls.connection_pool.connection_kwargs["ssl_ca_certs"] == str(ca)
    assert tls.connection_pool.connection_kwargs["password"] == "pw"
    plain = redis_client("redis://cache:6379/0", ca_cert=str(ca))
    assert "ssl_ca_certs" not in plain.connection_pool.connection_kwargs
