"""Users, logins and tokens. Keyword-only functions taking the database session explicitly."""

from __future__ import annotations

import hashlib
import secrets
from datetime import UTC, datetime, timedelta

from sqlalchemy import delete, func, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from backend.auth.models import ROLES, AuthToken, User
from backend.auth.passwords import MIN_PASSWORD_LENGTH, hash_password, verify_password
from backend.db import utcnow
from backend.errors import AccountLocked, Conflict, InvalidInput, NotAuthenticated, NotFound

SESSION_LIFETIME = timedelta(hours=12)  # a working day in the studio, then log in again
# A fixed hash verified when the e-mail is unknown, so that the response time does not tell
# which accounts exist.
_DUMMY_HASH = hash_password("not-a-real-password-for-timing", cheap=False)


def _digest(secret: str) -> str:
    return hashlib.sha256(secret.encode()).hexdigest()


def as_utc(moment: datetime) -> datetime:
    """SQLite hands back naive datetimes; they were stored as UTC."""
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)


def normalise_email(email: str) -> str:
    return email.strip().lower()


def create_user(
    *, session: Session, email: str, password: str, role: str, cheap_hash: bool = False
) -> User:
    if role not in ROLES:
        raise InvalidInput(f"role must be one of {', '.join(ROLES)}, not {role!r}")
    if len(password) < MIN_PASSWORD_LENGTH:
        raise InvalidInput(f"the password needs at least {MIN_PASSWORD_LENGTH} characters")
    email = normalise_email(email)
    if "@" not in email:
        raise InvalidInput(f"{email!r} is not an e-mail address")
    user = User(email=email, password_hash=hash_password(password, cheap=cheap_hash), role=role)
    session.add(user)
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        raise Conflict(f"a user with e-mail {email} already exists") from None
    return user


def get_user_by_email(*, session: Session, email: str) -> User | None:
    return session.scalar(select(User).where(User.email == normalise_email(email)))


def get_user(*, session: Session, user_id: int) -> User:
    user = session.get(User, user_id)
    if user is None:
        raise NotFound(f"no user with id {user_id}")
    return user


def list_users(*, session: Session) -> list[User]:
    return list(session.scalars(select(User).order_by(User.id)))


def update_user(
    *,
    session: Session,
    user: User,
    role: str | None = None,
    is_active: bool | None = None,
    password: str | None = None,
    cheap_hash: bool = False,
) -> User:
    if role is not None:
        if role not in ROLES:
            raise InvalidInput(f"role must be one of {', '.join(ROLES)}")
        if user.role == "admin" and role != "admin":
            _refuse_last_admin(session=session, user=user)
        user.role = role
    if is_active is not None:
        if not is_active and user.role == "admin":
            _refuse_last_admin(session=session, user=user)
        user.is_active = is_active
        if not is_active:
            session.execute(delete(AuthToken).where(AuthToken.user_id == user.id))
    if password is not None:
        user.password_hash = hash_password(password, cheap=cheap_hash)
        session.execute(delete(AuthToken).where(AuthToken.user_id == user.id))
    session.commit()
    return user


def _refuse_last_admin(*, session: Session, user: User) -> None:
    admins = session.scalar(
        select(func.count())
        .select_from(User)
        .where(User.role == "admin", User.is_active.is_(True), User.id != user.id)
    )
    if not admins:
        raise Conflict("this is the last active admin; make another admin first")


# Lockout: this many failed logins in a row lock the account for LOCKOUT; a successful
# login resets the count. Durable (on the user row), so it holds across API processes.
MAX_FAILED_LOGINS = 5
LOCKOUT = timedelta(minutes=15)


def _aware(moment: datetime) -> datetime:
    # SQLite returns naive datetimes; everything vispro stores is UTC.
    return moment if moment.tzinfo else moment.replace(tzinfo=UTC)


def authenticate(*, session: Session, email: str, password: str) -> User:
    user = get_user_by_email(session=session, email=email)
    if user is None:
        verify_password(_DUMMY_HASH, password)
        raise NotAuthenticated("wrong e-mail or password")
    now = utcnow()
    if user.locked_until is not None and _aware(user.locked_until) > now:
        minutes = max(1, round((_aware(user.locked_until) - now).total_seconds() / 60))
        raise AccountLocked(
            f"this account is locked after {MAX_FAILED_LOGINS} failed logins; "
            f"try again in {minutes} min or ask an admin to reset the password"
        )
    if not verify_password(user.password_hash, password) or not user.is_active:
        user.failed_logins = (user.failed_logins or 0) + 1
        if user.failed_logins >= MAX_FAILED_LOGINS:
            user.locked_until = now + LOCKOUT
            user.failed_logins = 0
        session.commit()
        raise NotAuthenticated("wrong e-mail or password")
    if user.failed_logins or user.locked_until is not None:
        user.failed_logins = 0
        user.locked_until = None
        session.commit()
    return user


def issue_token(
    *, session: Session, user: User, kind: str, lifetime: timedelta, name: str | None = None
) -> tuple[AuthToken, str]:
    """Create a login; returns the row and the raw secret (shown once)."""
    raw = secrets.token_urlsafe(32)
    token = AuthToken(
        user_id=user.id,
        kind=kind,
        token_hash=_digest(raw),
        name=name,
        csrf_token=secrets.token_urlsafe(32) if kind == "session" else None,
        expires_at=utcnow() + lifetime,
    )
    session.add(token)
    session.commit()
    return token, raw


def resolve_token(*, session: Session, raw: str, kind: str) -> AuthToken:
    """The live token of ``kind`` for the secret ``raw``, or :class:`NotAuthenticated`."""
    token = session.scalar(
        select(AuthToken).where(AuthToken.token_hash == _digest(raw), AuthToken.kind == kind)
    )
    if token is None or as_utc(token.expires_at) <= utcnow() or not token.user.is_active:
        raise NotAuthenticated("not logged in, or the login has expired")
    return token


def revoke_token(*, session: Session, token: AuthToken) -> None:
    session.delete(token)
    session.commit()


def list_api_tokens(*, session: Session, user: User) -> list[AuthToken]:
    return list(
        session.scalars(
            select(AuthToken)
            .where(AuthToken.user_id == user.id, AuthToken.kind == "api")
            .order_by(AuthToken.id)
        )
    )


def get_api_token(*, session: Session, user: User, token_id: int) -> AuthToken:
    token = session.get(AuthToken, token_id)
    if token is None or token.user_id != user.id or token.kind != "api":
        raise NotFound(f"no API token with id {token_id}")
    return token
