"""The closed loop in external FMI engines: libcosim (libcosimpy) and ecos (ecospy).

Both engines couple their FMUs in Jacobi order (every FMU reads the values published at the
previous communication point), so the controller's u reaches the plant one step late; compare
them with our master's ``order="jacobi"``. The FMUs run inside this Python process.
"""
import importlib.util
import os
import shutil
import stat
import subprocess
import sysconfig
import tempfile
import uuid
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path

import attrs
import numpy as np
from fmpy.container_fmu.cli import create_container_fmu
from fmpy.container_fmu.config import Component, Configuration, Connection
from fmpy.model_description import (
    CoSimulation,
    DefaultExperiment,
    ModelDescription,
    ModelVariable,
    Unknown,
)

from cosim import systems
from cosim.core.fmi import model_description


def unavailable_reason(engine):
    """None if the engine's Python package is installed and loads, else why not (one line)."""
    module = {"libcosim": "libcosimpy", "ecos": "ecospy"}[engine]
    if importlib.util.find_spec(module) is None:
        return f'{module} not installed (pip install -e ".[interop]")'
    try:
        importlib.import_module(module)
    except OSError as err:          # e.g. ecospy without Debian's libtbb12
        hint = " (on Debian: apt-get install libtbb12)" if "libtbb" in str(err) else ""
        return f"{module} installed but its native library failed to load: {err}{hint}"
    except ImportError as err:      # installed, but a module it needs is not
        return f"{module} installed but does not import: {err}"
    return None


def available(engine):
    """True if the engine's Python package is installed and loads."""
    return unavailable_reason(engine) is None


def _model_variables(fmus, loop):
    """``{component: {name: fmpy model variable}}`` of the closed loop's FMUs."""
    return {comp: {v.name: v for v in model_description(path).modelVariables}
            for comp, path in loop.component_fmus(fmus).items()}


def _table(times, columns):
    out = np.zeros(len(times), dtype=[("time", float)] + [(k, float) for k in columns])
    out["time"] = times
    for k, v in columns.items():
        out[k] = v
    return out


def run_libcosim(fmus, scenario, run, stop, step):
    """Co-simulate with libcosim; returns a structured array sampled at every step."""
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave

    _quiet_libcosim()
    loop = scenario.loop
    execution = CosimExecution.from_step_size(int(round(step * 1e9)))
    mds = _model_variables(fmus, loop)
    index = {comp: execution.add_local_slave(CosimLocalSlave(fmu_path=str(path),
                                                             instance_name=comp))
             for comp, path in loop.component_fmus(fmus).items()}
    for comp, name, typ, value in loop.typed_parameters(scenario, run, fmus):
        setter = {"Real": execution.real_initial_value,
                  "Integer": execution.integer_initial_value,
                  "Boolean": execution.boolean_initial_value}[typ]
        if not setter(index[comp], mds[comp][name].valueReference, value):
            raise RuntimeError(f"libcosim refused {comp}.{name} = {value!r}")
    for src, dst in loop.connections:
        (sc, sv), (dc, dv) = src.split("."), dst.split(".")
        execution.connect_real_variables(index[sc], mds[sc][sv].valueReference,
                                         index[dc], mds[dc][dv].valueReference)
    return _libcosim_steps(execution, index, mds, loop.record, stop, step)


def _libcosim_steps(execution, index, mds, record, stop, step):
    """Step a libcosim execution, sampling ``record`` at every communication point t_1..t_N."""
    from libcosimpy.CosimObserver import CosimObserver

    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    n = int(round(stop / step))
    refs = {comp: [mds[comp][name].valueReference for name in record[comp]] for comp in record}
    cols = {name: np.zeros(n) for comp in record for name in record[comp]}
    for k in range(n):                     # libcosim initialises on its first step
        execution.step(1)
        for comp, vrs in refs.items():
            for name, value in zip(record[comp], observer.last_real_values(index[comp], vrs)):
                cols[name][k] = value
    return _table(np.arange(1, n + 1) * step, cols)


def run_libcosim_ssp(ssp_path, fmus, stop, step, loop=None):
    """Load an exported .ssp into libcosim (its own SSP reader) and co-simulate it."""
    from libcosimpy.CosimExecution import CosimExecution

    _quiet_libcosim()
    loop = loop or systems.get()
    execution = CosimExecution.from_ssp_file(str(ssp_path), step_size=int(round(step * 1e9)))
    index = {info.name.decode(): info.index for info in execution.slave_infos()}
    return _libcosim_steps(execution, index, _model_variables(fmus, loop), loop.record,
                           stop, step)


def _quiet_libcosim():
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.ERROR)


ENGINES = {"libcosim": run_libcosim}


def run_ecos(fmus, scenario, run, stop, step):
    """Co-simulate with ecos (ecospy); returns a structured array sampled at every step."""
    from ecospy import EcosSimulation
    from ecospy.EcosParameterSet import EcosParameterSet
    from ecospy.EcosSimulationStructure import EcosSimulationStructure

    loop = scenario.loop
    structure = EcosSimulationStructure()
    for comp, path in loop.component_fmus(fmus).items():
        structure.add_model(comp, str(path))
    for src, dst in loop.connections:
        structure.make_real_connection(src.replace(".", "::"), dst.replace(".", "::"))
    params = EcosParameterSet()
    for comp, name, typ, value in loop.typed_parameters(scenario, run, fmus):
        {"Real": params.add_real, "Integer": params.add_int,
         "Boolean": params.add_bool}[typ](f"{comp}::{name}", value)
    structure.add_parameter_set("scenario", params)
    n = int(round(stop / step))
    cols = {name: np.zeros(n + 1) for comp, name in loop.recorded()}
    sim = EcosSimulation(structure=structure, step_size=step)
    try:
        sim.init(parameter_set="scenario")
        for k in range(n + 1):
            for comp, names in loop.record.items():
                for name in names:
                    cols[name][k] = sim.get_real(f"{comp}::{name}")
            if k < n:
                sim.step()
    finally:
        sim.terminate()
        sim.free()
    return _table(np.arange(n + 1) * step, cols)


ENGINES["ecos"] = run_ecos


def ecos_binary():
    """Path of ecospy's standalone ``ecos`` command, made executable (wheels drop the bit)."""

    import ecospy

    src = Path(ecospy.__file__).parent / "binaries" / "ecos"
    if os.access(src, os.X_OK):
        return src
    dst = Path(tempfile.gettempdir()) / f"idapbc-ecos-{src.stat().st_size}" / "ecos"
    if not dst.exists():
        dst.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(src, dst)
        dst.chmod(dst.stat().st_mode | stat.S_IXUSR | stat.S_IXGRP | stat.S_IXOTH)
    return dst


def libpython():
    """The interpreter's shared libpython, which a non-Python host must preload."""

    return os.path.join(sysconfig.get_config_var("LIBDIR"), sysconfig.get_config_var("INSTSONAME"))


def run_ecos_cli(ssp_path, stop, step, parameter_set=None, workdir=None, loop=None,
                 preload=True):
    """Simulate an .ssp with the standalone ``ecos`` binary (a host that is not Python).

    ``parameter_set`` names the SSV parameter set ecos applies (``--parameterSet``); None
    passes no such argument, so ecos applies none and the FMUs start from the start values
    of their model descriptions (which our export sets to the scenario's). ecos writes its
    CSV into ``workdir`` (default: a temporary directory, removed afterwards). libpython is
    preloaded so the pythonfmu FMUs find an interpreter (``preload=False``: nothing is, as
    for the native FMUs). Returns the structured array read from the CSV ecos writes (six
    decimals).
    """
    if workdir is None:
        with tempfile.TemporaryDirectory(prefix="idapbc-ecos-") as tmp:
            return run_ecos_cli(ssp_path, stop, step, parameter_set, tmp, loop, preload)
    env = dict(os.environ)
    env.pop("LD_PRELOAD", None)
    if preload:
        env["LD_PRELOAD"] = libpython()
    cmd = [str(ecos_binary()), "simulate", "--path", str(ssp_path), "--stepSize", repr(step),
           "--stopTime", repr(stop), "--noParallel", "-l", "warn"]
    if parameter_set is not None:
        cmd[-3:-3] = ["--parameterSet", parameter_set]
    before = set(Path(workdir).glob("*.csv"))
    proc = subprocess.run(cmd, cwd=workdir, env=env, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0:
        raise RuntimeError(f"ecos failed ({proc.returncode}): {proc.stderr.strip()[-500:]}")
    written = sorted(set(Path(workdir).glob("*.csv")) - before) or sorted(before)
    if not written:
        raise RuntimeError(f"ecos wrote no CSV in {workdir}: {proc.stderr.strip()[-500:]}")
    csv = max(written, key=lambda p: p.stat().st_mtime_ns)
    header = [h.strip() for h in csv.read_text().splitlines()[0].split(",")]
    data = np.loadtxt(csv, delimiter=",", skiprows=1)
    cols = {name: data[:, header.index(f"{comp}::{name}[REAL]")]
            for comp, name in (loop or systems.get()).recorded()}
    return _table(data[:, header.index("time")], cols)


def isolated(fn, *args, **kwargs):
    """Run ``fn(*args, **kwargs)`` in a fresh Python process and return its result.

    The engines' native libraries (libcosimc, libecosc), fmpy's ``simulate_fmu`` and
    ``simulate_ssp`` unload an FMU's library when done; a pythonfmu library unloaded from a
    live interpreter leaves objects behind that crash a later garbage collection. In a fresh
    process that cannot reach the caller.
    """
    with ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        return pool.submit(fn, *args, **kwargs).result()


def container_fmu(scenario, run, fmus, out, step=None):
    """The closed loop of ``scenario`` (``run``) as one fmpy container FMU at ``out``: its
    components (the FMUs ``fmus``, e.g. the native pair, which need no Python in the host),
    their connections, the recorded signals as outputs (``plant.q1``, ...) and the run's
    parameter values as the container's parameters (start values). The container's own
    binary (fmpy's, C) steps the components at ``step`` (default: the scenario's) in the
    order of the loop's connections (Gauss-Seidel). Returns ``out``."""

    loop = scenario.loop
    step = scenario.step if step is None else step
    comps = {name: Component(name=name, filename=Path(fmus[model]),
                             modelDescription=model_description(fmus[model]))
             for name, model in loop.components.items()}
    var = {name: {v.name: v for v in c.modelDescription.modelVariables}
           for name, c in comps.items()}
    # fmpy 0.3.32 writes a connection's type as the component variable's (FMI 2.0 "Real"),
    # which its container binary does not read: the connectors are given as Float64
    as_f64 = lambda v: attrs.evolve(v, type="Float64")    # noqa: E731
    connections = []
    for src, dst in loop.connections:
        (sc, sv), (dc, dv) = src.split(".", 1), dst.split(".", 1)
        connections.append(Connection(startElement=comps[sc], startConnectors=[
            as_f64(var[sc][sv])], endElement=comps[dc], endConnectors=[as_f64(var[dc][dv])]))
    # the container's value reference 0 is its time (its binary maps variable k to k + 1)
    variables = [ModelVariable(name="time", valueReference=0, type="Real",
                               causality="independent", variability="continuous")]
    mapping = {}
    for comp, name in loop.recorded():
        v = ModelVariable(name=f"{comp}.{name}", valueReference=len(variables), type="Real",
                          causality="output", variability="continuous")
        variables.append(v)
        mapping[v] = [(comps[comp], var[comp][name])]
    n_out = len(variables) - 1
    values = loop.parameters(scenario, run, fmus)
    for comp, params in values.items():
        for name, value in params.items():
            inner = var[comp][name]
            text = ("true" if value else "false") if inner.type == "Boolean" else repr(value)
            v = ModelVariable(name=f"{comp}.{name}", valueReference=len(variables),
                              type=inner.type, causality="parameter", variability="fixed",
                              initial="exact", start=text)
            variables.append(v)
            mapping[v] = [(comps[comp], inner)]
    md = ModelDescription(
        fmiVersion="2.0", modelName=f"{loop.system}_{scenario.name}",
        instantiationToken="{" + str(uuid.uuid4()) + "}",
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=step,
                                  canHandleVariableCommunicationStepSize=True),
        defaultExperiment=DefaultExperiment(startTime="0", stopTime=repr(scenario.stop),
                                            stepSize=repr(step)),
        modelVariables=variables,
        outputs=[Unknown(index=i + 2, variable=v) for i, v in enumerate(variables[1:1 + n_out])])
    config = Configuration(parallelDoStep=False, modelDescription=md,
                           components=list(comps.values()), connections=connections,
                           variableMappings=mapping)
    out = Path(out).resolve()
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=".container-") as tmp:
        (Path(tmp) / "fmu").mkdir()                     # fmpy renames the zip from here
        create_container_fmu(config, Path(tmp) / "fmu", out)
    return out
