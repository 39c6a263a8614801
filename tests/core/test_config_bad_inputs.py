"""Config files that are not config files: each is one line naming the path and what was expected, never a
traceback, a hang (a device, a pipe) or unbounded reading."""

from __future__ import annotations

import os

import pytest

from drivemrp.cli import main


def _bad_paths(tmp_path):
    fifo = tmp_path / "a-pipe"
    os.mkfifo(fifo)   # opening it would block until a writer comes
    big = tmp_path / "big.yaml"
    big.write_text("seed: 1\n" + "# padding\n" * 120_000)
    deep = tmp_path / "deep.yaml"
    deep.write_text("seed: " + "[" * 5000 + "]" * 5000 + "\n")
    latin = tmp_path / "latin.yaml"
    latin.write_bytes("seed: 1  # caf\xe9\n".encode("latin-1"))
    return {"/dev/zero": "not a regular file", str(tmp_path): "not a regular file", str(fifo): "not a regular file",
            str(big): "over 1 MiB", str(deep): "nested too deeply", str(latin): "not UTF-8",
            str(tmp_path / "absent.yaml"): "config file not found"}


def test_each_bad_config_path_is_one_line(tmp_path, capsys):
    for path, message in _bad_paths(tmp_path).items():
        assert main(["config", "show", "synth", "--config", path]) == 2, path
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and path in err[0] and message in err[0], (path, err)


@pytest.mark.parametrize("override, message", [
    ("seed=" + "[" * 5000 + "]" * 5000, "nested too deeply"), ("seed", "expected KEY=VALUE")])
def test_a_bad_override_is_one_line(override, message, capsys):
    assert main(["config", "show", "synth", "--set", override]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
