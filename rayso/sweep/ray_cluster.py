"""The sweep's Ray: join the cluster at ``--address`` / ``$RAY_ADDRESS`` (checked reachable first,
a refusal named in one line), or start a local Ray with the dashboard on loopback; print its URL."""

from __future__ import annotations

import os
import socket

import ray

from rayso.sweep.config import SweepPlan


def address_source(address: str | None) -> tuple[str | None, str]:
    """The cluster to join and where it was named: ``--address``, else ``$RAY_ADDRESS``, else none."""
    if address:
        return address, "--address"
    if os.environ.get("RAY_ADDRESS"):
        return os.environ["RAY_ADDRESS"], "RAY_ADDRESS"
    return None, ""


def check_reachable(address: str, source: str, timeout: float) -> None:
    """``ValueError`` naming the address unless a TCP connection to it opens within ``timeout``
    (``auto`` is left to ``ray.init``, which fails fast on its own)."""
    if address in ("auto", "local"):
        return
    hostport = address.split("://", 1)[-1].rstrip("/")
    host, sep, port = hostport.rpartition(":")
    if not sep or not port.isdigit():
        raise ValueError(f"Ray address `{address}` (from {source}) is not host:port")
    try:
        socket.create_connection((host or "127.0.0.1", int(port)), timeout=timeout).close()
    except OSError as err:
        raise ValueError(f"Ray cluster `{address}` (from {source}) is unreachable: {err}") from None


def _free_port(host: str, preferred: int) -> int:
    """``preferred`` if nothing listens there, else a free port the OS picks."""
    for port in (preferred, 0):
        with socket.socket() as s:
            try:
                s.bind((host, port))
                return s.getsockname()[1]
            except OSError:
                continue
    return preferred


def start_ray(p: SweepPlan, address: str | None, source: str) -> str | None:
    """Connect to ``address`` or start a local Ray with the dashboard on loopback; the URL."""
    settings = p.config.ray
    if ray.is_initialized():
        ray.shutdown()
    if address:
        check_reachable(address, source, settings.connect_timeout_s)
        try:
            ctx = ray.init(address=address, log_to_driver=False)
        except (ConnectionError, RuntimeError) as err:
            hint = (
                ""
                if os.environ.get("RAY_AUTH_MODE") == "token"
                else (
                    " (a cluster with token authentication needs RAY_AUTH_MODE=token and its token in "
                    "RAY_AUTH_TOKEN or ~/.ray/auth_token)"
                )
            )
            raise ValueError(
                f"Ray cluster `{address}` (from {source}) refused the connection: "
                f"{str(err).splitlines()[0] if str(err) else type(err).__name__}{hint}"
            ) from None
        print(f"Ray: connected to the cluster at {address} (from {source})", flush=True)
    else:
        port = _free_port(settings.dashboard_host, settings.dashboard_port)
        ctx = ray.init(
            address="local",
            num_cpus=settings.num_cpus,
            include_dashboard=True,
            dashboard_host=settings.dashboard_host,
            dashboard_port=port,
            log_to_driver=False,
        )
    url = getattr(ctx, "dashboard_url", None)
    url = f"http://{url}" if url and not url.startswith("http") else url
    print(f"Ray dashboard: {url or '(not running)'}", flush=True)
    if url and not address:
        # Ray 2.60 starts local clusters with token authentication: API clients send the token.
        print(f'  API check: curl -H "Authorization: Bearer $(ray get-auth-token)" {url}/api/version', flush=True)
    return url
