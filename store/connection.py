"""Every Redis client of the service and its workers is made here, so that a URL's password and TLS
(``rediss://``, with ``REDIS_CA_CERT``) are handled the same way by all of them."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import redis

from .config import get_settings


def redis_client(url: str, ca_cert: str | None = None, **options: Any) -> redis.Redis:
    """A client of the Redis at ``url``.

    Parameters
    ----------
    url : ``redis://[:password@]host:port/db``, or ``rediss://`` for TLS; a password in the URL
        is sent with AUTH (``redis://user:password@...`` for an ACL user); a URL without one takes
        the setting ``REDIS_PASSWORD`` when it is set
    ca_cert : the PEM file of the CA that signed a TLS server's certificate (default the setting
        ``REDIS_CA_CERT``; unset: the system's CAs); ignored for ``redis://``
    **options : passed to :meth:`redis.Redis.from_url` (timeouts, health checks)

    Returns
    -------
    redis.Redis
        A client that connects on first use.

    Raises
    ------
    ValueError
        When the URL's scheme is not Redis's, or the CA file named does not exist.
    """
    scheme = url.split("://", 1)[0] if "://" in url else ""
    if scheme not in ("redis", "rediss", "unix"):
        raise ValueError(
            f"a Redis URL starts redis://, rediss:// (TLS) or unix://, not {url.split('@')[-1]!r}"
        )
    if scheme == "rediss":
        ca_cert = ca_cert if ca_cert is not None else get_settings().redis_ca_cert
        if ca_cert:
            if not Path(ca_cert).is_file():
                raise ValueError(f"REDIS_CA_CERT names {ca_cert!r}, which is not a file")
            options.setdefault("ssl_ca_certs", ca_cert)
    password = get_settings().redis_password
    if password is not None and scheme != "unix" and "@" not in url.split("://", 1)[1].split("/", 1)[0]:
        options.setdefault("password", password.get_secret_value())
    return redis.Redis.from_url(url, **options)
