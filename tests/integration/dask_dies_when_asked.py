"""A ``dask worker --preload``: the worker dies (SIGKILL) when asked for a run's row.

The event order it forces is the one a cluster that loses its workers hits
only by chance: the run has finished on the worker, the scheduler has told
the client so (the future is done), and the worker dies before the row has
left it. The job (the key ending in ``-job``) is handed out as usual, so
the worker can run the sweep's runs until the first row is asked for.
"""
from __future__ import annotations

import os
import signal


def dask_setup(worker) -> None:
    serve = worker.handlers["get_data"]

    async def get_data(comm, keys, *args, **kwargs):
        if any(not str(key).endswith("-job") for key in keys):
            os.kill(os.getpid(), signal.SIGKILL)
        return await serve(comm, keys, *args, **kwargs)

    worker.handlers["get_data"] = get_data
