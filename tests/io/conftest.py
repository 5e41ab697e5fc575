"""Fixtures of the io tests: small synthetic demonstrations (see :mod:`tests.io.synthetic`)."""
from __future__ import annotations

import pytest

from pbdpomdp.io.dataset import DemoSet, Demonstration

from .synthetic import make_demo


@pytest.fixture(scope="session")
def demo() -> Demonstration:
    return make_demo(0)


@pytest.fixture(scope="session")
def demoset() -> DemoSet:
    demos = [
        make_demo(1, meta={"teacher": 1, "group": "A", "socket": "A"}),
        make_demo(2, start_y=0.2, meta={"teacher": 2, "group": "B", "socket": "B", "success": False}),
        make_demo(3, start_z=0.15, spin=True, meta={"teacher": 3, "group": "A", "socket": "A"}),
    ]
    return DemoSet(demos, {"seed": 7, "source": "tests/io"})

