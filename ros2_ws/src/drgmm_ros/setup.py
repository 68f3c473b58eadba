"""ament_python package drgmm_ros: the repository's drgmm_ros and drgmm_core packages (relative symlinks in this
directory), the node executables in lib/drgmm_ros, the Fast DDS profile and the shipped models in
share/drgmm_ros.

The package data are those of the repository's pyproject.toml (tests/install/test_dockerfile.py keeps them equal): the Fast
DDS profile and the params files in drgmm_ros/config, the shipped models in drgmm_core/experiments/models (what
drgmm_core finds with importlib.resources); share/drgmm_ros/models holds the models again for the launch file.
"""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "drgmm_ros"
# the plain entry points, which take the user's ROS environment as it is (the venv's console scripts of
# pyproject.toml wrap the same functions with the loopback default: drgmm_ros.venv_entry.ENTRY_POINTS, which
# tests/install/test_dockerfile.py keeps equal to this list)
NODES = ("perception_node", "context_node", "policy_node", "learner_node", "camera_sim_node", "executor_sim_node",
         "teach_node")
SCRIPTS = [f"{name} = drgmm_ros.{name}:main" for name in NODES] + ["drgmm = drgmm_ros.cli:main"]
# [tool.setuptools.package-data] of pyproject.toml
PACKAGE_DATA = {"drgmm_ros": ["config/*.xml", "config/*.yaml"], "drgmm_core.experiments": ["models/*.npz"],
                "drgmm_core.tasks": ["*.task.yaml", "*/*.task.yaml"]}

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["drgmm_ros", "drgmm_ros.*", "drgmm_core", "drgmm_core.*"]),
    package_data=PACKAGE_DATA,
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", sorted(glob("drgmm_ros/config/*.xml"))),
        (f"share/{PACKAGE}/models", sorted(glob("models/*.npz"))),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="drgmm",
    maintainer_email="drgmm@example.com",
    description="DR-GMM node suite (perception, policy, learner, simulators) and the drgmm command line",
    license="MIT",
    entry_points={"console_scripts": SCRIPTS},
)
