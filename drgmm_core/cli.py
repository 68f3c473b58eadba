"""The ``drgmm`` command line (the model commands). Every error exits non-zero with one line on stderr.

Entry point: :func:`main` (``python -m drgmm_core.cli``; the installed ``drgmm`` script is :func:`drgmm_ros.cli.main`,
which hands these commands to it). It runs the commands with one BLAS thread
(:func:`drgmm_core.threads.configure_blas`), which it sets for the whole process.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from decimal import Decimal
from pathlib import Path
from typing import Any, Collection, Sequence

import numpy as np

from .errors import DrgmmError, DrgmmInputError, ModelFormatError, error_line

#: the model commands (what :func:`add_commands` adds)
COMMANDS = ("fit", "condition", "sample", "update", "inspect", "experiment")
EXPERIMENTS = ("letters", "feeding", "peg")
# what argparse's documentation calls "looks like a negative number": such a token is a value, never an option
_NEGATIVE_NUMBER = re.compile(r"^-\d+$|^-\d*\.\d+$")


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose usage errors are one line on stderr and exit status 2 (it overrides the
    documented :meth:`argparse.ArgumentParser.error`)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        """Exit 2 with the usage error on one line.

        Parameters
        ----------
        message : str
            The error.
        """
        self.exit(2, f"{self.prog}: error: {message}\n")


def protect_negative_numbers(argv: Sequence[str], value_options: Collection[str] = ()) -> list[str]:
    """Rewrite the negative numbers argparse would read as options, with argparse's documented rules only.

    ``--context -1,2`` (an option of ``value_options`` followed by a value that starts with ``-``) becomes
    ``--context=-1,2``; a lone number such as ``-2e-3`` becomes the plain decimal ``-0.002``, which argparse takes
    as a value (the parsers have no option that looks like a negative number). Other tokens are kept.

    Parameters
    ----------
    argv : sequence of str
        The command line without the program name.
    value_options : collection of str
        Options whose value may start with ``-``.

    Returns
    -------
    list of str
        The command line to give to ``parse_args``.
    """
    out: list[str] = []
    i = 0
    while i < len(argv):
        tok = argv[i]
        if tok in value_options and i + 1 < len(argv) and argv[i + 1].startswith("-"):
            out.append(f"{tok}={argv[i + 1]}")
            i += 2
            continue
        out.append(_plain_negative(tok))
        i += 1
    return out


def _plain_negative(tok: str) -> str:
    if not tok.startswith("-") or _NEGATIVE_NUMBER.match(tok):
        return tok
    try:
        v = float(tok)
    except ValueError:
        return tok
    if not np.isfinite(v):
        return tok
    text = repr(v)
    return text if _NEGATIVE_NUMBER.match(text) else format(Decimal(v), "f")  # exact: float(text) == v


def _floats(text: str) -> np.ndarray:
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise DrgmmInputError(f"context {text!r} is not a comma-separated list of numbers") from None
    if not vals:
        raise DrgmmInputError("context is empty")
    return np.array(vals)


def _emit(obj: dict[str, Any], as_json: bool, text: str) -> None:
    if as_json:
        print(json.dumps(obj, allow_nan=False))
    else:
        print(text)


def _load_model(path: str):
    from .model.drgmm import DrGmmModel

    return DrGmmModel.load(path)


# ----------------------------------------------------------------- commands
def cmd_fit(a: argparse.Namespace) -> None:
    """``drgmm fit``: fit a model to a demonstration set and write it.

    Parameters
    ----------
    a : Namespace
        The parsed arguments.
    """
    from .model.demos import DemoSet
    from .model.drgmm import DrGmmModel

    demos = DemoSet.load(a.demos)
    if demos.n_demos < 2:  # the mixture over [s; nu] needs a spread of demonstrations
        raise DrgmmInputError(f"{a.demos} holds {demos.n_demos} demonstration; a fit needs at least 2")
    if a.n_components == "auto":
        k: int | str = "auto"
    else:
        try:
            k = int(a.n_components)
        except ValueError:
            raise DrgmmInputError(f"--n-components must be 'auto' or an integer, got {a.n_components!r}") from None
    if a.rho is not None and not 0 < a.rho <= 1:
        raise DrgmmInputError(f"--rho must be in (0, 1], got {a.rho}")
    alignment = {"method": "none"}
    if a.align == "dtw":  # DTW time alignment of the demonstrations (drgmm_core.model.alignment)
        from .model.alignment import align_demos

        demos, fitted = align_demos(demos)
        alignment = fitted.summary()
    try:
        model = DrGmmModel(n_basis=a.n_basis, rho=a.rho if a.rho is not None else 0.98, n_latent=a.n_latent,
                           n_components=k, seed=a.seed).fit(demos)
    except np.linalg.LinAlgError as exc:  # a set degenerate beyond the fit's covariance floors
        raise DrgmmInputError(f"the fit of {a.demos} is numerically singular ({exc}); the demonstrations are "
                              "too alike or too few for --n-latent/--n-components: record more varied ones "
                              "or lower them") from None
    model.provenance_ = dict(model.provenance_, time_alignment=alignment)
    model.save(a.output)
    h = model.homology_
    out = {
        "n_demos": demos.n_demos, "n_dofs": demos.n_dofs, "n_basis": model.n_basis,
        "n_params": demos.n_dofs * model.n_basis, "n_latent": model.n_latent_,
        "explained_variance": model.dr_.explained_variance_, "n_components": model.gmm_.n_components,
        "component_rule": model.component_rule_,
        "barcode": [[float(b), float(d) if np.isfinite(d) else None] for b, d in h.barcode] if h else None,
        "log_likelihood": model.gmm_.log_likelihood_[-1], "model": str(a.output),
    }
    _emit(out, a.json, f"fitted {demos.n_demos} demos: M_f={model.n_latent_} (of {out['n_params']}), "
                       f"K={out['n_components']} ({model.component_rule_}) -> {a.output}")


def cmd_condition(a: argparse.Namespace) -> None:
    """``drgmm condition``: the responsibilities and the mean trajectory of a context.

    Parameters
    ----------
    a : Namespace
        The parsed arguments.
    """
    model = _load_model(a.model)
    r = model.condition(_floats(a.context))
    traj = model.trajectory(r.latent_mean, a.n_steps).tolist() if r.in_support else None
    h = r.responsibilities  # h_k(s); the output keeps its documented key "weights"
    out = {"weights": h.tolist(), "in_support": bool(r.in_support), "component": r.component,
           "mean_trajectory": traj}
    text = (f"component {r.component} (weight {h[r.component]:.3f})" if r.in_support
            else "no action: no component supports this context") + "\nweights: " + " ".join(f"{w:.3g}" for w in h)
    _emit(out, a.json, text)


def cmd_sample(a: argparse.Namespace) -> None:
    """``drgmm sample``: trajectories drawn from p(nu | s).

    Parameters
    ----------
    a : Namespace
        The parsed arguments.
    """
    model = _load_model(a.model)
    if a.n < 1:
        raise DrgmmInputError("--n must be >= 1")
    samples = model.sample(_floats(a.context), a.n, a.seed, a.n_steps)
    out = {"samples": [{"component": s.component, "latent": s.latent.tolist(),
                        "trajectory": s.trajectory.tolist()} for s in samples]}
    _emit(out, a.json, f"{len(samples)} samples" + ("" if samples else " (no action for this context)"))


def cmd_update(a: argparse.Namespace) -> None:
    """``drgmm update``: one policy update (Algorithm 1) from a rollouts file; the new version is written to ``--output``.

    Parameters
    ----------
    a : Namespace
        The parsed arguments.
    """
    from .model.fileio import read_npz

    model = _load_model(a.model)
    arrays, _ = read_npz(a.rollouts, "rollouts")
    missing = [k for k in ("contexts", "latents", "rewards") if k not in arrays]
    if missing:
        raise ModelFormatError(f"rollouts {a.rollouts}: missing arrays {', '.join(missing)}")
    from .model.drgmm import UpdateSettings

    opts = {name: getattr(a, name) for name in UpdateSettings.TABLE.names}
    new = model.update(arrays["contexts"], arrays["latents"], arrays["rewards"],
                       components=arrays.get("components"), **opts)
    new.save(a.output)
    out = {"version": new.version_, "n_rollouts": int(len(arrays["rewards"])),
           "weights": new.gmm_.weights.tolist(), "counts": new.counts_.tolist(), **new.last_update_,
           "model": str(a.output)}
    _emit(out, a.json, f"updated with {out['n_rollouts']} rollouts -> version {new.version_} at {a.output}")


def cmd_inspect(a: argparse.Namespace) -> None:
    """``drgmm inspect``: a model's summary.

    Parameters
    ----------
    a : Namespace
        The parsed arguments.
    """
    model = _load_model(a.model)
    s = model.summary()
    _emit(s, a.json, "\n".join(f"{k}: {v}" for k, v in s.items()))


def cmd_experiment(a: argparse.Namespace) -> None:
    """``drgmm experiment``: run one of the paper's experiments.

    Parameters
    ----------
    a : Namespace
        The parsed arguments.
    """
    out = Path(a.out)
    if a.study is not None and a.name != "peg":
        raise DrgmmInputError(f"--study is a peg option (experiment {a.name} has no study)")
    if a.name == "letters":
        from .experiments.letters import run_letters

        res = run_letters(out_dir=out, data_dir=a.data, quick=a.quick, seed=a.seed)
        text = res["text"]
    elif a.name == "feeding":
        from .experiments.feeding import run

        res = run(out, quick=a.quick, seed=a.seed)
        text = (out / "summary.md").read_text() if (out / "summary.md").exists() else json.dumps(res)
    else:
        from .experiments.peg.runner import run

        res = run(out, quick=a.quick, seed=a.seed, study=a.study)
        text = (out / "summary.md").read_text() if (out / "summary.md").exists() else json.dumps(res)
    _emit({k: v for k, v in res.items() if k != "text"}, a.json, text + f"\nresults: {out / 'results.json'}")


# ----------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    """The parser of the model commands.

    Returns
    -------
    argparse.ArgumentParser
        ``drgmm`` with the subcommands :data:`COMMANDS`.
    """
    p = OneLineParser(prog="drgmm", description="DR-GMM of ProMPs: fit, condition, sample, update, inspect, "
                                                "experiment.")
    add_commands(p.add_subparsers(dest="command", required=True, parser_class=OneLineParser))
    return p


def add_commands(sub: Any) -> None:
    """Add the model commands (:data:`COMMANDS`) to ``sub``, the object ``ArgumentParser.add_subparsers``
    returned; ``drgmm_ros.cli`` adds them to its parser with the ROS tools.

    Parameters
    ----------
    sub : Any
        The subparsers action.
    """
    _add_fit(sub)
    _add_condition_and_sample(sub)
    _add_update_and_inspect(sub)
    _add_experiment(sub)


def _add_fit(sub: Any) -> None:
    f = sub.add_parser("fit", help="Algorithm 2: build a model from a demo set (.npz)")
    f.add_argument("demos")
    f.add_argument("-o", "--output", required=True)
    f.add_argument("--n-basis", type=int, default=10)
    g = f.add_mutually_exclusive_group()
    g.add_argument("--rho", type=float, default=None)
    g.add_argument("--n-latent", type=int, default=None)
    f.add_argument("--n-components", default="auto")
    f.add_argument("--seed", type=int, default=0)
    f.add_argument("--align", choices=("dtw", "none"), default="dtw",
                   help="time alignment of the demonstrations before the fit (default dtw: each one warped to "
                        "the others of its kind of scene, those of its label or the prediction of its continuous "
                        "context; none: each demo's phase linear in its samples)")
    f.add_argument("--json", action="store_true")
    f.set_defaults(func=cmd_fit)


def _add_condition_and_sample(sub: Any) -> None:
    c = sub.add_parser("condition", help="GMR: mixing weights and mean trajectory for a context")
    c.add_argument("model")
    c.add_argument("--context", required=True)
    c.add_argument("--n-steps", type=int, default=100)
    c.add_argument("--json", action="store_true")
    c.set_defaults(func=cmd_condition)

    s = sub.add_parser("sample", help="sample latent weights and trajectories for a context")
    s.add_argument("model")
    s.add_argument("--context", required=True)
    s.add_argument("--n", type=int, default=1)
    s.add_argument("--seed", type=int, default=None)
    s.add_argument("--n-steps", type=int, default=100)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_sample)


def _add_update_and_inspect(sub: Any) -> None:
    from .model.drgmm import UpdateSettings
    from .settings import add_arguments

    u = sub.add_parser("update", help="Algorithm 1 step: REPS + iterative RWR-GMM from rollouts (.npz)")
    u.add_argument("model")
    u.add_argument("rollouts")
    u.add_argument("-o", "--output", required=True)
    add_arguments(u, UpdateSettings.TABLE)
    u.add_argument("--json", action="store_true")
    u.set_defaults(func=cmd_update)

    i = sub.add_parser("inspect", help="print a model's dimensions, names and training ranges")
    i.add_argument("model")
    i.add_argument("--json", action="store_true")
    i.set_defaults(func=cmd_inspect)


def _add_experiment(sub: Any) -> None:
    e = sub.add_parser("experiment", help="reproduce one of the paper's experiments (figures, results.json)")
    e.add_argument("name", choices=EXPERIMENTS)
    e.add_argument("--out", required=True)
    e.add_argument("--quick", action="store_true", help="a reduced run (what the tests exercise)")
    e.add_argument("--seed", type=int, default=0)
    e.add_argument("--data", default=None, help="letters only: the 2Dletters folder")
    e.add_argument("--study", choices=("dr",), default=None,
                   help="peg only: also run the study 'dr' (when does DR learn faster; results.json key dr_study)")
    e.add_argument("--json", action="store_true")
    e.set_defaults(func=cmd_experiment)


def main(argv: Sequence[str] | None = None) -> int:
    """Run one model command; sets one BLAS thread for the process (:func:`drgmm_core.threads.configure_blas`).

    Parameters
    ----------
    argv : sequence of str, optional
        The command line without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        The exit status: 0, 2 for every error (one line on stderr), 130 on Ctrl-C.
    """
    argv = protect_negative_numbers(list(sys.argv[1:] if argv is None else argv), ("--context",))
    args = build_parser().parse_args(argv)
    from .threads import configure_blas

    try:
        configure_blas(1)
        args.func(args)
    except BrokenPipeError:  # output piped into a closed reader (e.g. `| head`): not an error of ours
        sys.stderr.close()
        return 0
    except (DrgmmError, OSError) as exc:
        print(f"drgmm: error: {error_line(exc)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
