"""tools/flake_tally.py: runs pytest N times, tallies the failures per test from the JUnit reports, exit 1 on any."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
TOOL = REPO / "tools" / "flake_tally.py"


def _run(tmp_path: Path, body: str, *args: str) -> subprocess.CompletedProcess:
    (tmp_path / "test_sample.py").write_text(textwrap.dedent(body))
    return subprocess.run([sys.executable, str(TOOL), "--select", f"{tmp_path}", *args],
                          cwd=REPO, capture_output=True, text=True, timeout=300)


def test_a_test_that_fails_in_one_run_of_two_is_named_with_that_run_and_its_error(tmp_path: Path) -> None:
    marker = tmp_path / "ran_once"
    res = _run(tmp_path, f"""
        from pathlib import Path
        M = Path({str(marker)!r})

        def test_fine():
            pass

        def test_flaky():
            first = not M.exists()
            M.touch()
            assert not first, "first run fails"
        """, "--runs", "2")
    assert res.returncode == 1, res.stdout + res.stderr
    lines = res.stdout.splitlines()
    runs = [ln.split() for ln in lines if ln[:3].strip().isdigit()]
    assert [r[:4] for r in runs] == [["1", "1", "1", "0"], ["2", "2", "0", "0"]], res.stdout
    i = next(i for i, ln in enumerate(lines) if "test_sample.py::test_flaky" in ln or "test_sample::test_flaky" in ln)
    assert lines[i].endswith("failed in run 1 of 2"), lines[i]
    assert "first run fails" in lines[i + 1]
    assert "2 runs, 1 failures, 1 failing tests" in res.stdout


def test_all_passing_runs_exit_zero_and_a_run_without_a_report_counts_as_failed(tmp_path: Path) -> None:
    res = _run(tmp_path, """
        def test_fine():
            pass
        """, "--runs", "2")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "2 runs, 0 failures, 0 failing tests" in res.stdout
    res = subprocess.run([sys.executable, str(TOOL), "--runs", "1", "--select", f"{tmp_path}", "--",
                          "--no-such-option"], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert res.returncode == 1 and "no report" in res.stdout, res.stdout


def test_an_interrupted_tally_prints_what_ran_and_exits_130(tmp_path: Path) -> None:
    import signal
    import time

    started = tmp_path / "started"
    (tmp_path / "test_sample.py").write_text(textwrap.dedent(f"""
        import time
        from pathlib import Path

        def test_fine():
            pass

        def test_slow():
            Path({str(started)!r}).touch()
            time.sleep(120)

        def test_never_reached():
            pass
        """))
    p = subprocess.Popen([sys.executable, str(TOOL), "--runs", "3", "--select", str(tmp_path)], cwd=REPO,
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    end = time.monotonic() + 120
    while not started.exists() and time.monotonic() < end and p.poll() is None:
        time.sleep(0.05)
    assert started.exists()
    p.send_signal(signal.SIGINT)
    out, _ = p.communicate(timeout=120)
    assert p.returncode == 130, out
    row = next(ln.split() for ln in out.splitlines() if ln.startswith("  1 "))
    assert row[:4] == ["1", "1", "0", "0"] and "interrupted" in out, out
    assert "1 runs, 0 failures, 0 failing tests" in out
