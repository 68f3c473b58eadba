"""BLAS thread pinning for the small linear algebra of the core."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator


@contextmanager
def single_blas_thread() -> Iterator[dict]:
    """Limit BLAS to one thread inside the block (threadpoolctl); yields the pools' info for reporting."""
    from threadpoolctl import threadpool_info, threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield {"blas": [(p.get("internal_api"), p.get("num_threads")) for p in threadpool_info()
                        if p.get("user_api") == "blas"]}


def blas_report() -> list[dict]:
    from threadpoolctl import threadpool_info

    return [{k: p.get(k) for k in ("internal_api", "num_threads", "version", "architecture")}
            for p in threadpool_info() if p.get("user_api") == "blas"]
