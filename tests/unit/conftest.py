"""Fixtures of the unit tests that build the real API app."""

from __future__ import annotations

import pytest


@pytest.fixture()
def app_with(tmp_path, monkeypatch):
    """make(**settings) -> the real BodyAtlas app on a temporary store, with BODYATLAS_<NAME> settings."""
    from bodyatlas import settings as settings_mod
    from bodyatlas.api.app import create_app

    def make(**env):
        for k, v in env.items():
            monkeypatch.setenv(f"BODYATLAS_{k.upper()}", str(v))
        monkeypatch.setenv("BODYATLAS_DATA_DIR", str(tmp_path))
        monkeypatch.setenv("BODYATLAS_DEMO_ON_START", "false")
        settings_mod.get_settings.cache_clear()
        return create_app()

    yield make
    settings_mod.get_settings.cache_clear()
