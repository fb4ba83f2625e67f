"""Who may talk to the monitor's server: the Host and Origin checks, the run's token, the bounds.

The page is served to a browser, and a browser also runs every other site's pages: a page from
elsewhere could post to ``http://127.0.0.1:8765/api/control`` (a ``text/plain`` form post needs
no permission), read the stream through a websocket, or point a name of its own at 127.0.0.1
(DNS rebinding) to read the page as if it were the same site. So every request must name this
server in ``Host`` (the address it listens on with its port; ``localhost`` forms of a loopback
address), a browser's ``Origin`` must be the same origin, controls must be
``application/json`` and carry the run's token, and off loopback the stream needs the token
too. Only the standard library: the run's process imports this to check its options.
"""

from __future__ import annotations

import ipaddress
import secrets
import socket
from dataclasses import dataclass, field
from urllib.parse import urlsplit

from ..inputs import printable

LOOPBACK = ("127.0.0.1", "localhost", "::1")
WILDCARD = ("0.0.0.0", "::")
CONTROL_BODY_MAX_BYTES = 4 * 1024  # {"action": ..., "token": ...} is ~60 bytes
WS_MESSAGE_MAX_BYTES = 64 * 1024  # a page sends {"seek": seconds}
SHOWN_CHARS = 40  # of a refused value, in an answer or a log line


def new_token() -> str:
    """A per-run token (printed with the URL; the page sends it back)."""
    return secrets.token_urlsafe(16)


def page_url(host: str, port: int, token: str) -> str:
    """The URL printed for the page. Bound to every address (``0.0.0.0``), it names the
    machine by its host name, which the Host check accepts: ``http://0.0.0.0:...`` would not
    open on another computer, and browsers refuse it more and more on this one."""
    name = socket.gethostname() if host in WILDCARD else host
    name = f"[{name}]" if ":" in name else name
    return f"http://{name}:{port}/?token={token}"


def shown(value: object) -> str:
    """A value from a request as an answer or a log line may show it: escaped and short."""
    return printable(str(value), SHOWN_CHARS)


def _host_port(netloc: str, default_port: int = 80) -> tuple[str, int] | None:
    """``(host, port)`` of a ``Host`` header or an origin's netloc (lower case, no brackets),
    or None when it is not one."""
    if not netloc or "@" in netloc or any(c in netloc for c in "/\\?# \t"):
        return None
    try:
        parts = urlsplit("//" + netloc)
        port = parts.port
    except ValueError:
        return None
    if not parts.hostname:
        return None
    return parts.hostname, default_port if port is None else port


def _origin(origin: str) -> tuple[str, int] | None:
    """``(host, port)`` of an ``Origin`` header of an http page, or None (``null``, another
    scheme, garbage)."""
    try:
        parts = urlsplit(origin)
    except ValueError:
        return None
    if parts.scheme != "http" or parts.path or parts.query or parts.fragment:
        return None
    return _host_port(parts.netloc)


def _is_ip(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


@dataclass
class Access:
    """The checks for one server: bound to ``host``:``port``, with the run's ``token``."""

    host: str
    port: int
    token: str
    _names: frozenset[str] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        names = {self.host.lower()}
        if self.loopback:
            names |= set(LOOPBACK)
        if self.host in WILDCARD:  # every address of the machine: its IPs and its own name
            names |= {"localhost", socket.gethostname().lower()}
        self._names = frozenset(names)

    @property
    def loopback(self) -> bool:
        """Bound to a loopback name: only this machine's users can connect (no token for the
        stream then; the controls still need it)."""
        return self.host in LOOPBACK

    def host_ok(self, name: str, port: int) -> bool:
        if port != self.port:
            return False
        if name in self._names:
            return True
        # a wildcard bind answers on every address; an IP literal cannot be rebound by DNS
        return self.host in WILDCARD and _is_ip(name)

    def refusal(self, host_header: str | None, origin: str | None) -> str | None:
        """Why a request with these headers is refused (None: it may go on)."""
        if host_header is None:
            return "no Host header"
        host = _host_port(host_header)
        if host is None or not self.host_ok(*host):
            return f"Host '{shown(host_header)}' is not this server (DNS rebinding?)"
        if origin is None:  # not a browser (browsers send it on every post and websocket)
            return None
        if _origin(origin) != host:
            return f"Origin '{shown(origin)}' is another site"
        return None

    def token_ok(self, given: object) -> bool:
        if not isinstance(given, str):
            return False
        return secrets.compare_digest(given.encode("utf-8", "replace"), self.token.encode())
