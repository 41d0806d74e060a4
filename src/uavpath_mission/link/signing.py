"""MAVLink 2 signing keys from what a user types (reference section 3.10)."""

from __future__ import annotations

import hashlib
import re

from ..errors import InputError


def signing_key(text: str) -> bytes:
    """The 32-byte secret key: 64 hex digits are the key itself; any other text is a passphrase.

    A passphrase becomes SHA-256 of its UTF-8 bytes, as MAVProxy's ``signing setup <passphrase>``
    does, so a vehicle set up with MAVProxy accepts us with the same words.
    """
    if not text:
        raise InputError("signing key is empty: give 64 hex digits or a passphrase")
    if re.fullmatch(r"[0-9A-Fa-f]{64}", text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode("utf-8")).digest()
