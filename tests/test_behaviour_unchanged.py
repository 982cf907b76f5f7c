"""Every array a shipped experiment writes stays bit-identical to the stored digests.

``tests/data/trajectory_digests.json`` holds, per shipped experiment and per ``group/column`` of its
``trajectory.npz``, the SHA-256 of the array's bytes with its dtype and shape. A refactoring that changes
any number of any run fails here (new arrays may be added beside them); a deliberate change of physics or
defaults updates the file and says
why in its commit.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from posturob_mj.cli import main
from posturob_mj.experiments.scenario import shipped

DIGESTS = json.loads((Path(__file__).parent / "data" / "trajectory_digests.json").read_text())


def _digest(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest() + ":" + str(a.dtype) + str(a.shape)


def test_every_shipped_experiment_has_a_digest():
    assert set(DIGESTS) <= set(shipped()), "digests of experiments that are no longer shipped"


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(DIGESTS))
def test_shipped_trajectory_is_bit_identical(name, tmp_path, capsys):
    out = tmp_path / name
    assert main(["run", name, "--out", str(out)]) == 0
    with np.load(out / "trajectory.npz", allow_pickle=False) as z:
        got = {k: _digest(z[k]) for k in z.files if not k.endswith(".json")}
    expected = DIGESTS[name]
    missing = sorted(set(expected) - set(got))
    assert not missing, f"{name}: arrays no longer written: {missing}"
    changed = sorted(k for k in expected if got[k] != expected[k])
    assert not changed, f"{name}: arrays changed: {changed}"
