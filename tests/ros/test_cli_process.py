"""The ``drgmm`` command line and ``make models`` as processes of their own: the console script, and the exit status
and one-line error of a fresh interpreter (tests/model/test_cli.py runs every command in its process)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import pytest

from test_cli import (ENV, ERROR_CASES, N_CLASSES, _error_job, assert_one_line_error, bad_files, demos_file,  # noqa: F401
                      fitted, model_file, rollouts, work)


def run_process(*args: str | os.PathLike, timeout: float = 120) -> subprocess.CompletedProcess:
    """``python -m drgmm_core.cli ARGS`` in a fresh interpreter."""
    return subprocess.run([sys.executable, "-m", "drgmm_core.cli", *map(str, args)], capture_output=True,
                          text=True, env=ENV, timeout=timeout, stdin=subprocess.DEVNULL)


def test_console_script_exists_and_runs(model_file):
    script = Path(sys.executable).parent / "drgmm"
    if not script.exists():
        pytest.skip(f"console script {script} not installed")
    p = subprocess.run([str(script), "inspect", str(model_file), "--json"], capture_output=True, text=True,
                       env=ENV, timeout=120)
    assert p.returncode == 0, p.stderr
    assert json.loads(p.stdout)["n_components"] == N_CLASSES


# a usage error (argparse's exit) and a command's error (main's return), each in a fresh interpreter: the exit
# status and the one line are the process's own
PROCESS_ERROR_CASES = ["no command", "corrupt rollouts"]


def test_error_of_the_process_is_one_line_without_traceback(work, model_file, demos_file, rollouts, bad_files):
    cases = {name: (i, argv, needles) for i, (name, argv, needles) in enumerate(ERROR_CASES)}
    jobs = {name: _error_job(cases[name][0] + len(ERROR_CASES), cases[name][1], work, model_file, demos_file,
                             rollouts, bad_files) for name in PROCESS_ERROR_CASES}
    with ThreadPoolExecutor(max_workers=len(jobs)) as pool:
        futures = {name: pool.submit(run_process, *args) for name, (_, args) in jobs.items()}
        for name, f in futures.items():
            p = f.result()
            assert p.returncode == 2, (name, p.returncode, p.stderr)
            assert assert_one_line_error(p, *cases[name][2]).startswith("drgmm"), name
            assert not jobs[name][0].exists(), name


def test_make_models_command_exits_non_zero_without_the_letters(tmp_path):
    """What `make models` runs, as a process, with the letters data pointed at an empty folder."""
    env = dict(os.environ, DRGMM_LETTERS_DIR=str(tmp_path / "no_letters"))
    p = subprocess.run([sys.executable, "-m", "drgmm_core.experiments.shipped", "--out", str(tmp_path),
                        "--only", "letters"], capture_output=True, text=True, env=env, timeout=120)
    assert p.returncode == 1, (p.stdout, p.stderr)
    assert "letters: not rebuilt" in p.stderr and "DRGMM_LETTERS_DIR" in p.stderr
    assert not (tmp_path / "letters.npz").exists()
