"""Scenarios: thesis simulations 1-11 and user files, as TOML data.

A scenario file (copy one from ``cosim/scenarios/`` and edit it)::

    name = "sim2"
    title = "Simulation 2: input disturbance A sin(t), A = 0.8"
    thesis = "Section 4.3, Figures 4.5-4.8"
    claim = "..."                 # what the thesis says happens (for the report)
    [experiment]                  # stop [s], step [s] (communication step), zoom [s]
    [plant]                       # IWIPPlant parameters by FMU name (A, w, r2, B, q1_0, ...)
    [uncertainty]                 # D11: structured inverse-inertia perturbation (thesis 4.5)
    [controller]                  # AdaptiveIDAPBC parameters (phi, K, theta_hat_0, w, gains)

The scenario layer turns ``D11`` into the plant's ``dM11, dM12, dM22`` with the controller's
design, and derives the true ``theta`` of the chosen regressor (A, r2 or D11).
"""
from dataclasses import dataclass, field
from pathlib import Path
import tomllib

from controller import Gains, IDAPBCDesign, regressors
from plant_model import IWIPParameters, PHYSICAL_NAMES

SCENARIO_DIR = Path(__file__).resolve().parent / "scenarios"
_PLANT_NAMES = set(IWIPParameters.__dataclass_fields__) | {"q1_0", "q2_0", "p1_0", "p2_0"}
_CONTROLLER_NAMES = set(PHYSICAL_NAMES) | set(Gains.__dataclass_fields__) | {
    "phi", "K", "theta_hat_0", "w", "adaptive"}
_TOP = {"name", "title", "thesis", "claim", "experiment", "plant", "uncertainty",
        "controller", "runs"}


class ScenarioError(ValueError):
    """A scenario that cannot be found or read; the message names the culprit."""


@dataclass
class Scenario:
    """A closed-loop experiment run with the standard and the adaptive controller."""

    name: str
    title: str = ""
    thesis: str = ""
    claim: str = ""
    stop: float = 20.0
    step: float = 1e-3
    plant: dict = field(default_factory=dict)
    controller: dict = field(default_factory=dict)
    D11: float = 0.0
    runs: tuple = ("standard", "adaptive")
    zoom: float = 0.0
    source: str = ""

    def design(self):
        """The controller's IDA-PBC design (nominal physical parameters and gains)."""
        nominal = IWIPParameters(**{k: v for k, v in self.controller.items()
                                    if k in PHYSICAL_NAMES})
        gains = Gains(**{k: v for k, v in self.controller.items()
                         if k in Gains.__dataclass_fields__})
        return IDAPBCDesign(nominal, gains)

    def plant_parameters(self):
        """IWIPPlant parameter values, the structured dM from D11 included."""
        values = dict(self.plant)
        if self.D11:
            values["dM11"], values["dM12"], values["dM22"] = self.design().structured_dM(self.D11)
        return values

    def controller_parameters(self, run):
        """AdaptiveIDAPBC parameter values for run ``"standard"`` or ``"adaptive"``."""
        values = dict(self.controller)
        values["adaptive"] = run == "adaptive"
        return values

    def true_theta(self):
        """True value of the estimated parameter for the scenario's regressor (or None)."""
        code = int(self.controller.get("phi", 0))
        if code == regressors.INPUT_DISTURBANCE:
            return float(self.plant.get("A", 0.0))
        if code == regressors.WHEEL_FRICTION:
            return float(self.plant.get("r2", 0.0))
        if code == regressors.INERTIA:
            return float(self.D11)
        return None

    def plant_model_parameters(self):
        """The plant's :class:`IWIPParameters` (without initial state)."""
        values = {k: v for k, v in self.plant_parameters().items()
                  if k in IWIPParameters.__dataclass_fields__}
        return IWIPParameters(**values)

    def initial_state(self):
        return tuple(float(self.plant.get(k, d)) for k, d in
                     (("q1_0", 0.2), ("q2_0", 0.0), ("p1_0", 0.0), ("p2_0", 0.0)))


def available():
    """Names of the shipped scenarios, in thesis order."""
    names = [p.stem for p in SCENARIO_DIR.glob("*.toml")]
    return sorted(names, key=lambda n: (len(n), n))


def load(name_or_path):
    """A shipped scenario by name (``"sim2"``) or a user's TOML file by path."""
    path = Path(name_or_path)
    if path.suffix != ".toml" or not path.exists():
        shipped = SCENARIO_DIR / f"{name_or_path}.toml"
        if not shipped.exists():
            if path.suffix == ".toml":
                raise ScenarioError(f"scenario file not found: {name_or_path}")
            raise ScenarioError(f"unknown scenario {name_or_path!r} (known: "
                                f"{', '.join(available())}; or give a path to a .toml file)")
        path = shipped
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as err:
        raise ScenarioError(f"malformed scenario file {path}: {err}") from None
    return from_dict(data, source=str(path), default_name=path.stem)


def from_dict(data, source="", default_name="scenario"):
    """Build and check a :class:`Scenario` from parsed TOML data."""
    where = source or default_name
    unknown = set(data) - _TOP
    if unknown:
        raise ScenarioError(f"{where}: unknown key(s) {', '.join(sorted(unknown))}")
    exp = data.get("experiment", {})
    bad = set(exp) - {"stop", "step", "zoom"}
    if bad:
        raise ScenarioError(f"{where}: unknown [experiment] key(s) {', '.join(sorted(bad))}")
    plant, ctrl = dict(data.get("plant", {})), dict(data.get("controller", {}))
    for table, values, allowed in (("plant", plant, _PLANT_NAMES),
                                   ("controller", ctrl, _CONTROLLER_NAMES)):
        bad = set(values) - allowed
        if bad:
            raise ScenarioError(f"{where}: unknown [{table}] parameter(s) "
                                f"{', '.join(sorted(bad))}")
        for k, v in values.items():
            if not isinstance(v, (int, float)) or isinstance(v, bool) and k != "adaptive":
                raise ScenarioError(f"{where}: [{table}] {k} = {v!r} must be a number")
    unc = data.get("uncertainty", {})
    bad = set(unc) - {"D11"}
    if bad:
        raise ScenarioError(f"{where}: unknown [uncertainty] key(s) {', '.join(sorted(bad))}")
    if unc.get("D11") and any(k in plant for k in ("dM11", "dM12", "dM22")):
        raise ScenarioError(f"{where}: give either [uncertainty] D11 or [plant] dM11/dM12/dM22")
    runs = tuple(data.get("runs", ("standard", "adaptive")))
    if not runs or set(runs) - {"standard", "adaptive"}:
        raise ScenarioError(f"{where}: runs must be a list of 'standard' and/or 'adaptive'")
    try:
        stop, step, zoom = (float(exp.get(k, d)) for k, d in
                            (("stop", 20.0), ("step", 1e-3), ("zoom", 0.0)))
    except (TypeError, ValueError):
        raise ScenarioError(f"{where}: [experiment] stop and step must be numbers") from None
    return Scenario(name=str(data.get("name", default_name)), title=str(data.get("title", "")),
                    thesis=str(data.get("thesis", "")), claim=str(data.get("claim", "")),
                    stop=stop, step=step, plant=plant, controller=ctrl,
                    D11=float(unc.get("D11", 0.0)), runs=runs,
                    zoom=zoom, source=source)
