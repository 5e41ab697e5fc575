"""The layering of the package: the environments (pbdpomdp.envs) do not depend on the data format
(pbdpomdp.io); the protocol that records the teachers' trials (pbdpomdp.protocol) sits above both."""
import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path


ROOT = Path(__file__).resolve().parents[1]


def test_no_module_under_envs_imports_io():
    # A fresh interpreter (in this one other tests may have imported pbdpomdp.io already), on this
    # checkout's pbdpomdp.
    script = textwrap.dedent("""
        import json, pkgutil, sys
        import pbdpomdp.envs
        names = [info.name for info in pkgutil.walk_packages(pbdpomdp.envs.__path__, "pbdpomdp.envs.",
                                                             onerror=lambda name: sys.exit(f"cannot import {name}"))]
        for name in names:
            __import__(name)
        io = sorted(m for m in sys.modules if m == "pbdpomdp.io" or m.startswith("pbdpomdp.io."))
        print(json.dumps({"file": pbdpomdp.__file__, "names": names, "io": io}))
    """)
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    result = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=300, cwd=ROOT,
                            env=env)
    assert result.returncode == 0, result.stderr
    found = json.loads(result.stdout.splitlines()[-1])
    assert Path(found["file"]).resolve().is_relative_to(ROOT)
    expected = {"pbdpomdp.envs.search", "pbdpomdp.envs.teachers.strategies", "pbdpomdp.envs.kuka.env"}
    assert expected <= set(found["names"])
    assert found["io"] == [], f"importing pbdpomdp.envs's modules imported {found['io']} (see python -X importtime)"


def test_the_protocol_is_above_envs_and_io():
    import pbdpomdp.protocol as protocol

    assert protocol.DemoSet.__module__ == "pbdpomdp.io.dataset"
    assert protocol.make_teacher.__module__ == "pbdpomdp.envs.teachers.strategies"
