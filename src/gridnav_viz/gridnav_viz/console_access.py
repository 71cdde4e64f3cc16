"""Who may use the lab console: the token, the session cookie, the Host and Origin checks (no ROS, no I/O).

Any web page open in the same browser can reach a server on 127.0.0.1: a page may send it
requests and open WebSockets to it (WebSockets are not covered by CORS), and DNS rebinding
gives a stranger's domain the address 127.0.0.1. So every request must pass three checks,
on localhost too (docs/security.md, "The lab console"):

- **Host**: the request names this server by one of its own names (``127.0.0.1:PORT``,
  ``localhost:PORT``, the bind address, and with a wildcard bind this machine's names), so
  a rebound domain (``Host: evil.example:PORT``) is refused: 403.
- **Origin**: a browser says which page a WebSocket or a POST comes from; only this
  server's own pages (``http://<one of its names>:PORT``) may open the console's socket. A page
  of another port on the same host is another origin (and, as cookies ignore ports, would
  carry the session cookie): 403. No Origin at all is a program, not a page: it still needs
  the token.
- **Token**: printed at start in the console's URL (``/?token=...``). The first request that
  carries it gets a session cookie (HttpOnly, SameSite=Strict, named after the port) and a
  redirect to the same page without the token, so it leaves the address bar; every request
  after that needs the cookie (or the token). Without either: 401, and nothing is changed.
"""

from __future__ import annotations

import hmac
import ipaddress
import secrets
import socket
from dataclasses import dataclass, field
from http.cookies import CookieError, SimpleCookie
from typing import Iterable, Mapping
from urllib.parse import parse_qs, urlencode, urlsplit

TOKEN_BYTES = 24
#: Sessions kept at most (the oldest go): a browser that logs in again gets a new one.
MAX_SESSIONS = 64
WILDCARDS = ("0.0.0.0", "::", "")
LOOPBACK_NAMES = ("127.0.0.1", "localhost", "::1")


def new_token() -> str:
    return secrets.token_urlsafe(TOKEN_BYTES)


def split_host(value: str) -> tuple[str, int | None] | None:
    """``host:port`` (``[v6]:port``) of a Host header or an origin's netloc, lowercased; None if malformed."""
    value = value.strip().lower()
    if not value or any(c in value for c in "/@ \t"):
        return None
    try:
        parts = urlsplit("//" + value)
        host, port = parts.hostname, parts.port
    except ValueError:
        return None
    return (host, port) if host else None


def host_names(bind: str, extra: Iterable[str] = (), resolve: bool = True) -> set[str]:
    """The names by which a browser may address a server listening on ``bind``.

    Loopback names always; the bind address itself; with a wildcard bind, this machine's
    host name, its fully qualified name and the addresses they resolve to (``resolve``); and
    ``extra`` (a name that only a proxy or a DNS entry knows).
    """
    names = set(LOOPBACK_NAMES) | {e.strip().lower() for e in extra if e.strip()}
    if bind not in WILDCARDS:
        names.add(bind.lower())
    elif resolve:
        for name in {socket.gethostname(), socket.getfqdn()}:
            if not name:
                continue
            names.add(name.lower())
            try:
                names |= {info[4][0].lower() for info in socket.getaddrinfo(name, None)}
            except OSError:
                pass
    return names


@dataclass
class Decision:
    """What to do with one request: ``status`` 0 lets it through; otherwise the HTTP status and why."""
    status: int = 0
    reason: str = ""
    set_cookie: str | None = None     # a Set-Cookie value (a new session)
    redirect: str | None = None       # where a 303 goes (the same page without the token)

    @property
    def allowed(self) -> bool:
        return self.status == 0


@dataclass
class Access:
    """The console's access rules for one server (its port and names), with its sessions."""

    token: str
    port: int
    names: set[str] = field(default_factory=lambda: set(LOOPBACK_NAMES))
    sessions: dict[str, None] = field(default_factory=dict)   # insertion-ordered: the oldest first

    @property
    def cookie_name(self) -> str:
        # Cookies ignore ports: two consoles on one host need cookies of their own.
        return f"gridnav_console_{self.port}"

    # -------------------------------------------------------------- the checks
    def host_ok(self, host_header: str | None) -> bool:
        parsed = split_host(host_header or "")
        if parsed is None:
            return False
        host, port = parsed
        return host.strip("[]") in {n.strip("[]") for n in self.names} and (port or 80) == self.port

    def origin_ok(self, origin: str | None) -> bool:
        """No Origin (a program), or one of this server's own pages."""
        if origin is None:
            return True
        try:
            parts = urlsplit(origin.strip())
        except ValueError:
            return False
        if parts.scheme != "http" or parts.path not in ("", "/") or parts.query:
            return False   # "null" (a sandboxed frame, a file), https://..., anything else
        return self.host_ok(parts.netloc)

    def token_ok(self, given: str | None) -> bool:
        return given is not None and hmac.compare_digest(given.encode(), self.token.encode())

    def session_ok(self, cookie_header: str | None) -> bool:
        session = self._cookie(cookie_header)
        return session is not None and any(hmac.compare_digest(session, s) for s in self.sessions)

    def _cookie(self, header: str | None) -> str | None:
        if not header:
            return None
        jar = SimpleCookie()
        try:
            jar.load(header)
        except CookieError:
            return None
        morsel = jar.get(self.cookie_name)
        return morsel.value if morsel is not None else None

    def new_session(self) -> str:
        session = secrets.token_urlsafe(TOKEN_BYTES)
        self.sessions[session] = None
        while len(self.sessions) > MAX_SESSIONS:
            del self.sessions[next(iter(self.sessions))]
        return session

    def cookie_for(self, session: str) -> str:
        # No Max-Age: a session cookie, gone when the browser closes; the token opens a new one.
        return f"{self.cookie_name}={session}; Path=/; HttpOnly; SameSite=Strict"

    # -------------------------------------------------------------- one request
    def decide(self, path: str, headers: Mapping[str, str], websocket: bool = False) -> Decision:
        """Whether the request for ``path`` (with its query) with ``headers`` may go on.

        ``headers``: case-insensitive look-up of ``Host``, ``Origin`` and ``Cookie`` (a plain
        dict is read with those spellings). A page request that carries the right token gets
        a new session and a redirect to itself without the token; a socket may also carry the
        token instead of the cookie (a program's client).
        """
        if not self.host_ok(headers.get("Host")):
            return Decision(403, "this console answers only to its own address (Host refused)")
        if (websocket or "Origin" in headers) and not self.origin_ok(headers.get("Origin")):
            return Decision(403, "a page from another origin may not use this console (Origin refused)")
        parts = urlsplit(path)
        query = parse_qs(parts.query)
        given = query.get("token", [None])[-1]
        if given is not None:
            if not self.token_ok(given):
                return Decision(401, "wrong token: open the URL the console printed at its start")
            if websocket:
                return Decision()
            rest = {k: v for k, v in query.items() if k != "token"}
            target = (parts.path or "/") + (f"?{urlencode(rest, doseq=True)}" if rest else "")
            return Decision(303, "signed in", set_cookie=self.cookie_for(self.new_session()), redirect=target)
        if self.session_ok(headers.get("Cookie")):
            return Decision()
        return Decision(401, "this console needs its token: open the URL it printed at its start "
                             "(http://.../?token=...)")


def is_loopback(bind: str) -> bool:
    try:
        return ipaddress.ip_address(bind).is_loopback
    except ValueError:
        return bind.lower() == "localhost"
