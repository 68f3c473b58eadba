"""The ``drgmm`` command line: JSON outputs and one-line errors without tracebacks.

The commands run in this process (:func:`drgmm_core.cli.main` with its output captured: an interpreter's start is
most of a command's time); tests/ros/test_cli_process.py runs the console script and the error path as processes."""

from __future__ import annotations

import contextlib
import io
import json
import os
import re
import subprocess
from pathlib import Path

import numpy as np
import pytest

from drgmm_core.experiments.datasets import make_shapes
from drgmm_core.model import DrGmmModel

ENV = dict(os.environ)
FIT_KEYS = {"n_demos", "n_dofs", "n_basis", "n_params", "n_latent", "explained_variance", "n_components",
            "component_rule", "barcode", "log_likelihood"}
N_CLASSES = 3


def run(*args: str | os.PathLike) -> subprocess.CompletedProcess:
    """``drgmm_core.cli.main(ARGS)`` in this process, as a process's result: its exit status (``main``'s return or
    ``SystemExit``'s code) and what it wrote on stdout and stderr. Any other exception propagates (a traceback).
    The BLAS variables ``main`` sets for its process are restored after it."""
    from drgmm_core.cli import main
    from drgmm_core.threads import BLAS_ENV_VARS

    saved = {var: os.environ.get(var) for var in BLAS_ENV_VARS}
    out, err = io.StringIO(), io.StringIO()
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main([str(a) for a in args])
            except SystemExit as exc:
                code = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 1)
    finally:
        for var, value in saved.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value
    return subprocess.CompletedProcess(["drgmm", *map(str, args)], code, out.getvalue(), err.getvalue())


def ok_json(*args) -> dict:
    p = run(*args)
    assert p.returncode == 0, p.stderr
    assert p.stderr == "", p.stderr
    return json.loads(p.stdout)


def assert_one_line_error(p: subprocess.CompletedProcess, *needles: str) -> str:
    assert p.returncode != 0, (p.stdout, p.stderr)
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout
    lines = p.stderr.strip("\n").split("\n")
    assert len(lines) == 1 and lines[0].strip(), repr(p.stderr)
    assert p.stderr.endswith("\n")
    assert p.stdout == ""
    for n in needles:
        assert n in lines[0], lines[0]
    return lines[0]


# ----------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("cli")


@pytest.fixture(scope="module")
def demos_file(work) -> Path:
    path = work / "demos.npz"
    make_shapes(n_classes=N_CLASSES, demos_per_class=(8, 12), seed=0).save(path)
    return path


@pytest.fixture(scope="module")
def fitted(work, demos_file) -> tuple[Path, dict]:
    path = work / "model.npz"
    out = ok_json("fit", demos_file, "-o", path, "--json")
    return path, out


@pytest.fixture(scope="module")
def model_file(fitted) -> Path:
    return fitted[0]


@pytest.fixture(scope="module")
def rollouts(work, model_file) -> tuple[Path, dict]:
    m = DrGmmModel.load(model_file)
    rng = np.random.default_rng(0)
    contexts = rng.integers(1, N_CLASSES + 1, 15).astype(float)[:, None]
    latents = np.stack([m.sample(c, 1, seed=i)[0].latent for i, c in enumerate(contexts)])
    rewards = -np.linalg.norm(latents - latents[0], axis=1)
    arrays = {"contexts": contexts, "latents": latents, "rewards": rewards}
    path = work / "rollouts.npz"
    np.savez(path, **arrays)
    return path, arrays


# ----------------------------------------------------------------------------------------------- fit
def test_fit_json_has_exactly_the_documented_keys(fitted, demos_file):
    path, out = fitted
    assert FIT_KEYS <= set(out) <= FIT_KEYS | {"model"}
    n_demos = np.load(demos_file)["contexts"].shape[0]
    assert out["n_demos"] == n_demos
    assert (out["n_dofs"], out["n_basis"], out["n_params"]) == (2, 10, 20)
    assert 1 <= out["n_latent"] <= 20
    assert 0.98 <= out["explained_variance"] <= 1.0
    assert out["n_components"] == N_CLASSES
    assert out["component_rule"] == "persistent-homology"
    assert isinstance(out["log_likelihood"], float) and np.isfinite(out["log_likelihood"])
    bars = out["barcode"]
    assert len(bars) == n_demos
    assert bars[0][1] is None  # the immortal bar
    assert all(b == 0.0 and d is not None and d > 0 for b, d in bars[1:])
    assert path.is_file()
    m = DrGmmModel.load(path)
    assert m.n_latent_ == out["n_latent"] and m.gmm_.n_components == out["n_components"]


def test_fit_text_output(work, demos_file):
    p = run("fit", demos_file, "-o", work / "text_model.npz")
    assert p.returncode == 0, p.stderr
    assert "K=3" in p.stdout and "persistent-homology" in p.stdout
    assert (work / "text_model.npz").is_file()


def test_fit_with_fixed_n_latent_n_components_and_n_basis(work, demos_file):
    path = work / "fixed.npz"
    out = ok_json("fit", demos_file, "-o", path, "--n-latent", "4", "--n-components", "2", "--n-basis", "8",
                  "--seed", "5", "--json")
    assert out["n_latent"] == 4
    assert out["n_components"] == 2
    assert out["component_rule"] == "fixed"
    assert out["barcode"] is None
    assert (out["n_basis"], out["n_params"]) == (8, 16)
    m = DrGmmModel.load(path)
    assert (m.n_latent_, m.gmm_.n_components, m.n_basis, m.seed) == (4, 2, 8, 5)


def test_fit_rho_controls_n_latent(work, demos_file, fitted):
    low = ok_json("fit", demos_file, "-o", work / "rho.npz", "--rho", "0.6", "--json")
    assert low["n_latent"] < fitted[1]["n_latent"]
    assert 0.6 <= low["explained_variance"] < fitted[1]["explained_variance"]


def test_fit_aligns_the_demonstrations_in_time_by_default_and_records_it(work, demos_file, fitted):
    """--align dtw (the default) fits on the DTW-aligned demonstrations (drgmm_core.model.alignment), --align none on
    the demonstrations as they are; the model's provenance records which."""
    from drgmm_core.model.alignment import align_demos
    from drgmm_core.model.demos import DemoSet

    dtw = DrGmmModel.load(fitted[0])
    rec = dtw.provenance_["time_alignment"]
    assert rec["method"] == "dtw" and rec["n_iter"] >= 1 and 0 < rec["max_shift"] < 0.5
    assert rec["label_entries"] == [0]  # the class index: each demonstration aligned within its class
    none_path = work / "unaligned.npz"
    ok_json("fit", demos_file, "-o", none_path, "--align", "none", "--json")
    unaligned = DrGmmModel.load(none_path)
    assert unaligned.provenance_["time_alignment"] == {"method": "none"}
    ds = DemoSet.load(demos_file)
    # the default's model is the model of the aligned demonstrations, the other that of the demonstrations
    np.testing.assert_allclose(dtw.training_x_, DrGmmModel().fit(align_demos(ds)[0]).training_x_, atol=1e-9)
    np.testing.assert_allclose(unaligned.training_x_, DrGmmModel().fit(ds).training_x_, atol=1e-9)
    assert dtw.training_x_.shape != unaligned.training_x_.shape or not np.allclose(dtw.training_x_,
                                                                                    unaligned.training_x_, atol=1e-3)


# ----------------------------------------------------------------------------------------------- condition
def test_condition_in_support(model_file):
    out = ok_json("condition", model_file, "--context", "2", "--json")
    assert set(out) == {"weights", "in_support", "component", "mean_trajectory"}
    w = np.array(out["weights"])
    assert w.shape == (N_CLASSES,) and np.all(w >= 0) and abs(w.sum() - 1) < 1e-9
    assert out["in_support"] is True
    assert isinstance(out["component"], int) and 0 <= out["component"] < N_CLASSES
    traj = np.array(out["mean_trajectory"])
    assert traj.shape == (100, 2)
    m = DrGmmModel.load(model_file)
    r = m.condition(np.array([2.0]))
    assert r.component == out["component"]
    np.testing.assert_allclose(w, r.responsibilities, rtol=0, atol=1e-12)
    np.testing.assert_allclose(traj, m.trajectory(r.latent_mean, 100), rtol=1e-12, atol=1e-12)


def test_condition_each_class_selects_a_different_component(model_file):
    comps = [ok_json("condition", model_file, "--context", str(k), "--json")["component"]
             for k in range(1, N_CLASSES + 1)]
    assert sorted(comps) == list(range(N_CLASSES))


def test_condition_n_steps(model_file):
    out = ok_json("condition", model_file, "--context", "1", "--n-steps", "30", "--json")
    assert np.array(out["mean_trajectory"]).shape == (30, 2)


@pytest.mark.parametrize("flag", [["--context", "-1.5"], ["--context=-1.5"], ["--context", "9"]])
def test_condition_out_of_support_and_negative_values(model_file, flag):
    out = ok_json("condition", model_file, *flag, "--json")
    assert out["in_support"] is False
    assert out["component"] is None
    assert out["mean_trajectory"] is None
    w = np.array(out["weights"])
    assert w.shape == (N_CLASSES,) and np.all(np.isfinite(w)) and abs(w.sum() - 1) < 1e-9


def test_condition_text_output(model_file):
    p = run("condition", model_file, "--context", "1")
    assert p.returncode == 0 and p.stdout.startswith("component ")
    p = run("condition", model_file, "--context", "-4")
    assert p.returncode == 0 and p.stdout.startswith("no action")


# ----------------------------------------------------------------------------------------------- sample
def test_sample_reproducible(model_file):
    args = ("sample", model_file, "--context", "3", "--json", "--n", "3", "--seed", "1")
    a = ok_json(*args)
    b = ok_json(*args)
    assert a == b
    assert len(a["samples"]) == 3
    m = DrGmmModel.load(model_file)
    expected_comp = m.condition(np.array([3.0])).component
    for s in a["samples"]:
        assert set(s) == {"component", "latent", "trajectory"}
        assert s["component"] == expected_comp
        assert len(s["latent"]) == m.n_latent_
        traj = np.array(s["trajectory"])
        assert traj.shape == (100, 2)
        np.testing.assert_allclose(traj, m.trajectory(np.array(s["latent"]), 100), rtol=1e-12, atol=1e-12)
    assert len({tuple(s["latent"]) for s in a["samples"]}) == 3
    c = ok_json("sample", model_file, "--context", "3", "--json", "--n", "3", "--seed", "2")
    assert c["samples"][0]["latent"] != a["samples"][0]["latent"]


def test_sample_out_of_support_gives_no_samples(model_file):
    out = ok_json("sample", model_file, "--context", "-2.5", "--json", "--n", "2", "--seed", "0")
    assert out == {"samples": []}


# ----------------------------------------------------------------------------------------------- update / inspect
INSPECT_KEYS = {"format_version", "n_dofs", "n_basis", "n_latent", "n_components", "context_names",
                "context_min", "context_max"}


def test_inspect_json(model_file, fitted):
    out = ok_json("inspect", model_file, "--json")
    assert INSPECT_KEYS <= set(out)
    assert out["format_version"] == 1
    assert out["version"] == 0
    assert (out["n_dofs"], out["n_basis"]) == (2, 10)
    assert out["n_latent"] == fitted[1]["n_latent"]
    assert out["n_components"] == N_CLASSES
    assert out["context_names"] == ["class"]
    assert out["context_min"] == [1.0] and out["context_max"] == [float(N_CLASSES)]


def test_inspect_text(model_file):
    p = run("inspect", model_file)
    assert p.returncode == 0
    assert "n_components: 3" in p.stdout and "format_version: 1" in p.stdout


def test_update_writes_version_1(work, model_file, rollouts):
    path, arrays = rollouts
    out_path = work / "updated.npz"
    before = model_file.read_bytes()
    out = ok_json("update", model_file, path, "-o", out_path, "--json")
    assert out["version"] == 1
    assert out["n_rollouts"] == len(arrays["rewards"])
    assert abs(sum(out["weights"]) - 1) < 1e-9 and len(out["weights"]) == N_CLASSES
    assert {"eta", "kl", "n_iter", "mean_reward"} <= set(out)
    np.testing.assert_allclose(out["mean_reward"], arrays["rewards"].mean())
    ins = ok_json("inspect", out_path, "--json")
    assert ins["version"] == 1
    assert ins["provenance"]["source"] == "update"
    assert ok_json("inspect", model_file, "--json")["version"] == 0
    assert model_file.read_bytes() == before
    # a second update from the updated model counts on
    out2 = ok_json("update", out_path, path, "-o", work / "updated2.npz", "--json")
    assert out2["version"] == 2


# ----------------------------------------------------------------------------------------------- errors
@pytest.fixture(scope="module")
def bad_files(work, model_file, rollouts) -> dict[str, Path]:
    rng = np.random.default_rng(0)
    files = {}
    files["corrupt"] = work / "corrupt.npz"
    files["corrupt"].write_bytes(rng.bytes(3000))
    files["truncated"] = work / "truncated.npz"
    files["truncated"].write_bytes(model_file.read_bytes()[:2000])
    files["plain"] = work / "plain.npz"
    np.savez(files["plain"], x=np.zeros(3))
    _, arrays = rollouts
    files["nan_rewards"] = work / "nan_rewards.npz"
    r = arrays["rewards"].copy()
    r[3] = np.nan
    np.savez(files["nan_rewards"], contexts=arrays["contexts"], latents=arrays["latents"], rewards=r)
    files["no_latents"] = work / "no_latents.npz"
    np.savez(files["no_latents"], contexts=arrays["contexts"], rewards=arrays["rewards"])
    files["bad_cols"] = work / "bad_cols.npz"
    np.savez(files["bad_cols"], contexts=arrays["contexts"], latents=arrays["latents"][:, :1],
             rewards=arrays["rewards"])
    files["short"] = work / "short.npz"
    np.savez(files["short"], contexts=arrays["contexts"], latents=arrays["latents"],
             rewards=arrays["rewards"][:-2])
    return files


# (name, argv with placeholders, substrings of the message); {M} model, {D} demos, {R} rollouts, {O} output,
# {X:key} a bad file
ERROR_CASES = [
    ("missing model", ["condition", "{W}/absent.npz", "--context", "1"], ["no such file"]),
    ("missing model inspect", ["inspect", "{W}/absent.npz"], ["no such file"]),
    ("corrupt model", ["condition", "{X:corrupt}", "--context", "1"], ["truncated or corrupt"]),
    ("truncated model", ["inspect", "{X:truncated}"], ["truncated or corrupt"]),
    ("npz that is not a model", ["inspect", "{X:plain}"], ["not a drgmm model"]),
    ("demo set given as model", ["sample", "{D}", "--context", "1"], ["not a drgmm model"]),
    ("model given as demos", ["fit", "{M}", "-o", "{O}"], ["demo set", "contexts"]),
    ("corrupt demos", ["fit", "{X:corrupt}", "-o", "{O}"], ["truncated or corrupt"]),
    ("missing demos", ["fit", "{W}/absent.npz", "-o", "{O}"], ["no such file"]),
    ("wrong context length", ["condition", "{M}", "--context", "1,2"], ["context must have 1 values"]),
    ("wrong context length sample", ["sample", "{M}", "--context", "1,2,3"], ["context must have 1 values"]),
    ("nan context", ["condition", "{M}", "--context", "nan"], ["NaN"]),
    ("inf context", ["sample", "{M}", "--context", "inf"], ["infinite"]),
    ("non-numeric context", ["condition", "{M}", "--context", "abc"], ["not a comma-separated list"]),
    ("empty context", ["condition", "{M}", "--context", ","], ["empty"]),
    ("nan rewards", ["update", "{M}", "{X:nan_rewards}", "-o", "{O}"], ["rewards", "NaN"]),
    ("rollouts missing array", ["update", "{M}", "{X:no_latents}", "-o", "{O}"], ["missing", "latents"]),
    ("rollouts wrong latent columns", ["update", "{M}", "{X:bad_cols}", "-o", "{O}"], ["latents", "columns"]),
    ("rollouts disagree in length", ["update", "{M}", "{X:short}", "-o", "{O}"], ["disagree"]),
    ("corrupt rollouts", ["update", "{M}", "{X:corrupt}", "-o", "{O}"], ["truncated or corrupt"]),
    ("update credit without scope", ["update", "{M}", "{R}", "-o", "{O}", "--credit", "terms"],
     ["credit='terms' needs scope='conditional_mean'"]),
    ("update forgetting out of range", ["update", "{M}", "{R}", "-o", "{O}", "--forgetting", "1.5"],
     ["forgetting=1.5 is outside (0, 1]"]),
    ("update unknown reps", ["update", "{M}", "{R}", "-o", "{O}", "--reps", "local"], ["--reps", "invalid choice"]),
    ("n-components word", ["fit", "{D}", "-o", "{O}", "--n-components", "many"], ["--n-components"]),
    ("n-components zero", ["fit", "{D}", "-o", "{O}", "--n-components", "0"], ["n_components"]),
    ("n-components negative", ["fit", "{D}", "-o", "{O}", "--n-components", "-2"], ["n_components"]),
    ("n-components float", ["fit", "{D}", "-o", "{O}", "--n-components", "2.5"], ["--n-components"]),
    ("n-components too many", ["fit", "{D}", "-o", "{O}", "--n-components", "1000"], ["exceeds"]),
    ("rho above 1", ["fit", "{D}", "-o", "{O}", "--rho", "1.5"], ["--rho"]),
    ("rho zero", ["fit", "{D}", "-o", "{O}", "--rho", "0"], ["--rho"]),
    ("rho negative", ["fit", "{D}", "-o", "{O}", "--rho", "-0.5"], ["--rho"]),
    ("rho not a number", ["fit", "{D}", "-o", "{O}", "--rho", "high"], ["rho"]),
    ("unknown alignment", ["fit", "{D}", "-o", "{O}", "--align", "warp"], ["--align", "invalid choice"]),
    ("sample n zero", ["sample", "{M}", "--context", "1", "--n", "0"], ["--n"]),
    ("no command", [], ["error"]),
    ("unknown command", ["frobnicate"], ["invalid choice"]),
    ("missing required option", ["condition", "{M}"], ["--context"]),
]


def _expand(argv: list[str], subst: dict[str, str], bad_files: dict[str, Path]) -> list[str]:
    args = []
    for a in argv:
        if a.startswith("{X:"):
            a = str(bad_files[a[3:-1]])
        for k, v in subst.items():
            a = a.replace(k, v)
        args.append(a)
    return args


def _error_job(i: int, argv: list[str], work, model_file, demos_file, rollouts, bad_files) -> tuple[Path, list]:
    out = work / f"err_out_{i}.npz"
    subst = {"{M}": str(model_file), "{D}": str(demos_file), "{R}": str(rollouts[0]), "{O}": str(out),
             "{W}": str(work)}
    return out, _expand(argv, subst, bad_files)


@pytest.mark.parametrize("i,name,argv,needles", [(i, *c) for i, c in enumerate(ERROR_CASES)],
                         ids=[c[0] for c in ERROR_CASES])
def test_error_is_one_line_without_traceback(i, name, argv, needles, work, model_file, demos_file, rollouts,
                                             bad_files):
    before = model_file.read_bytes()
    out, args = _error_job(i, argv, work, model_file, demos_file, rollouts, bad_files)
    line = assert_one_line_error(run(*args), *needles)
    assert line.startswith("drgmm")
    assert not out.exists(), "a failed command must not write its output"
    assert model_file.read_bytes() == before, "a failing command changed the model file"


# ----------------------------------------------------------------------------------------------- parser
REPO = Path(__file__).resolve().parents[2]
DOCS = [REPO / "README.md", REPO / "ros2_ws" / "README.md", REPO / "docs" / "results.md"]


def documented_command_lines() -> list[tuple[str, str]]:
    """(file, line) of every ``drgmm ...`` command in the fenced code blocks of the docs, comments cut off."""
    out = []
    for doc in DOCS:
        fenced = False
        for raw in doc.read_text().splitlines():
            if raw.startswith("```"):
                fenced = not fenced
                continue
            line = raw.split("  #")[0].strip().removeprefix(".venv/bin/")
            words = line.split()
            if fenced and len(words) > 1 and words[0] == "drgmm" and not words[1].endswith(":"):
                out.append((doc.name, line))
    return out


def test_every_documented_command_line_is_accepted(capsys):
    """Each documented command exists with every option the docs name; lines without placeholders parse whole."""
    from drgmm_core.cli import protect_negative_numbers
    from drgmm_ros.cli import build_parser

    lines = documented_command_lines()
    assert any(line.startswith("drgmm demo") for _, line in lines) and len(lines) >= 12
    for doc, line in lines:
        words = line.split()[1:]
        path = words[:2] if words[0] in ("context", "bag") else words[:1]
        with pytest.raises(SystemExit) as exit_:
            build_parser().parse_args([*path, "--help"])
        usage = capsys.readouterr().out
        assert exit_.value.code == 0, (doc, line)
        for flag in re.findall(r"(?<![\w-])--[a-z][a-z-]*", line):
            assert flag in usage, f"{doc}: `{line}` names {flag}, which `drgmm {' '.join(path)}` does not have"
        if "[" not in line and "..." not in line:
            build_parser().parse_args(protect_negative_numbers(words, ("--context",)))


def test_negative_numbers_are_read_as_values():
    from drgmm_core.cli import build_parser as core_parser, protect_negative_numbers
    from drgmm_ros.cli import build_parser

    values = ["0.25", "-1.5", "-2e-3", "-1e-300", "-7", "-3.5E+2"]
    a = build_parser().parse_args(protect_negative_numbers(["context", "pub", *values, "--names", "a,b,c,d,e,f",
                                                            "--once"]))
    assert [float(v) for v in a.values] == [float(v) for v in values]  # exactly the same numbers
    assert a.once and a.names == "a,b,c,d,e,f"
    for ctx in ("-1,2e-3", "-2e-3", "-0.5,-0.25"):
        a = core_parser().parse_args(protect_negative_numbers(["condition", "m.npz", "--context", ctx], ("--context",)))
        assert a.context == ctx
    assert protect_negative_numbers(["-o", "-x", "--json"]) == ["-o", "-x", "--json"]  # not numbers: kept


def test_no_private_argparse_api():
    paths = [REPO / "drgmm_core" / "cli.py", *sorted((REPO / "drgmm_ros" / "cli").glob("*.py"))]
    assert REPO / "drgmm_ros" / "cli" / "bag.py" in paths  # the ROS tools' modules are read
    for path in paths:
        text = path.read_text()
        assert not re.search(r"argparse\._|\._actions\b|\._option_string_actions|\._get_", text), path


def test_cli_error_is_a_drgmm_error():
    from drgmm_core.errors import DrgmmError
    from drgmm_ros.cli import CliError, error_line

    assert issubclass(CliError, DrgmmError)
    assert error_line(CliError("no subscriber on /x within 1 s\nmore")) == "no subscriber on /x within 1 s"
    assert error_line(RuntimeError("rcl failed")) == "RuntimeError: rcl failed"
