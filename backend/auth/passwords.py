"""Password hashing with argon2id (argon2-cffi's defaults, RFC 9106's second recommendation)."""

from __future__ import annotations

import functools

from argon2 import PasswordHasher
from argon2.exceptions import InvalidHashError, VerificationError

MIN_PASSWORD_LENGTH = 10  # NIST SP 800-63B asks for at least 8; a little more costs nothing


@functools.lru_cache(maxsize=2)
def _hasher(cheap: bool) -> PasswordHasher:
    if cheap:
        # Tests create many users: the hash stays argon2id, only the work factor is low.
        return PasswordHasher(time_cost=1, memory_cost=1024, parallelism=1)
    return PasswordHasher()


def hash_password(password: str, *, cheap: bool = False) -> str:
    return _hasher(cheap).hash(password)


def verify_password(password_hash: str, password: str) -> bool:
    """True when ``password`` matches; parameters are read from the hash itself."""
    try:
        return _hasher(False).verify(password_hash, password)
    except (VerificationError, InvalidHashError):
        return False
