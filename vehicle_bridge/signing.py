"""MAVLink 2 signing that checks the signature before any stream state changes.

pymavlink 2.4.50's ``MAVLink.check_signature`` stores the frame's timestamp for its stream (link id,
sysid, compid) before it compares the signature. One forged frame (any key, the maximum 48-bit
timestamp) then makes every later genuine frame of that stream "old": the link is deaf for good.
``verified(dialect)`` is the dialect's MAVLink class with the HMAC compared first (MAVLink 2's
signature: the first 6 bytes of sha256(key + header + payload + crc + link id + timestamp)); only
a frame signed with our key reaches pymavlink's timestamp bookkeeping. Nothing in site-packages is
patched.
"""

from __future__ import annotations

import hashlib
import hmac
import time

# MAVLink signing timestamps: 10 us units since 2015-01-01 00:00 UTC.
SIGNING_EPOCH_S = 1420070400
SIGNATURE_LEN = 6


def signature_ok(key: bytes, msgbuf: bytes | bytearray) -> bool:
    """Whether a signed MAVLink 2 frame (whole, with its 13-byte signature block) is signed with ``key``."""
    if len(msgbuf) < 13 + 12:
        return False
    want = hashlib.sha256(key + bytes(msgbuf[:-SIGNATURE_LEN])).digest()[:SIGNATURE_LEN]
    return hmac.compare_digest(want, bytes(msgbuf[-SIGNATURE_LEN:]))


_classes: dict[type, type] = {}


def verified(dialect) -> type:
    """``dialect.MAVLink`` with the signature verified before pymavlink's timestamp checks (cached)."""
    base = dialect.MAVLink
    cls = _classes.get(base)
    if cls is None:

        def check_signature(self, msgbuf, srcSystem, srcComponent):
            if not signature_ok(self.signing.secret_key, msgbuf):
                return False  # a forgery: no stream timestamp touched
            return base.check_signature(self, msgbuf, srcSystem, srcComponent)

        cls = _classes[base] = type(f"Verified{base.__name__}", (base,), {"check_signature": check_signature})
    return cls


def enable_signing(mav, key: bytes, link_id: int) -> None:
    """Sign everything ``mav`` sends with ``key`` and refuse every unsigned or badly signed frame."""
    s = mav.signing
    s.secret_key, s.sign_outgoing, s.link_id = key, True, link_id
    s.timestamp = int((time.time() - SIGNING_EPOCH_S) * 1e5)
    s.allow_unsigned_callback = lambda mav, msgid: False


def unknown(msg) -> bool:
    """A frame of a message id the dialect does not know. pymavlink returns these (MAVLink_unknown)
    before it checks any signature: nothing about them is authenticated, so no receiver acts on one."""
    return msg.get_type().startswith("UNKNOWN_")


def is_signed_v2(data: bytes | bytearray) -> bool | None:
    """For a MAVLink 2 frame, whether its header says signed; None if ``data`` is no MAVLink 2 frame."""
    if len(data) < 10 or data[0] != 0xFD:
        return None
    return bool(data[2] & 0x01)
