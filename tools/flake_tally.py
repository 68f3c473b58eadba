"""Run the ROS test modules several times in a row and tally what failed, to tell a flaky test from a broken one.

    python tools/flake_tally.py [--runs 5] [--workers 2] [--select "-m ros tests/ros"] [--keep DIR] [-- PYTEST_ARGS]

Each run is one ``pytest`` process (``-n WORKERS --dist loadgroup`` through pytest-xdist when WORKERS > 0, as
``make test``) writing a JUnit XML report (``--junitxml``); the reports are parsed, never the console output. The
tally prints, per run, the tests passed, failed (failures and errors), skipped and the run's seconds, then every test
that failed with the runs it failed in and the first line of its first error. A failed assertion is never retried. Exit status 1 when any run had a
failure or did not produce its report, else 0. Ctrl-C (SIGINT, or SIGTERM) stops the current run, prints the tally of what
ran (the interrupted run with the tests it finished) and exits 130.

The child pytest gets loopback DDS (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and drgmm's Fast DDS localhost
profile, where the caller set none) and one BLAS thread; DRGMM_TEST_DOMAIN is passed through (``--domain`` sets it):
tests/conftest.py shares the domains out to the xdist workers from it.
"""

from __future__ import annotations

import argparse
import os
import shlex
import signal
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
PROFILE = REPO / "drgmm_ros" / "config" / "fastdds_localhost.xml"
DEFAULT_SELECT = "-m ros tests/ros"


@dataclass
class RunResult:
    """One pytest run: counts from its JUnit report, wall seconds, pytest's exit code, failures by test id."""

    index: int
    seconds: float
    returncode: int
    passed: int = 0
    failed: int = 0
    skipped: int = 0
    reported: bool = True
    interrupted: bool = False
    failures: dict[str, str] = field(default_factory=dict)  # test id -> first error line


def test_id(classname: str, name: str, root: Path = REPO) -> str:
    """``tests.ros.test_x.TestY`` + ``test_z`` -> ``tests/ros/test_x.py::TestY::test_z`` (the longest dotted prefix
    that names a file under ``root``; the dotted name itself when none does)."""
    parts = classname.split(".") if classname else []
    for cut in range(len(parts), 0, -1):
        path = Path(*parts[:cut]).with_suffix(".py")
        if (root / path).is_file():
            return "::".join([path.as_posix(), *parts[cut:], name])
    return "::".join([*filter(None, [classname]), name])


def first_line(element: ET.Element) -> str:
    """The first non-empty line of a failure/error element's message, else of its text."""
    for text in (element.get("message") or "", element.text or ""):
        for line in text.splitlines():
            if line.strip():
                return line.strip()
    return element.tag


def parse_report(xml_path: Path, run: RunResult, root: Path = REPO) -> None:
    """Fill ``run``'s counts and failures from the JUnit XML report at ``xml_path`` (pytest's ``--junitxml``)."""
    tree = ET.parse(xml_path)
    for case in tree.iter("testcase"):
        if not case.get("name"):  # the placeholder an interrupted run leaves
            continue
        tid = test_id(case.get("classname", ""), case.get("name", ""), root)
        bad = [c for c in case if c.tag in ("failure", "error")]
        if bad:
            run.failures.setdefault(tid, first_line(bad[0]))
        elif any(c.tag == "skipped" for c in case):
            run.skipped += 1
        else:
            run.passed += 1
    run.failed = len(run.failures)


def child_env(domain: str | None) -> dict[str, str]:
    """The environment of a run: the caller's, with loopback DDS and one BLAS thread where unset."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(PROFILE))
    env.setdefault("FASTDDS_DEFAULT_PROFILES_FILE", str(PROFILE))
    env.setdefault("OPENBLAS_NUM_THREADS", "1")
    if domain is not None:
        env["DRGMM_TEST_DOMAIN"] = env["ROS_DOMAIN_ID"] = domain
    return env


def run_once(index: int, pytest_args: list[str], workers: int, out_dir: Path, domain: str | None) -> RunResult:
    """One pytest process over ``pytest_args``; its report goes to ``out_dir/run<index>.xml``."""
    xml_path = out_dir / f"run{index}.xml"
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={xml_path}"]
    # as make test runs them: a module's tests on one worker (tests/conftest.py's xdist groups)
    cmd += ["-n", str(workers), "--dist", "loadgroup"] if workers > 0 else []
    cmd += pytest_args
    log = out_dir / f"run{index}.log"
    t0 = time.monotonic()
    interrupted = False
    with open(log, "w") as out:
        p = subprocess.Popen(cmd, cwd=REPO, env=child_env(domain), stdout=out, stderr=subprocess.STDOUT)
        try:
            rc = p.wait()
        except KeyboardInterrupt:  # stop the run as Ctrl-C stops pytest: it still writes what it has
            interrupted = True
            try:  # a Ctrl-C at the terminal reached pytest too; a SIGINT sent to this process alone did not
                rc = p.wait(2)
            except subprocess.TimeoutExpired:
                p.send_signal(signal.SIGINT)
            try:
                rc = p.wait(60)
            except subprocess.TimeoutExpired:
                p.kill()
                rc = p.wait()
    run = RunResult(index, time.monotonic() - t0, rc, interrupted=interrupted)
    if xml_path.is_file():
        parse_report(xml_path, run)
    else:
        run.reported = False
    return run


def tally(runs: list[RunResult]) -> str:
    """The printed tally: one line per run, then each failing test with the runs it failed in."""
    lines = ["run  passed  failed  skipped  seconds  exit"]
    for r in runs:
        note = ("  (interrupted: the tests it finished)" if r.interrupted
                else "" if r.reported else "  (no report: pytest did not finish)")
        lines.append(f"{r.index:>3}  {r.passed:>6}  {r.failed:>6}  {r.skipped:>7}  {r.seconds:>7.0f}  {r.returncode:>4}"
                     f"{note}")
    failing: dict[str, list[tuple[int, str]]] = {}
    for r in runs:
        for tid, line in r.failures.items():
            failing.setdefault(tid, []).append((r.index, line))
    total = sum(r.failed for r in runs)
    lines.append(f"{len(runs)} runs, {total} failures, {len(failing)} failing tests"
                 + ("" if all(r.reported for r in runs) else ", some runs without a report"))
    for tid in sorted(failing):
        seen = failing[tid]
        lines.append(f"{tid}: failed in run{'s' if len(seen) > 1 else ''} {', '.join(str(i) for i, _ in seen)} "
                     f"of {len(runs)}")
        lines.append(f"    {seen[0][1]}")
    return "\n".join(lines)


def clean(runs: list[RunResult]) -> bool:
    """Every run reported and none failed (pytest exit 0, or 5 when nothing was selected, is not asked for:
    the reports decide)."""
    return all(r.reported and r.failed == 0 for r in runs)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    extra: list[str] = []
    if "--" in argv:
        cut = argv.index("--")
        argv, extra = argv[:cut], argv[cut + 1:]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5, help="runs in a row (default 5)")
    ap.add_argument("--workers", type=int, default=0, help="pytest-xdist workers per run (-n; 0: no xdist)")
    ap.add_argument("--select", default=DEFAULT_SELECT, help=f"pytest arguments selecting the tests "
                                                             f"(default {DEFAULT_SELECT!r})")
    ap.add_argument("--domain", default=None, help="base DDS domain (DRGMM_TEST_DOMAIN; the workers take the next)")
    ap.add_argument("--keep", type=Path, default=None,
                    help="directory for the reports and logs (default: a temporary one)")
    args = ap.parse_args(argv)
    if args.runs < 1:
        ap.error("--runs must be at least 1")
    if args.workers < 0:
        ap.error("--workers must be 0 or more")
    pytest_args = shlex.split(args.select) + extra

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    signal.signal(signal.SIGINT, interrupt)  # also when started in the background (SIGINT ignored there)
    signal.signal(signal.SIGTERM, interrupt)
    with tempfile.TemporaryDirectory(prefix="flake_tally_") as tmp:
        out_dir = args.keep if args.keep is not None else Path(tmp)
        out_dir.mkdir(parents=True, exist_ok=True)
        runs: list[RunResult] = []
        for i in range(1, args.runs + 1):
            r = run_once(i, pytest_args, args.workers, out_dir, args.domain)
            runs.append(r)
            if r.interrupted:
                print(f"run {i}: interrupted")
                break
            print(f"run {i}: {r.passed} passed, {r.failed} failed, {r.skipped} skipped, {r.seconds:.0f} s"
                  + ("" if r.reported else f" (no report, exit {r.returncode}; log {out_dir / f'run{i}.log'})"),
                  flush=True)
            if not r.reported:
                print("\n".join("    " + ln for ln in (out_dir / f"run{i}.log").read_text().splitlines()[-5:]))
        print(tally(runs))
    if any(r.interrupted for r in runs):
        return 130
    return 0 if clean(runs) else 1


if __name__ == "__main__":
    sys.exit(main())
