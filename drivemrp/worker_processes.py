"""Where worker processes come from: a forkserver with its modules preloaded where the platform has one, else
spawn. Never fork: a parent that holds JAX's threads would hand its children their locks."""

from __future__ import annotations

import multiprocessing
from typing import Sequence


def worker_context(preload: Sequence[str]):
    """The multiprocessing context for workers that start with ``preload`` (module names) imported."""
    if "forkserver" in multiprocessing.get_all_start_methods():
        context = multiprocessing.get_context("forkserver")
        # Only these modules: the default would re-import the caller's __main__.
        context.set_forkserver_preload(list(preload))
        return context
    return multiprocessing.get_context("spawn")


def start_worker_server(preload: Sequence[str]) -> None:
    """Start the forkserver now (where there is one), so that its preload imports run on another core while this
    process does its own start-up work; a pool made later forks its workers at once."""
    context = worker_context(preload)
    if context.get_start_method() == "forkserver":
        from multiprocessing import forkserver

        forkserver.ensure_running()
