"""The shipped compose file, read as compose would (YAML + `${VAR:-default}`): version tags, the
database password as a secret file, resource limits, the readiness health check, JSON logs.

These checks need no compose; where `docker-compose` is installed, `docker-compose config` validates both
file sets too (ops/compose_test.sh builds and runs the stack itself)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

from bodyatlas import __version__

REPO = Path(__file__).resolve().parents[2]
COMPOSE = yaml.safe_load((REPO / "docker-compose.yml").read_text())
APP_SERVICES = ("api", "worker", "worker-light")
_VAR = re.compile(r"\$\{(\w+)(?::-([^}]*))?\}")


def interpolate(value: str, env: dict | None = None) -> str:
    """Compose's `${VAR}` / `${VAR:-default}` with the defaults (an empty environment)."""
    return _VAR.sub(lambda m: (env or {}).get(m[1], m[2] or ""), value)


def test_no_latest_tags_and_the_app_image_is_the_package_version():
    for name, svc in COMPOSE["services"].items():
        image = svc.get("image", "")
        assert image and not image.endswith(":latest") and ":" in image, (name, image)
    for name in APP_SERVICES:
        image = COMPOSE["services"][name]["image"]
        assert interpolate(image) == f"bodyatlas:{__version__}", (name, image)
        assert interpolate(image, {"BODYATLAS_VERSION": "9.9.9"}) == "bodyatlas:9.9.9"
    script = (REPO / "ops" / "compose_test.sh").read_text()
    assert ":latest" not in script


def test_the_database_password_is_a_secret_file_not_inline():
    env = COMPOSE["x-bodyatlas-env"]
    from sqlalchemy.engine import make_url

    assert make_url(env["BODYATLAS_DATABASE_URL"]).password is None
    pg = COMPOSE["services"]["postgres"]
    assert "POSTGRES_PASSWORD" not in pg["environment"]
    secret_path = "/run/secrets/postgres_password"
    assert pg["environment"]["POSTGRES_PASSWORD_FILE"] == secret_path
    assert env["BODYATLAS_DATABASE_PASSWORD_FILE"] == secret_path
    for name in ("postgres", *APP_SERVICES):
        assert "postgres_password" in COMPOSE["services"][name]["secrets"], name
    assert interpolate(COMPOSE["secrets"]["postgres_password"]["file"]) == "./secrets/postgres_password"
    assert "secrets/" in (REPO / ".gitignore").read_text().split()
    text = (REPO / "docker-compose.yml").read_text()
    assert not re.search(r"PASSWORD:\s*\S", text.replace("PASSWORD_FILE:", "")), "an inline password"


def test_the_app_reads_the_password_from_the_secret_file(tmp_path, monkeypatch):
    from sqlalchemy.engine import make_url

    from bodyatlas.settings import Settings

    pw = tmp_path / "postgres_password"
    pw.write_text("s3cr€t:/@ \n")
    monkeypatch.setenv("BODYATLAS_DATABASE_URL", COMPOSE["x-bodyatlas-env"]["BODYATLAS_DATABASE_URL"])
    monkeypatch.setenv("BODYATLAS_DATABASE_PASSWORD_FILE", str(pw))
    url = make_url(Settings().resolved_database_url)
    assert url.password == "s3cr€t:/@" and url.username == "bodyatlas" and url.host == "postgres"
    monkeypatch.setenv("BODYATLAS_DATABASE_PASSWORD_FILE", str(tmp_path / "missing"))
    with pytest.raises(ValueError, match="cannot be read"):
        Settings().resolved_database_url


def _bytes(size: str) -> int:
    m = re.fullmatch(r"(\d+(?:\.\d+)?)([kmg]?)b?", size.lower())
    assert m, size
    return int(float(m[1]) * {"": 1, "k": 2**10, "m": 2**20, "g": 2**30}[m[2]])


def test_api_and_workers_have_memory_and_cpu_limits():
    for name in APP_SERVICES:
        svc = COMPOSE["services"][name]
        mem, cpus = _bytes(interpolate(str(svc["mem_limit"]))), float(interpolate(str(svc["cpus"])))
        assert 512 * 2**20 <= mem <= 64 * 2**30 and 0 < cpus <= 64, (name, mem, cpus)
    heavy = _bytes(interpolate(COMPOSE["services"]["worker"]["mem_limit"]))
    assert heavy >= 4 * 2**30  # a fit needs 1-3 GB in one process


def test_the_api_health_check_is_readiness_and_logs_are_json():
    test = COMPOSE["services"]["api"]["healthcheck"]["test"]
    assert any(part.endswith("/api/v1/health/ready") for part in test), test
    assert COMPOSE["x-bodyatlas-env"]["BODYATLAS_LOG_FORMAT"] == "json"
    assert "BODYATLAS_LOG_FORMAT=json" in (REPO / "Dockerfile").read_text()
    from bodyatlas.settings import Settings

    assert Settings.model_fields["log_format"].default == "text"  # `make run` locally: readable lines


@pytest.mark.skipif(shutil.which("docker-compose") is None, reason="no docker-compose installed")
@pytest.mark.parametrize("files", [("docker-compose.yml",), ("docker-compose.yml", "ops/compose.test.yml")])
def test_docker_compose_config_accepts_the_files(files, tmp_path):
    pw = tmp_path / "postgres_password"
    pw.write_text("x\n")
    env = {**os.environ, "BODYATLAS_PG_PASSWORD_FILE": str(pw), "FLOWER_BASIC_AUTH": "u:p"}
    env.pop("BODYATLAS_VERSION", None)  # the default tag, the package version
    args = ["docker-compose", "-p", "bodyatlas-config-check", *(a for f in files for a in ("-f", str(REPO / f)))]
    out = subprocess.run([*args, "config"], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and not out.stderr.strip(), out.stderr  # no error, no warning
    services = yaml.safe_load(out.stdout)["services"]
    assert set(services) == {"api", "worker", "worker-light", "redis", "postgres", "flower"}
    assert services["worker"]["image"] == f"bodyatlas:{__version__}"
    # Flower refuses to start without its password
    del env["FLOWER_BASIC_AUTH"]
    out = subprocess.run([*args, "config", "-q"], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode != 0 and "FLOWER_BASIC_AUTH" in out.stderr
