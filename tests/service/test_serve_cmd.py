"""``gsc serve`` options: they override the GSC_* environment; bad ones exit 2 naming the
option. (Starting the server itself is covered by the crash test, which runs ``gsc serve``.)"""

from __future__ import annotations

from pathlib import Path

import pytest

from service.cli import build_parser, main
from service.serve_cmd import settings_from_args


def _settings(argv, monkeypatch, **env):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    return settings_from_args(build_parser().parse_args(["serve", *argv]))


def test_options_override_the_environment(monkeypatch, tmp_path):
    s = _settings(["--data-dir", str(tmp_path), "--workers", "3", "--api-key", "k-one",
                   "--api-key", "k-two"], monkeypatch, GSC_SCHEDULER="tcp://10.0.0.1:8786",
                  GSC_API_KEYS="env-key:read", GSC_MAX_QUEUED="7")
    assert s.data_dir == Path(tmp_path) and s.workers == 3 and s.scheduler is None
    assert s.keys() == {"env-key": "read", "k-one": "write", "k-two": "write"}
    assert s.max_queued == 7
    s = _settings(["--scheduler", "tcp://127.0.0.1:18710"], monkeypatch, GSC_WORKERS="2")
    assert s.scheduler == "tcp://127.0.0.1:18710" and s.workers is None


def test_defaults(monkeypatch):
    for k in ("GSC_SCHEDULER", "GSC_DATA_DIR", "GSC_API_KEYS", "GSC_WORKERS"):
        monkeypatch.delenv(k, raising=False)
    args = build_parser().parse_args(["serve"])
    assert (args.host, args.port) == ("127.0.0.1", 8000)
    s = settings_from_args(args)
    assert s.data_dir == Path("gsc-data") and s.scheduler is None and s.keys() == {}


@pytest.mark.parametrize(
    ("argv", "env", "words"),
    [
        (["--port", "70000"], {}, "--port: must be in 1..65535"),
        (["--workers", "0"], {}, "--workers: must be >= 1"),
        (["--api-key", "has space"], {}, "--api-key"),
        (["--workers", "2", "--scheduler", "tcp://x:1"], {}, "not allowed with argument"),
        ([], {"GSC_MAX_CONCURRENT": "-1"}, "GSC_MAX_CONCURRENT"),
    ],
)
def test_bad_options_exit_2_naming_them(argv, env, words, monkeypatch, capsys):
    for k, v in env.items():
        monkeypatch.setenv(k, v)
    assert main(["serve", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("gsc: error:") and words in err and err.count("\n") == 1
