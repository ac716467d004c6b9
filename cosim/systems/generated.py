"""Closed loops of systems described in files: design, generated runtime, FMU scripts.

For a description (``cosim/systems/NAME.toml`` or a user's file) :func:`loop_for` derives the
design (:mod:`controller.symbolic`), writes the generated runtime modules
(:mod:`controller.runtime`) and a three-line FMU script per model and FMI version into
``dist/generated/NAME/`` (rewritten only when the description or the generator changed),
and returns the :class:`~cosim.core.loop.ClosedLoop` of the two FMUs, which every command then
consumes. The IWIP's generated runtime is committed in ``fmu_src/generated/iwip/`` (written by
``idapbc generate iwip --out fmu_src/generated``), and :mod:`cosim.systems.iwip` builds its loop from those
files with :func:`loop_from_files`, so that running the IWIP needs no sympy.
"""
import functools
import hashlib
import re
import tomllib
from pathlib import Path

import controller
from controller.errors import DescriptionError
import fmu_src
from cosim.core.loop import ClosedLoop, Shape
from cosim.core.results import _atomic_write
from cosim.systems import descriptions
from fmu_src.adaptive_law import GeneratedAdaptive
from fmu_src.contract import CONTROLLER_OUTPUTS, NAME_U, OUT_HD, OUT_THETA_HAT, OUT_U, OUT_YD
from fmu_src.contract import RUNS as CONTRACT_RUNS

GEN_DIR = Path("dist") / "generated"
_SRC = Path(fmu_src.__file__).resolve().parent
_CONTROLLER = Path(controller.__file__).resolve().parent
#: Files whose change regenerates every system's sources: the designer and the generator
#: (every module of ``controller`` but the hand reference).
_GENERATOR = sorted(p for p in _CONTROLLER.rglob("*.py")
                    if "reference" not in p.relative_to(_CONTROLLER).parts) + [
    Path(fmu_src.__file__).resolve().parent / "contract.py"]     # the variables' texts
_BINDINGS = {2: ("fmu_fmi2", "Fmi2Slave"), 3: ("fmu_fmi3", "Fmi3Slave")}


def _script(model, module, logic, fmi, title, banner):
    binding, base = _BINDINGS[fmi]
    return (f"# {banner}\n"
            f'"""{model}: {title} (FMI {fmi}.0)."""\n'
            f"from {binding} import {base}\n"
            f"from generated_slave import {logic}\n"
            f"import {module} as GENERATED\n\n\n"
            f"class {model}({logic}, {base}):\n"
            f'    """{title}."""\n\n'
            "    GENERATED = GENERATED\n")


def _write(path, text):
    """Write ``text`` to ``path`` (atomically) unless it already holds it; True if it wrote."""

    path = Path(path)
    if not path.exists() or path.read_text() != text:
        _atomic_write(path, lambda f: f.write(text))
        return True
    return False


def layout(target, name, plant_name, ctrl_name):
    """The files of a system's generated runtime in ``target``: ``{"plant": module,
    "controller": module, "scripts": {fmi: {model name: FMU script}}}``."""
    target = Path(target)
    return {"plant": target / f"generated_{name}_plant.py",
            "controller": target / f"generated_{name}_controller.py",
            "scripts": {fmi: {model: target / f"{model.lower()}_fmi{fmi}.py"
                              for model in (plant_name, ctrl_name)} for fmi in _BINDINGS},
            "c": {model: target / f"{model}_model.c" for model in (plant_name, ctrl_name)}}


def generate(description, out_dir=None):
    """Write the runtime modules and FMU scripts of ``description`` (a
    :class:`controller.system.SystemDescription`) into ``out_dir/NAME`` (default
    ``dist/generated``); returns ``(design, files)``, ``files`` as :func:`layout`.
    Nothing is rewritten when the description and the generator are unchanged."""
    from controller import runtime, symbolic  # sympy: the extra [design]

    s = description
    if len(s.inputs) != 1:
        raise DescriptionError(f"{s.path}: the generated runtime supports one input (n = 2); "
                               f"this system has {len(s.inputs)}")
    target = (Path(out_dir or GEN_DIR) / s.name).resolve()
    target.mkdir(parents=True, exist_ok=True)
    digest = hashlib.sha1(Path(s.path).read_bytes()
                          + b"".join(p.read_bytes() for p in _GENERATOR)).hexdigest()
    stamp = target / "SOURCE"
    plant_name, ctrl_name = runtime.model_names(s)
    files = layout(target, s.name, plant_name, ctrl_name)
    files["source"], files["written"] = stamp, []       # every file; those changed now

    def write(path, text):
        if _write(path, text):
            files["written"].append(Path(path))

    d = symbolic.design(s)
    if not (stamp.exists() and stamp.read_text().split()[0] == digest
            and all(p.exists() for p in [files["plant"], files["controller"],
                                         *files["c"].values()])):
        write(files["plant"], runtime.plant_module(d))
        write(files["controller"], runtime.controller_module(d))
        write(files["c"][plant_name], runtime.plant_c(d))
        write(files["c"][ctrl_name], runtime.controller_c(d))
        write(stamp, f"{digest} {runtime.origin(s)}\n")
    title = s.title or s.name
    for fmi, models in files["scripts"].items():
        write(models[plant_name], _script(plant_name, files["plant"].stem,
                                          "GeneratedPlantLogic", fmi, f"{title}, plant",
                                          runtime.banner(s)))
        write(models[ctrl_name], _script(ctrl_name, files["controller"].stem,
                                         "GeneratedControllerLogic", fmi,
                                         f"{title}, adaptive IDA-PBC", runtime.banner(s)))
    return d, files


def _module(path):
    """The generated module at ``path``, executed (it needs nothing but math; no sympy is
    imported here, so that running a generated system costs no designer)."""
    namespace = {"__name__": "controller.codegen.generated"}
    exec(compile(Path(path).read_text(), str(path), "exec"), namespace)
    return type("Generated", (), namespace)


#: Components and runs of every generated loop (those of :func:`loop_for`).
COMPONENTS = ("plant", "controller")
RUNS = CONTRACT_RUNS
#: The run of the inertia-estimating law (its pole-placing form, ``law = 2``), offered by the
#: loops whose controller has it; a scenario runs it only when its ``runs`` name it.
ESTIMATING = "estimating"


def shape(name_or_path):
    """The :class:`~cosim.core.loop.Shape` of a described system's loop, read from its file
    without designing it (no sympy): components, runs, the inertia cases' theta names."""


    path = descriptions.path_of(name_or_path)
    try:
        data = tomllib.loads(path.read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as err:
        raise ValueError(f"cannot read {path}: {err}") from None
    cases = data.get("uncertainty", [])
    names = tuple(c.get("theta") for c in cases if isinstance(c, dict)
                  and c.get("kind") == "inertia")
    return Shape(COMPONENTS, RUNS + ((ESTIMATING,) if _offers_estimating(data) else ()),
                 names)


def _offers_estimating(data):
    """True when a description's loop offers the run ``estimating``, read from the file as
    the generator decides it (``controller.runtime``): measured coordinates, two of them,
    one input, and ``M``, ``G`` and ``Md`` that name no coordinate (the constant design)."""
    coords = data.get("coordinates", {}).get("q", [])
    model, design = data.get("model", {}), data.get("design", {})
    inputs = model.get("inputs", [])
    matrices = [model.get("M", []), model.get("G", []), design.get("Md", [])]
    if not (data.get("measured") and isinstance(coords, list) and len(coords) == 2
            and isinstance(inputs, list) and len(inputs) == 1
            and all(isinstance(m, list) for m in matrices)):
        return False
    words = {w for m in matrices for row in m if isinstance(row, list) for entry in row
             for w in re.findall(r"[A-Za-z_][A-Za-z_0-9]*", str(entry))}
    return not words & set(map(str, coords))


def loop_for(name_or_path):
    """The :class:`ClosedLoop` of a described system (shipped name or path), derived once
    per description file version and generation directory."""
    path = descriptions.path_of(name_or_path)
    return _loop_for(str(path), path.stat().st_mtime_ns, str(GEN_DIR.resolve()))


@functools.lru_cache(maxsize=None)
def _loop_for(path, stamp, gen_dir):
    from controller import runtime  # sympy: the extra [design]

    s = descriptions.load(path)
    _, files = generate(s, gen_dir)
    return loop_from_files(files, name=s.name,
                           system=f"{runtime.class_prefix(s.name)}ClosedLoop")


def loop_from_files(files, name, system, **extras):
    """The :class:`ClosedLoop` of a generated runtime (``files`` as :func:`layout`), built
    from the generated modules alone (no sympy); ``extras`` (``{part: {field: value}}``,
    parts ``"fmus"``, ``"running"``, ``"studies"``) are added to or replace the fields of
    the loop's parts (for example ``running={"stop_when": ...}``)."""

    P, C = _module(files["plant"]), _module(files["controller"])
    state = tuple(name for name, *_ in P.STATE)
    parts = {"fmus": _build_inputs(files, P.NAME, C.NAME), "running": _running(P, C),
             "studies": {}}
    for part, values in extras.items():
        parts[part] = {**parts.get(part, {}), **values}
    return ClosedLoop(
        name=name, system=system,
        components=dict(zip(COMPONENTS, (P.NAME, C.NAME))),
        connections=_connections(P, C, state),
        record={"plant": state, "controller": tuple(
            CONTROLLER_OUTPUTS[i] for i in (OUT_U, OUT_THETA_HAT, OUT_HD, OUT_YD))},
        runs=_runs(C),
        unused={"standard": {"controller.K", "controller.theta_hat_0"}},
        uncertainty={theta: functools.partial(_structured_dM, C, code, len(P.STATE) // 2)
                     for code, kind, theta in C.REGRESSORS if kind == "inertia"},
        estimate=_estimate(C) if C.REGRESSORS else None,
        parts=parts)


def _connections(P, C, state):
    """The links: the state (and the sensors' angles and rates, for the law that needs them,
    ``input_coordinates = 1``; the other laws ignore these inputs) from the plant to the
    controller, the controller's ``u`` to the plant's first input."""
    measured = (tuple(name for name, *_ in C.INPUTS[len(state):])
                if getattr(C, "ESTIMATOR", None) else ())
    return (tuple((f"plant.{v}", f"controller.{v}") for v in state + measured)
            + tuple((f"controller.{NAME_U}", f"plant.{u}") for u, *_ in P.INPUTS[:1]))


def _runs(C):
    """The runs: standard and adaptive, and the estimating law's run when the controller
    has an estimator."""
    return {**dict(zip(RUNS, ({"controller": {"adaptive": False}},
                              {"controller": {"adaptive": True}}))),
            **({ESTIMATING: {"controller": {"adaptive": True, "law": 2,
                                            "input_coordinates": 1}}}
               if getattr(C, "ESTIMATOR", None) else {})}


def _estimate(C):
    """``(phi variable, {code: the parameter its theta_hat estimates})``."""
    return ("controller.phi", {code: (f"uncertainty.{theta}" if kind == "inertia"
                                      else f"plant.{theta}")
                               for code, kind, theta in C.REGRESSORS})


def _build_inputs(files, plant_name, ctrl_name):
    """The loop's ``fmus`` part: the FMU scripts, the native models, the slaves' files."""
    project = [_SRC / "generated_slave.py", _SRC / "adaptive_law.py"]
    return dict(
        scripts=files["scripts"],
        native_models={plant_name: {"c": files["c"][plant_name], "module": files["plant"]},
                       ctrl_name: {"c": files["c"][ctrl_name],
                                   "module": files["controller"]}} if "c" in files else {},
        slave_files={plant_name: [*project, files["plant"]],
                     ctrl_name: [*project, files["controller"]]})


def _running(P, C):
    """The loop's ``running`` part: the monolithic references' law, plant and initial state,
    the target and the estimates' labels."""
    codes = tuple(code for code, *_ in C.REGRESSORS)

    def law(values):
        c = values["controller"]
        if c.get("law") == 1 and c.get("adaptive"):
            # the monolithic references integrate theta_hat' = K Phi yd; the inertia-estimating
            # law is a sampled-data estimator that only the FMUs run
            raise ValueError("the monolithic references run the regressor law only (law = 0), "
                             "not the inertia-estimating law (law = 1): run it through the "
                             "FMUs")
        model = C.MODEL(**{name: c[name] for name, *_ in C.PARAMETERS})
        return GeneratedAdaptive(model, phi=c["phi"], K=c["K"], theta_hat_0=c["theta_hat_0"],
                                 adaptive=c["adaptive"], codes=codes,
                                 theta_min=c["theta_min"], theta_max=c["theta_max"])

    def plant(values):
        p = values["plant"]
        return P.MODEL(**{name: p[name] for name, *_ in P.PARAMETERS})

    def initial_state(values):
        return tuple(values["plant"][f"{name}_0"] for name, *_ in P.STATE)

    state = tuple(name for name, *_ in P.STATE)
    units = {name: unit for name, _, unit, _ in P.PARAMETERS}
    return dict(
        law=law, plant=plant, initial_state=initial_state,
        rhs=lambda t, x, u, model: model.rhs(t, *x, u), integrator=lambda model: model,
        stop_when=None,
        target={q: value for q, value in zip(state, P.EQUILIBRIUM) if value},
        estimate_labels={code: _label(theta, units.get(theta))
                         for code, _, theta in C.REGRESSORS})


def _label(theta, unit):
    """``theta_hat of NAME [unit]`` for a figure's axis."""
    unit = f" [{unit.replace('.', ' ')}]" if unit else ""
    return rf"$\hat\theta$ of {theta}{unit}"


def _structured_dM(C, code, n, value, values):
    """``dM = value v v^T`` with ``v`` (the relaxed condition's direction, the generated
    ``direction_<code>``) at the controller's parameter values."""
    c = values["controller"]
    model = C.MODEL(**{name: c[name] for name, *_ in C.PARAMETERS})
    v = getattr(model, f"direction_{code}")()
    return {"plant": {f"dM{i + 1}{j + 1}": float(value * v[i] * v[j])
                      for i in range(n) for j in range(i, n)}}
