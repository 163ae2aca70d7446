"""Dependencies shared by the captures and stimuli routes."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Path, Request

from backend.media import MediaStore
from backend.settings import Settings, get_settings

# Ids are 32-bit integers in both databases: a larger one is simply not found (never a 500).
Id = Annotated[int, Path(ge=1, le=2**31 - 1)]


def _settings(request: Request) -> Settings:
    return getattr(request.app.state, "settings", None) or get_settings()


SettingsDep = Annotated[Settings, Depends(_settings)]


def _store(settings: SettingsDep) -> MediaStore:
    return MediaStore(settings.media_dir)


StoreDep = Annotated[MediaStore, Depends(_store)]
