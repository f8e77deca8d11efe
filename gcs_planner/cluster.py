"""Dask distributed clusters (SPEC §9), shared by the experiment runner and the service: the
scheduler's address as users write it, and ``distributed`` imported only when a cluster is used
(the ``cluster`` extra; nothing else of the library needs it)."""

from __future__ import annotations

import re
from types import ModuleType

from gcs_planner.errors import ClusterError

#: ``[dask://|tcp://|tls://]HOST:PORT``; HOST a name, an IPv4 address or a bracketed IPv6 one
_ADDRESS = re.compile(r"^(?:(?P<scheme>dask|tcp|tls)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[^:/\s]+)"
                      r":(?P<port>\d{1,5})/?$")


def scheduler_address(text: str) -> str:
    """``HOST:PORT``, ``dask://HOST:PORT`` or ``tcp://HOST:PORT`` (``tls://`` kept) -> the
    address ``distributed.Client`` takes (``tcp://HOST:PORT``)."""
    match = _ADDRESS.match(text.strip())
    if match is None or not 0 < int(match["port"]) < 65536:
        raise ClusterError(f"not a Dask scheduler address: {text!r} (give HOST:PORT or "
                           "dask://HOST:PORT)")
    scheme = "tls" if match["scheme"] == "tls" else "tcp"
    return f"{scheme}://{match['host']}:{int(match['port'])}"


def import_distributed() -> ModuleType:
    """The ``distributed`` package, or a ClusterError that says how to install it."""
    try:
        import distributed
    except ImportError as exc:
        raise ClusterError(f"a Dask cluster needs the cluster extra ({exc}): pip install "
                           "'gcs-planner[cluster]'") from None
    return distributed


def connect(address: str, *, timeout_s: float = 30.0, asynchronous: bool = False) -> object:
    """A ``distributed.Client`` of the scheduler at ``address`` (any form
    :func:`scheduler_address` takes); awaitable when ``asynchronous``. An unreachable scheduler
    is a ClusterError (for the synchronous client; the asynchronous one raises when awaited,
    see :func:`cluster_error`)."""
    distributed = import_distributed()
    target = scheduler_address(address)
    try:
        return distributed.Client(target, timeout=timeout_s, asynchronous=asynchronous,
                                  set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise cluster_error(target, exc) from None


def cluster_error(address: str, exc: BaseException) -> ClusterError:
    """The ClusterError of a failure to reach or use the scheduler at ``address``."""
    return ClusterError(f"cannot reach the Dask scheduler at {address}: "
                        f"{type(exc).__name__}: {exc}")
