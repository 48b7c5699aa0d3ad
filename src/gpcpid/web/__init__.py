"""``gpcpid serve``: the interactive autopilot tuner, a local web page on the library.

:mod:`gpcpid.web.schema` reads the request's body and checks its structure and types
(pydantic), :mod:`gpcpid.web.inputs` its values (the library's checks),
:mod:`gpcpid.web.update` computes what it shows (:mod:`~gpcpid.web.designs`: the GPC-PID and
the baseline, :mod:`~gpcpid.web.loop`: the loop analysis, :mod:`~gpcpid.web.simulation`: the
runs, :mod:`~gpcpid.web.exports`: the downloads; no web framework in these);
:mod:`gpcpid.web.app` is the Starlette application and its uvicorn runner. The page's
script and style ship in ``static/``; plotly.js is served from the installed ``plotly``
package. Importing this package needs starlette (the app) only when :mod:`gpcpid.web.app` is
used.
"""

from __future__ import annotations

from typing import Any

__all__ = ["create_app", "serve"]


def create_app(**kw: Any) -> Any:
    """The Starlette application (:func:`gpcpid.web.app.create_app`)."""
    from gpcpid.web.app import create_app as _create  # heavy: starlette, only to serve

    return _create(**kw)


def serve(*args: Any, **kw: Any) -> None:
    """Run the page (:func:`gpcpid.web.app.serve`)."""
    from gpcpid.web.app import serve as _serve  # heavy: starlette, only to serve

    _serve(*args, **kw)
