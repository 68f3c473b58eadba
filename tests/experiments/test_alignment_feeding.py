"""``drgmm fit``'s default time alignment on the feeding demonstrations (issue 20 item 8; docs/derivations.md
section 9): the scene's six coordinates are places, the food (two values) is a label, and a label of two values
enters the references' regression as an affine copy of itself, so the feeding sets align exactly as with the
design that took every entry as a number, the one the taught feeding gains were measured with."""

from __future__ import annotations

import numpy as np
import pytest

from drgmm_core import cli
from drgmm_core.experiments.feeding import make_feeding_demos
from drgmm_core.model import DrGmmModel
from drgmm_core.model.alignment import TimeAlignment, align_demos
from drgmm_core.model.promp import phase


@pytest.fixture(scope="module", params=[0, 1])
def demos(request):
    return make_feeding_demos(20, seed=request.param)


def test_the_food_is_the_label_and_the_set_aligns_as_with_the_linear_design(demos):
    default = TimeAlignment().fit(demos.trajectories, demos.contexts)
    linear = TimeAlignment(labels=()).fit(demos.trajectories, demos.contexts)
    assert demos.context_names[6] == "choice"
    assert default.label_columns_.tolist() == [False] * 6 + [True]
    assert default.summary()["label_entries"] == [6] and linear.summary()["label_entries"] == []
    np.testing.assert_array_equal(default.time_maps_, linear.time_maps_)
    np.testing.assert_array_equal(default.aligned_, linear.aligned_)
    assert np.abs(default.time_maps_ - phase(default.n_steps_)).max() > 0.01  # it did warp the demonstrations


def test_the_cli_default_fits_the_demonstrations_so_aligned(demos, tmp_path, capsys):
    """``drgmm fit`` with its defaults (the robot's options of the feeding model) fits the linear design's aligned
    demonstrations and records the food as the label entry."""
    demos.save(tmp_path / "feeding.npz")
    assert cli.main(["fit", str(tmp_path / "feeding.npz"), "-o", str(tmp_path / "model.npz"), "--n-basis", "15",
                     "--rho", "0.998", "--json"]) == 0
    capsys.readouterr()
    model = DrGmmModel.load(tmp_path / "model.npz")
    assert model.provenance_["time_alignment"]["label_entries"] == [6]
    linear, _ = align_demos(demos, TimeAlignment(labels=()))
    np.testing.assert_allclose(model.training_x_, DrGmmModel(n_basis=15, rho=0.998).fit(linear).training_x_,
                               rtol=0, atol=1e-12)
