"""Write the names an install on ROS 2 Jazzy / Ubuntu noble may use, from a snapshot of ros/rosdistro.

    python tools/rosdistro_names.py ROSDISTRO_DIR [-o tools/jazzy_names.json] [--commit REV]

``ROSDISTRO_DIR`` is a clone of https://github.com/ros/rosdistro (a checkout, or a bare git directory: the files
are then read from its ``HEAD`` with ``git show``; ``--commit`` reads them at that commit instead). The output (JSON, sorted, one name per line, so that a new
snapshot shows as a small diff) holds facts only:

* ``rosdistro_commit``: the commit the names were read from;
* ``jazzy_packages``: the package names released in ``jazzy/distribution.yaml`` (a repository with a release
  version; its ``packages`` list, or the repository's own name). Each is a rosdep key and the apt package
  ``ros-jazzy-<name with _ as ->``;
* ``noble_rosdep``: every rosdep key of the default sources (``rosdep/base.yaml``, ``python.yaml``, ``ruby.yaml``)
  that resolves on Ubuntu noble, with its installer and the packages it installs there
  (``"python3-numpy": ["apt", "python3-numpy"]``). The resolution follows REP 111: an installer key first, else
  the codename (``noble``) or the wildcard ``*``; a ``null`` rule is "not available".

tests/install/test_install_names.py checks the Dockerfile, ros2_ws/README.md and every package.xml against the file.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

DISTRO = "jazzy"
OS_NAME, OS_VERSION = "ubuntu", "noble"
#: the installers rosdep knows on Ubuntu, the default (apt) first
INSTALLERS = ("apt", "pip", "gem", "source", "npm")
#: the generic rule files of rosdep's default sources list, in its order (the first definition of a key wins)
RULE_FILES = ("rosdep/base.yaml", "rosdep/python.yaml", "rosdep/ruby.yaml")


class Snapshot:
    """Files of a rosdistro clone: a checkout (read from disk) or a bare git directory (read from ``HEAD``)."""

    def __init__(self, path: str | os.PathLike, commit: str | None = None) -> None:
        self.path = Path(path)
        if not self.path.is_dir():
            raise SystemExit(f"rosdistro_names: error: {self.path} is not a directory")
        self.commit = self._git("rev-parse", "--verify", f"{commit or 'HEAD'}^{{commit}}").strip()
        # a checkout at HEAD is read from disk; a bare directory, or another commit, with git show
        self.from_git = commit is not None or not (self.path / "jazzy" / "distribution.yaml").is_file()

    def _git(self, *args: str) -> str:
        p = subprocess.run(["git", "-C", str(self.path), *args], capture_output=True, text=True)
        if p.returncode != 0:
            why = p.stderr.strip().splitlines()[-1] if p.stderr.strip() else f"exit status {p.returncode}"
            raise SystemExit(f"rosdistro_names: error: {self.path}: git {' '.join(args)}: {why} (a clone of "
                             "ros/rosdistro is needed)")
        return p.stdout

    def load(self, rel: str) -> object:
        text = self._git("show", f"{self.commit}:{rel}") if self.from_git else (self.path / rel).read_text()
        return yaml.load(text, Loader=getattr(yaml, "CSafeLoader", yaml.SafeLoader))


def released_packages(distribution: dict) -> list[str]:
    """Package names with a release in a ``distribution.yaml`` (REP 143)."""
    names: set[str] = set()
    for repo, entry in (distribution.get("repositories") or {}).items():
        release = (entry or {}).get("release") or {}
        if release.get("version"):
            names.update(release.get("packages") or [repo])
    return sorted(names)


def _installer_rule(rule: dict) -> tuple[str, object] | None:
    for inst in INSTALLERS:
        if inst in rule:
            return inst, rule[inst]
    return None


def resolve(definition: object, os_name: str = OS_NAME, os_version: str = OS_VERSION) -> tuple[str, list[str]] | None:
    """(installer, packages) of one rosdep definition on ``os_name:os_version``; None where it does not resolve."""
    if not isinstance(definition, dict) or os_name not in definition:
        return None
    rule = definition[os_name]
    installer = INSTALLERS[0]
    if isinstance(rule, dict):
        found = _installer_rule(rule)
        if found is not None:
            installer, rule = found
        else:
            if os_version in rule:
                rule = rule[os_version]
            elif "*" in rule:
                rule = rule["*"]
            else:
                return None
            if isinstance(rule, dict):
                found = _installer_rule(rule)
                if found is None:
                    return None
                installer, rule = found
    if rule is None:
        return None
    if isinstance(rule, dict):  # {packages: [...], depends: [...], ...}
        rule = rule.get("packages", [])
    if isinstance(rule, str):
        rule = rule.split()
    if not isinstance(rule, list):
        return None
    return installer, sorted(str(p) for p in rule)


def noble_rosdep(rule_files: list[dict]) -> dict[str, list[str]]:
    """Every key of the rule files that resolves on noble -> [installer, package, ...] (first definition wins)."""
    seen: dict[str, object] = {}
    for rules in rule_files:
        for key, definition in (rules or {}).items():
            seen.setdefault(str(key), definition)
    out = {}
    for key, definition in seen.items():
        r = resolve(definition)
        if r is not None:
            out[key] = [r[0], *r[1]]
    return dict(sorted(out.items()))


def names(snapshot: Snapshot) -> dict:
    """The facts written to the output file."""
    return {"rosdistro_commit": snapshot.commit, "distribution": DISTRO, "platform": f"{OS_NAME}:{OS_VERSION}",
            "jazzy_packages": released_packages(snapshot.load(f"{DISTRO}/distribution.yaml")),
            "noble_rosdep": noble_rosdep([snapshot.load(f) for f in RULE_FILES])}


def dumps(facts: dict) -> str:
    """JSON with one list item or one rosdep key per line (diff-friendly), keys sorted."""
    lines = ["{"]
    items = sorted(facts.items())
    for i, (k, v) in enumerate(items):
        comma = "," if i < len(items) - 1 else ""
        if isinstance(v, list):
            body = ",\n".join(f"  {json.dumps(x)}" for x in v)
            lines.append(f"{json.dumps(k)}: [\n{body}\n]{comma}")
        elif isinstance(v, dict):
            body = ",\n".join(f"  {json.dumps(a)}: {json.dumps(b)}" for a, b in sorted(v.items()))
            lines.append(f"{json.dumps(k)}: {{\n{body}\n}}{comma}")
        else:
            lines.append(f"{json.dumps(k)}: {json.dumps(v)}{comma}")
    return "\n".join(lines) + "\n}\n"


def write_atomically(path: Path, text: str) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rosdistro", help="a clone of github.com/ros/rosdistro (checkout or bare git directory)")
    ap.add_argument("-o", "--output", default=str(Path(__file__).with_name("jazzy_names.json")),
                    help="the file to write (default tools/jazzy_names.json)")
    ap.add_argument("--commit", help="read the files at this commit of the clone (default: HEAD)")
    a = ap.parse_args(argv)
    try:
        facts = names(Snapshot(a.rosdistro, a.commit))
    except (yaml.YAMLError, OSError) as exc:
        print(f"rosdistro_names: error: {a.rosdistro}: {exc}", file=sys.stderr)
        return 2
    write_atomically(Path(a.output), dumps(facts))
    print(f"{a.output}: {len(facts['jazzy_packages'])} Jazzy packages, {len(facts['noble_rosdep'])} rosdep keys "
          f"on noble, rosdistro {facts['rosdistro_commit']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
