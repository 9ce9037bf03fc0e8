"""Which WebGL renderer a tab's browser uses, asked of the page itself, and whether that renderer is software.

viser's client already tells software WebGL apart (``client/src/BrowserWarning.tsx``: the unmasked renderer string
of ``WEBGL_debug_renderer_info`` contains swiftshader, llvmpipe, softpipe or software), but it only shows the user a
notification and never tells the server. So the server asks the same question itself, over two request paths viser
has: a probe run in the page (``RunJavascriptMessage``, which the client runs with ``new Function``, as it does for
plotly.js) writes the renderer string into the page's localStorage under a key of its own, and
``ClientHandle.local_storage.get_item`` reads it back (a request/response pair, answered after the probe ran: the
client handles its messages in order). Whatever fails (a viser without these, a browser that hides the renderer, no
answer in time) leaves the renderer unknown, and unknown is never taken for software: the full scene stays.
"""

from __future__ import annotations

import json
import logging
import re
import uuid

import viser

__all__ = ["SOFTWARE_RENDERERS", "is_software", "plain", "probe_renderer"]

_log = logging.getLogger(__name__)

SOFTWARE_RENDERERS = ("swiftshader", "llvmpipe", "softpipe", "software")
"""Substrings of a software renderer's name: viser's own list, conservative on purpose (a GPU is never matched)."""

_STORAGE_PREFIX = "viser-user:"
"""Where viser's client keeps the keys of ``local_storage`` (``LOCAL_STORAGE_PREFIX`` in its MessageHandler.tsx).
Were it ever to change, ``get_item`` finds nothing and the renderer is unknown: no switch, never a wrong one."""

_PROBE = """
let renderer = null;
try {
  const gl = document.createElement("canvas").getContext("webgl");
  if (gl) {
    const info = gl.getExtension("WEBGL_debug_renderer_info");
    renderer = String(gl.getParameter(info ? info.UNMASKED_RENDERER_WEBGL : gl.RENDERER));
    const lose = gl.getExtension("WEBGL_lose_context");
    if (lose) lose.loseContext();  // a page holds only a few WebGL contexts: give this one back
  }
} catch (e) {
  renderer = null;
}
localStorage.setItem(KEY, JSON.stringify(renderer));
"""


def probe_renderer(client: viser.ClientHandle, *, timeout: float = 30.0) -> str | None:
    """The WebGL renderer string of the client's browser; None when it cannot be learnt within ``timeout`` [s]."""
    try:
        from viser._messages import RunJavascriptMessage
    except ImportError:
        return None
    key = f"kinencode-renderer-{uuid.uuid4().hex}"  # fresh: a value left by an earlier visit is never read
    source = _PROBE.replace("KEY", json.dumps(_STORAGE_PREFIX + key))
    try:
        client._websock_connection.queue_message(RunJavascriptMessage(source=source))
        answer = client.local_storage.get_item(key, timeout=timeout)
        client.local_storage.remove_item(key)
    except (AttributeError, RuntimeError, TimeoutError) as e:
        _log.info("the WebGL renderer of client %s is unknown: %s", getattr(client, "client_id", "?"), e)
        return None
    try:
        renderer = None if answer is None else json.loads(answer)
    except ValueError:
        return None
    return renderer if isinstance(renderer, str) else None


def is_software(renderer: str | None) -> bool:
    """Whether a renderer string names a software rasteriser (None, unknown: no)."""
    return renderer is not None and any(name in renderer.lower() for name in SOFTWARE_RENDERERS)


def plain(renderer: str) -> str:
    """A renderer string as the page may show it: the browser sent it, so only letters, digits and plain
    punctuation, at most 120 characters (nothing that markdown or HTML would read)."""
    return re.sub(r"[^\w .,:;()/+-]", "", renderer)[:120]
