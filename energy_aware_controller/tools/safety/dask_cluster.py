"""The Dask cluster a campaign runs on: an existing scheduler or a local cluster on the loopback."""
from __future__ import annotations

import logging
import math
import os

from .campaign_errors import CampaignError

DEFAULT_CONNECT_TIMEOUT_S = 30.0


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _check_address(address: str) -> None:
    """Raises CampaignError unless ``address`` reads as a Dask scheduler address
    (``tcp://HOST:PORT``, ``tls://HOST:PORT``; ``HOST:PORT`` means tcp)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, location = parse_address(address)
        if scheme in ("tcp", "tls"):
            host, _ = parse_host_port(location)
            if not host:
                raise ValueError("no host")
    except (ValueError, TypeError) as exc:
        raise CampaignError(f"{address!r} is not a Dask scheduler address (tcp://HOST:PORT): {exc}") from None


class Cluster:
    """A ``distributed.Client`` on an existing scheduler (``address``) or on a
    :class:`distributed.LocalCluster` of ``workers`` single-threaded processes on the
    loopback; a context manager that closes what it opened.

    Raises (on entering):
        CampaignError: the scheduler cannot be reached, or has no worker, within
            ``connect_timeout_s``; ``workers`` < 1.
    """

    def __init__(self, address: str | None = None, workers: int | None = None,
                 connect_timeout_s: float = DEFAULT_CONNECT_TIMEOUT_S):
        import dask

        self.address = address or dask.config.get("scheduler-address", None)
        if address is None and self.address and workers is not None:
            raise CampaignError(f"--workers sizes a local cluster, but DASK_SCHEDULER_ADDRESS (Dask's "
                                f"scheduler-address) names the cluster at {self.address}: give one of them")
        self.workers = workers
        self.connect_timeout_s = connect_timeout_s
        self.client = None
        self._cluster = None
        if self.address is None and workers is not None and not (isinstance(workers, int) and workers >= 1):
            raise CampaignError(f"--workers must be a whole number >= 1, got {workers!r}")
        if not (math.isfinite(connect_timeout_s) and connect_timeout_s > 0.0):
            raise CampaignError(f"--connect-timeout must be > 0 s, got {connect_timeout_s!r}")

    @property
    def description(self) -> str:
        if self.address:
            return f"the Dask cluster at {self.address}"
        return f"a local Dask cluster of {self.workers or _cores()} worker processes"

    def __enter__(self) -> "Cluster":
        from distributed import Client, LocalCluster

        if self.address:
            _check_address(self.address)
            try:
                self.client = Client(self.address, timeout=self.connect_timeout_s, set_as_default=False)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise CampaignError(f"cannot reach the Dask scheduler at {self.address!r} within "
                                    f"{self.connect_timeout_s:g} s: {exc}") from None
            try:
                self.client.wait_for_workers(1, timeout=self.connect_timeout_s)
            except (TimeoutError, OSError) as exc:
                self.client.close()
                raise CampaignError(f"the Dask scheduler at {self.address} has no worker after "
                                    f"{self.connect_timeout_s:g} s (start one: dask worker {self.address}): "
                                    f"{exc}") from None
        else:
            self._cluster = LocalCluster(n_workers=self.workers or _cores(), threads_per_worker=1, processes=True,
                                         host="127.0.0.1", dashboard_address="127.0.0.1:0",
                                         silence_logs=logging.ERROR)
            self.client = Client(self._cluster, set_as_default=False)
        return self

    def __exit__(self, *exc) -> None:
        if self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
