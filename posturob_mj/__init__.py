"""posturob-mj: simulation environment for the PostuRob II postural robot.

Sub-packages, in the order data flows (each imports only from those before it; ``README.md``'s map and
``tests/test_architecture.py`` give the imports):

0. :mod:`~posturob_mj.io` -- the one atomic file writer;
1. :mod:`~posturob_mj.physics` -- parameters, the Lagrangian model, the document's S-function,
   linearization, the MJCF model;
2. :mod:`~posturob_mj.stimuli` -- platform tilt and translation, pushes, what a stimulus is;
3. :mod:`~posturob_mj.control` -- controllers, their sampled loop and linear forms, stability;
4. :mod:`~posturob_mj.simulation` -- the two engines, the trajectory record, the cross-check;
5. :mod:`~posturob_mj.analysis` -- FRFs, COMTEST's indicators, the linear prediction;
6. :mod:`~posturob_mj.experiments` -- experiment files, events, result folders written and read, sweeps;
7. :mod:`~posturob_mj.replay` -- rerun recordings; :mod:`~posturob_mj.twin` -- the twin in the loop;
8. :mod:`~posturob_mj.cli` -- the ``posturob-mj`` command line.
"""

__version__ = "0.1.0"

from posturob_mj.physics.parameters import Parameters  # noqa: E402

__all__ = ["Parameters", "__version__"]
