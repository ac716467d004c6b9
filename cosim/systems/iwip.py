"""The IWIP closed loop: IWIPPlant and AdaptiveIDAPBC, defined once (a :class:`ClosedLoop`).

Both FMUs run the code generated from the IWIP's system description
(``cosim/systems/iwip.toml``), committed in ``fmu_src/generated/iwip/`` and refreshed with
``idapbc generate iwip --out fmu_src/generated`` (a test checks that the committed files are what the
generator writes). The plant's state outputs feed the controller, whose direct-feedthrough
``u`` feeds the plant (Gauss-Seidel order: an exact zero-order-hold controller). Scenarios
run it twice, with the standard law (``adaptive = false``) and with the adaptive law.
``[uncertainty] D11`` is the structured inverse-inertia perturbation of thesis 4.5,
``dM = D11 v v^T`` with the controller's design. The estimated parameter follows the
controller's regressor ``phi``: A (1), r2 (2) or D11 (3). A run stops when the pendulum
has fallen.
"""
import math
from pathlib import Path

import fmu_src
from cosim.core.metrics import FALLEN_ANGLE
from cosim.systems.generated import layout, loop_from_files

_SRC = Path(fmu_src.__file__).resolve().parent
#: The committed generated runtime of the IWIP (modules and FMU scripts).
SYSTEM = Path(__file__).resolve().parent / "iwip.toml"
SOURCES = layout(_SRC / "generated" / "iwip", "iwip", "IWIPPlant", "AdaptiveIDAPBC")
STATE = ("q1", "q2", "p1", "p2")


def _rim(values):
    """The lowest saddle of Hd: the pendulum hanging (q1 = pi) with z = q2 + gamma2 q1 = 0."""
    return (math.pi, -values["controller"]["gamma2"] * math.pi, 0.0, 0.0)


LOOP = loop_from_files(
    SOURCES, name="iwip", system="IWIPClosedLoop",
    fmus={"floor": {"plant": ("NoopPlant", _SRC / "noop_plant.py"),
                    "controller": ("NoopController", _SRC / "noop_controller.py")}},
    running={"stop_when": ("plant", "q1", FALLEN_ANGLE),
             "estimate_labels": {1: r"$\hat\theta$ of $A$ [N m]",
                                 2: r"$\hat\theta$ of $r_2$ [N m s/rad]",
                                 3: r"$\hat\theta$ of $D_{11}$ [1/(kg m$^2$)]"}},
    studies={"rim": _rim},
)
