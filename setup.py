"""Packaging for pbdpomdp: learning haptic search policies from demonstrations in belief space."""
import re
from pathlib import Path

from setuptools import find_packages, setup

VERSION = re.search(r'__version__ = "([^"]+)"', Path("pbdpomdp/__init__.py").read_text()).group(1)

ROBOT = ["dm_control==1.0.52", "mujoco==4.0.1"]
BENCH = ["stonesoup>=1.4"]
TEST = ["pytest>=8", "hypothesis>=6.100", "pytest-xdist>=3.5"]

setup(
    name="pbdpomdp",
    version=VERSION,
    description="RL-PbD-POMDP: haptic search policies learned from demonstrations in belief space",
    long_description=Path("README.md").read_text(encoding="utf-8"),
    long_description_content_type="text/markdown",
    packages=find_packages(include=["pbdpomdp", "pbdpomdp.*"]),
    package_data={"pbdpomdp": ["envs/kuka/assets/*.xml"]},
    python_requires=">=3.11,<3.14",
    install_requires=[
        "numpy>=1.26",
        "scipy>=1.11",
        "numba>=0.59",
        "filterpy>=1.4.5",
        "scikit-learn>=1.4",
        "rosbags>=0.11,<0.12",
        # the environments' dm_env API (TimeStep, specs); also installed by dm-control
        "dm-env>=1.6",
        # plots of studies and benchmarks (figures are PNG files, docs/architecture.md, house rule 9)
        "matplotlib>=3.8",
        # parallel rollouts locally (joblib) and on a cluster (dask.distributed)
        "joblib>=1.3",
        "dask[distributed]>=2024.1",
        # progress bars in the CLI only
        "tqdm>=4.66",
    ],
    extras_require={
        "robot": ROBOT,
        "bench": BENCH,
        "test": TEST + ROBOT + BENCH,
    },
    entry_points={"console_scripts": ["pbdpomdp=pbdpomdp.cli:main"]},
)
