"""The READMEs work as printed: their commands and code blocks run, their claims match the code.

Commands are run as written, except that ``.venv/bin/`` means the environment running the tests
(the same place in CI) and that runs happen in a scratch folder (so that ``runs/`` of the checkout
stays untouched; ``fmus/`` and ``interop/`` are linked into it).
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import NamedTuple

import pytest
from helpers import REPO

VENV_BIN = Path(sys.executable).parent
#: commands of README.md not run here, and why
NOT_RUN = {
    "iqv-paper": "the whole paper suite (83 runs, minutes on 2 cores; tests/paper/test_paper_suite.py runs a subset)",
}


class Block(NamedTuple):
    lang: str
    text: str
    line: int


def blocks(path: Path) -> list[Block]:
    out, lines = [], path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = re.match(r"^```(\w*)\s*$", lines[i])
        if m:
            j = next(k for k in range(i + 1, len(lines)) if lines[k].startswith("```"))
            out.append(Block(m.group(1), "\n".join(lines[i + 1:j]), i + 1))
            i = j
        i += 1
    return out


def commands(block: Block) -> list[str]:
    """The command lines of a shell block (comments dropped, continuation lines joined)."""
    text = block.text.replace("\\\n", " ")
    out = []
    for ln in text.splitlines():
        ln = ln.split("  #")[0].strip()
        if ln and not ln.startswith("#"):
            out.append(ln)
    return out


def env() -> dict[str, str]:
    return dict(os.environ, PYTHONPATH=str(REPO), MPLBACKEND="Agg")


def scratch(tmp_path: Path) -> Path:
    for name in ("fmus", "interop"):
        if not (tmp_path / name).exists():
            (tmp_path / name).symlink_to(REPO / name, target_is_directory=True)
    return tmp_path


README = REPO / "README.md"
README_BLOCKS = blocks(README)
USER_COMMANDS = [c for b in README_BLOCKS[1:] if b.lang == "bash" for c in commands(b) if "iqv-sweep" not in c]
#: the campaign block: its commands build on each other (plot reads what the first wrote)
SWEEP_BLOCK = next(b for b in README_BLOCKS if b.lang == "bash" and "iqv-sweep" in b.text)


def test_the_first_two_commands_are_the_ci_commands():
    first = README_BLOCKS[0]
    assert first.lang == "bash" and commands(first) == [
        "python3 -m venv .venv && .venv/bin/pip install -e '.[test]' && .venv/bin/iqv-cosim",
        ".venv/bin/python -m pytest -q"]
    ci = (REPO / ".ci" / "run").read_text()
    assert all(c in ci for c in commands(first))


def test_the_overview_at_the_top_is_a_150_dpi_png():
    from PIL import Image

    text = README.read_text(encoding="utf-8")
    m = re.search(r"!\[[^\]]*\]\((docs/overview\.png)\)", text)
    assert m and m.start() < text.index("\n---\n")
    with Image.open(REPO / m.group(1)) as im:
        assert im.format == "PNG" and im.info["dpi"][0] == pytest.approx(150, abs=0.5)


@pytest.mark.parametrize("command", USER_COMMANDS, ids=[c[:60] for c in USER_COMMANDS])
def test_readme_commands_run(fmus, tmp_path, command):
    tool = shlex.split(command)[0]
    why = next((w for k, w in NOT_RUN.items() if tool.endswith(k)), None)
    if why:
        pytest.skip(f"not run here: {why}")
    argv = shlex.split(command.replace(".venv/bin/", f"{VENV_BIN}/"))
    res = subprocess.run(argv, cwd=scratch(tmp_path), env=env(), capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "Traceback" not in res.stderr
    if "--ordering jacobi" in command:  # the README quotes what this one prints
        text = README.read_text(encoding="utf-8")
        for quoted in ("tau_r command chatters for 51 s: up to 6 sign\nchanges/s", "tau_r at its limit"):
            assert quoted.replace("\n", " ") in res.stdout and quoted in text


def test_readme_campaign_commands_run_in_order(fmus, tmp_path):
    # as printed, with the horizon cut to 1 s (a shipped study is 352 runs of up to 120 s): the options,
    # the campaign file, the designs, the engines and the plot of what the first command wrote
    (tmp_path / "campaigns").symlink_to(REPO / "campaigns", target_is_directory=True)
    for command in commands(SWEEP_BLOCK):
        argv = shlex.split(command.replace(".venv/bin/", f"{VENV_BIN}/"))
        if argv[1] != "plot":
            argv += ["--t-final", "1"]
        res = subprocess.run(argv, cwd=scratch(tmp_path), env=env(), capture_output=True, text=True, timeout=600)
        assert res.returncode == 0, (command, res.stderr[-2000:])
        assert "Traceback" not in res.stderr
    assert (tmp_path / "runs" / "heading" / "results.parquet").is_file()
    assert any((tmp_path / "runs" / "heading" / "plots").glob("*.png"))
    assert (tmp_path / "runs" / "mc" / "results.parquet").is_file()


@pytest.mark.parametrize("block", [b for b in README_BLOCKS if b.lang == "python"], ids=lambda b: f"line{b.line}")
def test_readme_python_blocks_run(fmus, tmp_path, block):
    script = tmp_path / "example.py"
    script.write_text(block.text)
    res = subprocess.run([sys.executable, str(script)], cwd=scratch(tmp_path), env=env(), capture_output=True,
                         text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    if "run_campaign" in block.text:   # a 27-case campaign on 2 workers: one maximum per m13 level
        assert "plant.m13" in res.stdout and len(res.stdout.strip().splitlines()) >= 4, res.stdout
    else:
        assert res.stdout.startswith("MIA y_e = ") and "paper column: False ['model error +0.2 (paper: 0)']" \
            in res.stdout


def test_the_readme_glossary_covers_the_summary_and_the_warnings():
    from orchestrator.results import summary

    text = README.read_text(encoding="utf-8")
    for term in ("x_e, y_e", "MIA", "MIAC", "RMS ‖e‖", "K, K1..K3", "Δζ", "settling time", "ψ_d"):
        assert f"| {term}" in text, term
    for kind in ("chattering", "saturation", "not settled", "final error", "paper ratio"):
        assert f"| {kind} |" in text, kind
    # the thresholds the README states are the code's
    assert f"≥ {summary.CHATTER_RATE:g} times per second" in text
    assert f"{summary.CHATTER_DEADBAND:.0%}".replace("%", " %") in text
    assert f"≥ {summary.CHATTER_MIN_TIME:g} s" in text
    assert f"≥ {summary.SATURATION_SHARE:.0%}".replace("%", " %") in text
    assert f"above {summary.FINAL_ERROR_LIMIT:g} m" in text
    assert f"[{summary.RATIO_BAND[0]:g}, {summary.RATIO_BAND[1]:g}]" in text
    assert f"more than {summary.RATIO_FLOOR_POSITION:g} m" in text and f"({summary.SETTLING_BAND:g} m)" in text


# -- interop/README.md ---------------------------------------------------------------------------------

INTEROP = REPO / "interop" / "README.md"


def test_interop_readme_has_no_machine_specific_path():
    text = INTEROP.read_text(encoding="utf-8")
    for pattern in (r"/work/", r"/root/", r"/home/", r"\.pyenv/versions", r"python3\.\d+/site-packages"):
        assert not re.search(pattern, text), pattern


def _rows(text: str) -> list[list[float]]:
    return [[float(v) for v in ln.split()] for ln in text.splitlines() if re.match(r"^\d+ ", ln)]


def test_interop_host_recipe_runs_as_written(fmus, tmp_path):
    recipe = next(b for b in blocks(INTEROP) if b.lang == "sh" and "hostenv" in b.text)
    script = recipe.text.replace(".venv/bin/", f"{VENV_BIN}/")
    res = subprocess.run(["bash", "-euo", "pipefail", "-c", script], cwd=scratch(tmp_path), env=env(),
                         capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    rows = _rows(res.stdout)
    # interop.chost.run prints steps 0, 400, ..., 1600 (12 digits), the hand-made call the same (17 digits)
    assert len(rows) == 10 and [r[0] for r in rows] == [0, 400, 800, 1200, 1600] * 2
    for a, b in zip(rows[:5], rows[5:]):
        assert a == pytest.approx(b, rel=1e-10, abs=1e-12)
    assert rows[-1][2] > 30.0                         # it moved: 80 s of 90 N surge thrust


def test_interop_native_plant_commands_run(fmus, tmp_path):
    block = next(b for b in blocks(INTEROP) if b.lang == "sh" and "native_vessel.build" in b.text)
    for command in commands(block):
        argv = shlex.split(command.replace(".venv/bin/", f"{VENV_BIN}/"))
        res = subprocess.run(argv, cwd=scratch(tmp_path), env=env(), capture_output=True, text=True, timeout=600)
        assert res.returncode == 0, (command, res.stderr)
