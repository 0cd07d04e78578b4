"""The access token: checked in constant time, read from and written to a private file, resolved at start-up.

:func:`resolve_token` decides whether ``serve`` needs a token and where it comes
from (``--token``, ``DPCC_TOKEN``, the token file, or a new one); the rules it
implements are in :mod:`app.live.security`'s docstring ("Bind address", "Token").
"""

from __future__ import annotations

import hmac
import logging
import os
import secrets
import stat
import tempfile
from collections.abc import Mapping
from pathlib import Path

from app.live.addresses import is_loopback_host

__all__ = ["MIN_TOKEN_CHARS", "token_matches", "read_token_file", "write_token_file", "resolve_token"]

log = logging.getLogger(__name__)

MIN_TOKEN_CHARS = 16


def token_matches(candidate: str | None, token: str) -> bool:
    if not candidate:
        return False
    return hmac.compare_digest(candidate.encode("utf-8", "surrogateescape"), token.encode("utf-8"))


def read_token_file(path: Path) -> str | None:
    """The token stored in ``path`` if the file is ours and private (mode 0600 or stricter)."""
    try:
        st = path.stat()
    except OSError:
        return None
    if not stat.S_ISREG(st.st_mode) or st.st_mode & 0o077 or (hasattr(os, "getuid") and st.st_uid != os.getuid()):
        log.warning("ignoring token file %s: not a private regular file of this user", path)
        return None
    text = path.read_text().strip()
    return text if len(text) >= MIN_TOKEN_CHARS else None


def write_token_file(path: Path, token: str) -> Path:
    """Write ``token`` to ``path`` with mode 0600 (atomically: a temp file renamed over it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)  # mkstemp: mode 0600
    try:
        os.fchmod(fd, 0o600)
        with os.fdopen(fd, "w") as f:
            f.write(token + "\n")
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def resolve_token(bind_host: str, token: str | None, token_file: Path | None,
                  env: Mapping[str, str] = os.environ) -> tuple[str | None, str]:
    """(token or None, where it came from: "option", "env", "file", "generated", "none").

    ``--token`` wins, then ``DPCC_TOKEN``; on loopback that is all (no token: none
    required). On any other address a private ``token_file`` is reused, else a new
    token is generated and written there (mode 0600).
    """
    for value, source in ((token, "option"), (env.get("DPCC_TOKEN"), "env")):
        if value:
            if len(value) < MIN_TOKEN_CHARS:
                raise ValueError(f"the access token ({source}) must be at least {MIN_TOKEN_CHARS} characters")
            if not all(33 <= ord(c) <= 126 for c in value) or any(c in ",;\"\\" for c in value):
                raise ValueError(f"the access token ({source}) must be printable ASCII without spaces, commas, "
                                 "semicolons, quotes or backslashes (it travels in a cookie and a header)")
            return value, source
    if is_loopback_host(bind_host):
        return None, "none"
    if token_file is None:
        raise ValueError(f"binding {bind_host} needs an access token: give --token, DPCC_TOKEN or --token-file")
    existing = read_token_file(Path(token_file))
    if existing is not None:
        return existing, "file"
    new = secrets.token_urlsafe(32)
    write_token_file(Path(token_file), new)
    return new, "generated"
