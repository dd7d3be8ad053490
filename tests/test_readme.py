"""Every code block of the README runs as written: the Python blocks are executed, every
``kinepose`` line of the shell blocks parses with the real command line, and the "Run it"
commands run end to end on the shared real clip (skipped without ``../shared``)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
SHARED = ROOT.parent / "shared"


def _blocks(lang: str) -> list[str]:
    return re.findall(rf"```{lang}\n(.*?)```", README.read_text(), flags=re.S)


def _commands(block: str) -> list[list[str]]:
    """The ``kinepose`` command lines of a shell block, as argv lists (comments dropped)."""
    out = []
    for line in block.splitlines():
        line = line.split("  #")[0].strip()
        if line.startswith("kinepose "):
            out.append(shlex.split(line)[1:])
    return out


def test_readme_has_the_two_setup_commands_and_no_placeholder():
    text = README.read_text()
    assert 'pip install -e ".[dev]"' in text and "python -m pytest -q" in text
    assert len(text.splitlines()) <= 300
    for word in ("TODO", "HEADLINE_TABLE", "round 3", "issue 1"):
        assert word not in text


@pytest.mark.parametrize("index", range(len(_blocks("python"))))
def test_python_blocks_run_as_written(index):
    code = _blocks("python")[index]
    exec(compile(code, f"README python block {index}", "exec"), {})


def test_every_kinepose_line_parses():
    from kinepose_torch.cli.argtypes import normalize_argv
    from kinepose_torch.cli.main import _command_of, build_parser

    lines = [argv for block in _blocks("bash") for argv in _commands(block)]
    assert len(lines) >= 3
    for argv in lines:
        parser = build_parser(_command_of(argv))
        parser.parse_args(normalize_argv(argv, parser))


@pytest.mark.slow
@pytest.mark.skipif(not (SHARED / "data" / "videopose3d_h36m17.npy").is_file(),
                    reason="needs ../shared/data")
def test_run_it_block_end_to_end(tmp_path, monkeypatch, capsys):
    from kinepose_torch.cli.main import main

    run_it = next(b for b in _blocks("bash") if "kinepose demo" in b)
    monkeypatch.chdir(tmp_path)
    for argv in _commands(run_it):
        argv = [a.replace("../shared", str(SHARED)) for a in argv]
        if argv[0] == "demo":
            argv += ["--frames", "8"]  # the same command, on shorter clips
        assert main(argv) == 0, (argv, capsys.readouterr().err[-2000:])
    assert (tmp_path / "vp.bvh").is_file() and (tmp_path / "vp.npz").is_file()
    assert (tmp_path / "vp.quality.json").is_file()
    assert "<html" in (tmp_path / "vp.html").read_text().lower()
