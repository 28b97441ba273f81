"""Settings of the campaign service (pydantic-settings): environment variables ``GSC_<NAME>``
(e.g. ``GSC_DATA_DIR``, ``GSC_API_KEYS``), or arguments of ``gsc serve``.

API keys (``GSC_API_KEYS``): comma-separated ``KEY`` or ``KEY:ROLE`` entries, ``ROLE`` one of
``write`` (the default: every endpoint) and ``read`` (reads only). They are kept as
``SecretStr`` so that a printed or logged settings object never shows them.
"""

from __future__ import annotations

from pathlib import Path

from pydantic import Field, SecretStr, field_validator
from pydantic_settings import BaseSettings, SettingsConfigDict

ENV_PREFIX = "GSC_"
ROLES = ("read", "write")


def parse_api_keys(text: str) -> dict[str, str]:
    """``"k1,k2:read"`` -> ``{"k1": "write", "k2": "read"}``; ``ValueError`` names a bad entry
    by position, never by its text."""
    keys: dict[str, str] = {}
    for i, entry in enumerate(x.strip() for x in text.split(",")):
        if not entry:
            continue
        key, role = entry, "write"
        head, sep, tail = entry.rpartition(":")
        if sep and tail in ROLES:
            key, role = head, tail
        if not key or any(c.isspace() for c in key):
            raise ValueError(f"api_keys: entry {i + 1} is empty or holds white space")
        keys[key] = role
    return keys


def read_key_file(path: Path) -> dict[str, str]:
    """The keys of a key file: ``KEY`` or ``KEY:ROLE`` entries, one per line or comma-separated;
    ``#`` starts a comment. ``ValueError`` names the file (never a key)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") \
            from None
    lines = [line.split("#", 1)[0].strip() for line in text.splitlines()]
    try:
        keys = parse_api_keys(",".join(x for x in lines if x))
    except ValueError as exc:
        raise ValueError(f"{path}: {str(exc).removeprefix('api_keys: ')}") from None
    if not keys:
        raise ValueError(f"{path}: no key in the file")
    return keys


class ServiceSettings(BaseSettings):
    """Everything the service can be told; each field is also ``GSC_<FIELD>`` (upper case)."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="ignore")

    data_dir: Path = Field(Path("gsc-data"), description="SQLite database and Parquet results")
    scheduler: str | None = Field(None, description="dask scheduler address; None: embedded")
    workers: int | None = Field(None, ge=1, description="embedded cluster size (default: cores)")
    api_keys: SecretStr = Field(SecretStr(""), description="KEY[:read|write],...")
    api_key_file: Path | None = Field(None, description="a file of keys: KEY[:read|write], "
                                      "one per line or comma-separated, # comments")
    open_reads: bool = Field(False, description="reads (GET) need no key")
    max_concurrent: int = Field(2, ge=0, description="campaigns running at once (0: none run)")
    max_queued: int = Field(100, ge=1, description="campaigns waiting at most")
    max_queued_per_key: int = Field(50, ge=1, description="campaigns waiting at most per key")
    max_submissions_per_hour: int = Field(500, ge=1, description="submissions per key in the "
                                          "last hour, cancelled campaigns included")
    max_realisations: int = Field(1_000_000, ge=1, description="per campaign")
    max_chunk_size: int = Field(5000, ge=1, description="realisations per task")
    max_steps: int = Field(200_000, ge=1, description="simulation.t_end / dt at most")
    max_upload_bytes: int = Field(10 * 2**20, ge=1, description="case upload, all files")
    max_uploads_total_bytes: int = Field(2**30, ge=1, description="all uploaded cases together")
    max_spec_bytes: int = Field(2**20, ge=1, description="body of POST /campaigns")
    max_page_size: int = Field(1000, ge=1, le=1000, description="limit of paginated lists")
    events_poll_s: float = Field(0.5, gt=0, description="server-sent events: database poll")
    events_heartbeat_s: float = Field(15.0, gt=0, description="server-sent events: keep-alive")
    max_streams: int = Field(500, ge=1, description="event streams open at once, in all")
    max_streams_per_key: int = Field(100, ge=1, description="event streams open at once per "
                                     "API key (per client address without a key)")
    resim_workers: int = Field(2, ge=1, description="threads for re-simulations "
                               "(GET /campaigns/{id}/realisations/{i})")
    max_resim_per_key: int = Field(2, ge=1, description="re-simulations in flight per API key")
    no_workers_s: float = Field(120.0, gt=0, description="watchdog: a running campaign with no "
                                "progress and no dask worker for this long restarts the "
                                "embedded cluster, else fails")

    @field_validator("api_keys")
    @classmethod
    def _keys_parse(cls, v: SecretStr) -> SecretStr:
        parse_api_keys(v.get_secret_value())
        return v

    @field_validator("api_key_file")
    @classmethod
    def _key_file_parses(cls, v: Path | None) -> Path | None:
        if v is not None:
            read_key_file(v)
        return v

    def keys(self) -> dict[str, str]:
        """``{key: role}``: ``api_keys``, then the keys of ``api_key_file``."""
        keys = parse_api_keys(self.api_keys.get_secret_value())
        if self.api_key_file is not None:
            keys |= read_key_file(self.api_key_file)
        return keys

    def with_key(self, key: str, role: str = "write") -> ServiceSettings:
        """A copy with one more key (``gsc serve --api-key``)."""
        current = self.api_keys.get_secret_value()
        entry = f"{key}:{role}"
        parse_api_keys(entry)
        joined = f"{current},{entry}" if current else entry
        return self.model_copy(update={"api_keys": SecretStr(joined)})
