"""`drgmm experiment NAME --out DIR --quick` end to end through the command line: files and fixed result keys; the
peg run with its DR study (`--study dr`, results.json key dr_study)."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from drgmm_core.experiments.datasets import default_letters_dir

KEYS = {
    "letters": {"n_demos", "n_latent", "n_components", "rmse"},
    "feeding": {"n_params", "n_latent", "n_components", "eval_scenes", "food_correct_rate", "plate_hit_rate",
                "mouth_hit_rate", "ik_success_rate", "out_of_range_no_action_rate"},
    "peg": {"n_trials", "n_updates", "n_samples", "n_latent", "n_components", "wall_seconds", "methods"},
}


def _run(name, out, *extra):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    return subprocess.run([sys.executable, "-m", "drgmm_core.cli", "experiment", name, "--out", str(out), "--quick",
                           *extra], capture_output=True, text=True, env=env, timeout=600)


@pytest.mark.parametrize("name", [pytest.param("letters", marks=pytest.mark.skipif(
    not (default_letters_dir() / "A.mat").exists(), reason="../shared/data/2Dletters is absent")), "feeding", "peg"])
def test_experiment_command_writes_results_summary_and_figures(name, tmp_path):
    p = _run(name, tmp_path, *(("--study", "dr") if name == "peg" else ()))
    assert p.returncode == 0, p.stderr[-2000:]
    res = json.loads((tmp_path / "results.json").read_text())
    assert KEYS[name] <= set(res), KEYS[name] - set(res)
    assert (tmp_path / "summary.md").read_text().startswith("#")
    assert len(list(tmp_path.glob("*.png"))) >= (3 if name == "letters" else 1 if name == "feeding" else 2)
    if name == "letters":
        assert res["n_components"] == 12 and len(res["rmse"]) == 12 and max(res["rmse"]) < 0.1
    if name == "peg":
        assert set(res["methods"]) == {"rwr_gmm_dr", "rwr_dr", "rwr_gmm", "creps_cma", "rwr_gmm_dr_pc"}
        for m in res["methods"].values():
            assert {"final_mean", "final_ci", "updates_to_90", "curve", "starved_components"} <= set(m)
            assert len(m["curve"]) == res["n_updates"] + 1
        st = res["dr_study"]
        assert [lv["nominal"] for lv in st["levels"]] == [None, 0.1]  # the quick levels
        assert st["levels"][1]["measured"] > st["levels"][0]["measured"]
        for lv in st["levels"]:
            assert set(lv["arms"]) == {"rwr_gmm_dr", "rwr_gmm_dr_mf4", "rwr_gmm"}
            for arm in lv["arms"].values():
                assert {"initial", "final", "updates_to_90", "mean_over_updates"} <= set(arm)
        assert (tmp_path / "fig_dr_study.png").stat().st_size > 1000
        assert "When does DR learn faster" in (tmp_path / "summary.md").read_text()


def test_unknown_experiment_is_one_line_error(tmp_path):
    p = _run("nonsense", tmp_path)
    assert p.returncode != 0 and len(p.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("args", [("feeding", "--study", "dr"), ("peg", "--study", "speed")])
def test_a_study_other_than_peg_dr_is_one_line_error(tmp_path, args):
    p = _run(args[0], tmp_path, *args[1:])
    assert p.returncode == 2 and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert "study" in p.stderr and not (tmp_path / "results.json").exists()
