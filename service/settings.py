"""Service settings, from the environment with the prefix ``FTPLAN_``."""

from __future__ import annotations

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    """``FTPLAN_API_KEYS`` (comma-separated bearer tokens; authentication is off when empty),
    ``FTPLAN_WORKERS`` (solver processes per server process), ``FTPLAN_MAX_QUEUE`` (requests that may
    wait for a worker before the server answers 503), ``FTPLAN_DEFAULT_TIME_LIMIT_S``,
    ``FTPLAN_MAX_TIME_LIMIT_S``, ``FTPLAN_MAX_BODY_BYTES``, ``FTPLAN_LOG_LEVEL``."""

    model_config = SettingsConfigDict(env_prefix="FTPLAN_", extra="ignore")

    api_keys: str = ""
    workers: int = Field(default=2, ge=1, le=64)
    max_queue: int = Field(default=8, ge=0, le=10_000)
    default_time_limit_s: float = Field(default=10.0, gt=0)
    max_time_limit_s: float = Field(default=60.0, gt=0)
    max_body_bytes: int = Field(default=1 << 20, ge=1024)
    #: seconds a request body may pause between two chunks before the request is answered 408 and closed
    read_timeout_s: float = Field(default=10.0, gt=0)
    log_level: str = "INFO"
    warm_workers: bool = True

    @property
    def keys(self) -> list[str]:
        return [k.strip() for k in self.api_keys.split(",") if k.strip()]
