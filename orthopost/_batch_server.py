"""The batch's fork server: what it loads before it forks the local pool's workers.

:func:`orthopost.batch.start_workers` starts multiprocessing's fork server with this
module as its one preload (``set_forkserver_preload``): the server imports it before it
forks any worker, so every worker is born with numpy, the pipeline, numba and the compiled
kernels already loaded (:func:`orthopost.batch._server_warm_up`), once for the whole
batch instead of once per worker.

Importing it does something only in that server, which the parent marks with the
environment variable :data:`KEY` (a JSON object: the folder of the parent's ``orthopost``
package and whether the batch posts), so that an import anywhere else is inert.  In the
server:

- if ``import orthopost`` finds another package than the parent's (the server's
  ``sys.path`` starts with its working folder), the server ends at once (status
  :data:`WRONG_PACKAGE`): its workers would run that package.  The parent's first worker
  start then fails, and the pool spawns its workers instead;
- nothing that goes wrong here may end the server (multiprocessing ignores only an
  ImportError of a preload; anything else would kill the server and with it every
  worker start): every exception is swallowed and the workers do their own start-up;
- the server leaves with ``os._exit`` when its parent closes it (an ``atexit`` hook,
  which its forked workers never run: they end with ``os._exit`` too), so that the
  parent, which waits for it at the end of a batch, does not wait for the interpreter's
  teardown of numpy and numba (0.15-0.45 s).
"""
from __future__ import annotations

import os
import sys

#: the environment variable that marks the batch's fork server (set by the parent only
#: while it starts the server)
KEY = "ORTHOPOST_BATCH_SERVER"

#: the server's exit status when ``import orthopost`` found another package than the parent's
WRONG_PACKAGE = 3


def _prepare() -> None:
    spec = os.environ.get(KEY)
    if not spec:
        return
    import atexit

    atexit.register(_leave)
    try:
        import json

        want = json.loads(spec)
        import orthopost

        if os.path.dirname(os.path.abspath(orthopost.__file__)) != want["package"]:
            os._exit(WRONG_PACKAGE)  # forks of it would run that package: the pool spawns
        from orthopost.batch import _server_warm_up

        _server_warm_up(bool(want.get("post")))
    except Exception:  # the workers start up by themselves instead
        pass


def _leave() -> None:
    """The server's exit: its output flushed, then ``os._exit`` (no teardown)."""
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (AttributeError, OSError, ValueError):
            pass
    os._exit(0)


_prepare()
