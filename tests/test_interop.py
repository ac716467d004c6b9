"""The FMUs in engines nobody on this team wrote: libcosim, ecos (library and standalone
binary), and fmpy's own SSP runner, against our fmpy master; the exported SSP package.

Both libcosim and ecos couple in Jacobi order: every FMU reads the values published at the
previous communication point, so the controller's u reaches the plant one step late. Against
our master in Jacobi order they must agree to rounding; against Gauss-Seidel they differ by
exactly the effect of that one-step lag, which we measure with our own two orders.
"""
from pathlib import Path
import re
import zipfile

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu
from lxml import etree

from cosim.running import external
from cosim.running import parts as run_parts
from cosim import scenarios
from cosim.fmus import ssp
from cosim.core.loop import read_interface
from cosim.running.runner import closed_loop, simulate
from tests.fmu_helpers import open_fmu, release

STOP, STEP = 2.0, 1e-3
STATES = ("q1", "q2", "theta_hat")
#: Horizon of the runs of sim4 (wheel friction) from its package with no parameter set: at
#: 10 s the adaptive q1 is 6.4e-4 rad (the nominal plant's 1.0e-6 rad).
STOP4 = 10.0


@pytest.fixture(scope="module")
def sim2():
    return scenarios.load("sim2")


@pytest.fixture(scope="module")
def ours(fmus, sim2):
    return {order: simulate(sim2, "adaptive", fmus, stop=STOP, order=order)[0]
            for order in ("jacobi", "gauss-seidel")}


@pytest.fixture(scope="module")
def package(fmus, sim2, tmp_path_factory):
    return ssp.export_ssp(sim2, tmp_path_factory.mktemp("ssp") / "sim2.ssp", fmus)


@pytest.fixture(scope="module")
def sim4():
    return scenarios.load("sim4")


@pytest.fixture(scope="module")
def ours4(fmus, sim4):
    """sim4 adaptive over STOP4 in our master, Jacobi order (the engines' order)."""
    return simulate(sim4, "adaptive", fmus, stop=STOP4, order="jacobi")[0]


@pytest.fixture(scope="module")
def packages4(sim4, tmp_path_factory):
    """``package(fmus)``: sim4's SSP package of that FMU pair, exported once per pair."""
    made = {}

    def package(fmus):
        key = str(fmus["IWIPPlant"])
        if key not in made:
            made[key] = ssp.export_ssp(sim4, tmp_path_factory.mktemp("ssp4") / "sim4.ssp", fmus)
        return made[key]
    return package


def _scale(x):
    return max(1.0, float(np.max(np.abs(x))))


def _runs_sim4_adaptive(result, ours, sim4, fmus, tol, offset=0):
    """``result`` (an engine's run of the sim4 package) is sim4's adaptive run: q1, q2 and
    theta_hat equal our Jacobi master's within ``tol`` (times the signal's scale, at least 1),
    and theta_hat has moved from 0 most of the way to the true r2 (the nominal plant with the
    standard controller keeps it at 0)."""
    n = len(result)
    ref = ours[offset:offset + n]
    np.testing.assert_allclose(result["time"], ref["time"], atol=1e-9)
    for name in STATES:
        assert np.max(np.abs(result[name] - ref[name])) <= tol * _scale(ref[name]), name
    theta = sim4.loop.true_theta(sim4, fmus)
    assert theta == 0.0017
    assert 0.5 * theta < result["theta_hat"][-1] < theta       # measured 1.077e-3 at 10 s
    assert 5e-4 < abs(result["q1"][-1]) < 8e-4                 # measured 6.44e-4 rad


def test_ssp_package_content_and_schema(package):
    with zipfile.ZipFile(package) as z:
        names = set(z.namelist())
        assert {"SystemStructure.ssd", "resources/IWIPPlant.fmu",
                "resources/AdaptiveIDAPBC.fmu", "resources/sim2.ssv"} <= names
        ssd, ssv = z.read("SystemStructure.ssd"), z.read("resources/sim2.ssv")
    assert ssp.validate_ssd(ssd) == []
    assert ssp.validate_ssv(ssv) == []
    assert b'name="plant.A"' in ssv and b'name="controller.K"' in ssv
    # the schema check can fail: an unknown connector kind is refused
    broken = ssd.replace(b'kind="input"', b'kind="sideways"', 1)
    assert ssp.validate_ssd(broken) != []


def test_ssp_connections_and_parameters_are_the_closed_loops(package, sim2, fmus):
    """Every connection of the closed-loop definition, and nothing else, is in the .ssd;
    the .ssv holds exactly the run's parameter values (name, type, value) that our master
    gives the FMUs (cosim.core.loop.ClosedLoop.parameters)."""
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
          "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues"}
    with zipfile.ZipFile(package) as z:
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
        ssv = etree.fromstring(z.read("resources/sim2.ssv"))
    found = {(f"{c.get('startElement')}.{c.get('startConnector')}",
              f"{c.get('endElement')}.{c.get('endConnector')}")
             for c in ssd.iter("{%s}Connection" % ns["ssd"])}
    assert found == set(sim2.loop.connections)
    values = {}
    for p in ssv.iter("{%s}Parameter" % ns["ssv"]):
        (kind,) = list(p)
        text = kind.get("value")
        tag = etree.QName(kind).localname
        values[p.get("name")] = (tag, {"Real": float, "Integer": int,
                                       "Boolean": lambda v: v == "true"}[tag](text))
    expected = {}
    for comp, params in sim2.loop.parameters(sim2, "adaptive", fmus).items():
        for name, value in params.items():
            tag = ("Boolean" if isinstance(value, bool) else "Integer" if isinstance(value, int)
                   else "Real")
            expected[f"{comp}.{name}"] = (tag, value)
    assert values == expected


def test_gauss_seidel_and_jacobi_differ_by_the_lag(ours):
    """The reference point for the engines: measured 1.1e-3 rad on q1 over 2 s."""
    diff = np.max(np.abs(ours["jacobi"]["q1"] - ours["gauss-seidel"]["q1"]))
    assert 1e-4 < diff < 1e-2


@pytest.mark.skipif(not external.available("libcosim"), reason="libcosimpy not installed")
@pytest.mark.parametrize("source", ["fmus", "ssp"])
def test_libcosim_equals_our_jacobi_master(fmus, sim2, ours, package, source):
    """Measured: 2e-15 rad on q1, 1e-12 rad on q2 (|q2| ~ 300), 2e-14 on theta_hat."""
    if source == "fmus":
        lc = external.isolated(external.run_libcosim, fmus, sim2, "adaptive", STOP, STEP)
    else:
        lc = external.isolated(external.run_libcosim_ssp, package, fmus, STOP, STEP)
    jac, gs = ours["jacobi"][1:], ours["gauss-seidel"][1:]
    for name in STATES + ("u",):
        assert np.max(np.abs(lc[name] - jac[name])) < 1e-12 * _scale(jac[name]), name
    lag = np.max(np.abs(lc["q1"] - gs["q1"]))
    np.testing.assert_allclose(lag, np.max(np.abs(jac["q1"] - gs["q1"])), rtol=1e-9)


@pytest.mark.skipif(not external.available("ecos"), reason="ecospy or Debian's libtbb12 missing")
def test_ecospy_equals_our_jacobi_master(any_fmus, sim2, ours):
    """States and theta_hat to rounding, with the FMI 2.0 pair and with the FMI 3.0 pair
    (ecos imports both; measured: 0.0), against our Jacobi master on the FMI 2.0 pair. ecos
    reads u after it has passed the new state to the controller, so its logged u is u(x_k),
    not the u(x_(k-1)) the plant received. libcosim is not tried on FMI 3.0: it has no FMI 3.0
    support (libcosim issue #741), and libcosimpy 0.0.6 crashes in add_local_slave on one."""
    ec = external.isolated(external.run_ecos, any_fmus, sim2, "adaptive", STOP, STEP)
    jac = ours["jacobi"]
    for name in STATES:
        assert np.max(np.abs(ec[name] - jac[name])) < 1e-12 * _scale(jac[name]), name


@pytest.mark.skipif(not external.available("ecos"), reason="ecospy or Debian's libtbb12 missing")
def test_ecos_command_line_runs_the_exported_ssp(ours, package, tmp_path):
    """A host that is not a Python process (libpython preloaded). Its CSV has six decimals,
    so the tolerance is half a unit of the sixth decimal plus rounding."""
    ec = external.run_ecos_cli(package, STOP, STEP, "sim2", tmp_path)
    jac = ours["jacobi"]
    n = len(ec)
    assert n >= 1999
    np.testing.assert_allclose(ec["time"], jac["time"][:n], atol=1e-9)
    for name in STATES:
        assert np.max(np.abs(ec[name] - jac[name][:n])) <= 5.1e-7, name


@pytest.mark.skipif(not external.available("ecos"), reason="ecospy or Debian's libtbb12 missing")
def test_ecos_command_line_runs_the_fmi3_package(fmus3, sim2, ours, tmp_path):
    """The same package with the FMI 3.0 FMUs (``idapbc export-ssp --fmi 3``): its .ssd
    validates, and the ecos binary gives the FMI 2.0 package's numbers to the CSV's digits."""
    package3 = ssp.export_ssp(sim2, tmp_path / "sim2_fmi3.ssp", fmus3)
    with zipfile.ZipFile(package3) as z:
        assert ssp.validate_ssd(z.read("SystemStructure.ssd")) == []
    run = tmp_path / "run"
    run.mkdir()
    ec = external.run_ecos_cli(package3, STOP, STEP, "sim2", run)
    jac = ours["jacobi"]
    n = len(ec)
    assert n >= 1999
    for name in STATES:
        assert np.max(np.abs(ec[name] - jac[name][:n])) <= 5.1e-7, name


def test_fmpy_simulate_ssp_reads_the_package(fmus, sim2, ours, package, tmp_path):
    """fmpy's SSP runner starts every connector at 0 and steps before the first exchange, so
    the plant gets u = 0 for its first two steps. A direct emulation of that schedule with
    our plant and controller functions matches it to rounding; against our Jacobi master the
    start-up difference is measured (1.2e-3 rad on q1)."""
    with zipfile.ZipFile(package) as z:
        z.extract("resources/sim2.ssv", tmp_path)
    res = external.isolated(_simulate_ssp, str(package), str(tmp_path / "resources" / "sim2.ssv"))
    q1, _ = _fmpy_schedule(sim2, fmus, res["time"])
    np.testing.assert_allclose(res["plant.q1"], q1, atol=1e-13)
    startup = np.max(np.abs(res["plant.q1"][:len(ours["jacobi"]) - 1] - ours["jacobi"]["q1"][1:]))
    assert 1e-4 < startup < 1e-2


def _fmpy_schedule(scenario, fmus, times):
    """``(q1, theta_hat)`` after each step of fmpy's SSP schedule, emulated with our plant
    and controller functions for the adaptive run of ``scenario``: every connector starts at
    0, each FMU steps with the connector values, then publishes its outputs."""
    law, plant, x = run_parts.model(scenario.loop, scenario, "adaptive", fmus)
    integ = run_parts.models(scenario.loop).integrator(plant)
    u_conn, x_conn = 0.0, (0.0,) * 4
    q1, theta_hat = [], []
    for t in times:
        x = integ.step(t, x, u_conn, STEP)             # plant steps with the connector value
        law.advance(t, STEP, *x_conn)                   # controller steps with its inputs
        u_conn = law.outputs(t + STEP, *x_conn)[0]      # and publishes u after its step
        x_conn = x
        q1.append(x[0])
        theta_hat.append(law.theta_hat)
    return np.array(q1), np.array(theta_hat)


def _simulate_ssp(package, ssv=None, stop=STOP):
    """fmpy's SSP runner, in its own process: fmpy unloads each FMU's library when it is
    done, and a pythonfmu library unloaded from a live interpreter can crash it later.
    With ``ssv`` None no parameter set is given."""
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    if ssv is None:
        return simulate_ssp(package, stop_time=stop, step_size=STEP)
    return simulate_ssp(package, stop_time=stop, step_size=STEP, parameter_set=read_ssv(ssv))


def test_master_without_initial_exchange(fmus, sim2):
    """Without the initial exchange our Jacobi master starts like fmpy's SSP runner: the
    controller's first output comes from its inputs' start values in the model description
    (all 0 here), so the plant's first step has u = 0, and from then on each FMU sees the
    other's previous outputs. A direct emulation of that schedule with our plant and
    controller functions matches it to rounding over 50 steps; with the exchange the first
    torque is the law at x(0) instead."""
    starts = {v.name: float(v.start) for v in read_model_description(fmus["AdaptiveIDAPBC"])
              .modelVariables if v.causality == "input"}
    law, plant, x = run_parts.model(sim2.loop, sim2, "adaptive", fmus)
    integ = run_parts.models(sim2.loop).integrator(plant)
    x_in = tuple(starts[n] for n in ("q1", "q2", "p1", "p2"))
    q1, u = [x[0]], []
    for k in range(50):
        t = k * STEP
        u.append(law.outputs(t, *x_in)[0])
        law.advance(t, STEP, *x)
        x_in, x = x, integ.step(t, x, u[-1], STEP)
        q1.append(x[0])
    u.append(law.outputs(50 * STEP, *x_in)[0])
    sim = closed_loop(sim2, "adaptive", fmus, order="jacobi")
    sim.initial_exchange = False
    data = sim.run(50 * STEP, STEP).merged()
    assert data["u"][0] == 0.0
    np.testing.assert_allclose(data["u"], u, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(data["q1"], q1, rtol=1e-12, atol=1e-15)
    law0, _, x0 = run_parts.model(sim2.loop, sim2, "adaptive", fmus)
    with_exchange = closed_loop(sim2, "adaptive", fmus, order="jacobi").run(STEP, STEP).merged()
    assert abs(law0.outputs(0.0, *x0)[0]) > 0.1
    np.testing.assert_allclose(with_exchange["u"][0], law0.outputs(0.0, *x0)[0], rtol=1e-12)


# -- the package carries the scenario: tools that ignore the parameter bindings ----------------
def _packaged_fmu(package, model, out_dir):
    """The FMU ``model`` as stored in ``package``, written to ``out_dir``; its path."""
    out_dir.mkdir(parents=True, exist_ok=True)
    with zipfile.ZipFile(package) as z:
        path = out_dir / f"{model}.fmu"
        path.write_bytes(z.read(f"resources/{model}.fmu"))
    return path


def _without_starts(xml):
    return re.sub(rb'start="[^"]*"', b"start", xml)


@pytest.mark.parametrize("model", ["IWIPPlant", "AdaptiveIDAPBC"])
def test_packaged_fmus_have_the_scenario_as_start_values(any_fmus, sim4, packages4, model,
                                                         tmp_path):
    """Only the scenario's start values change: every other member of the FMU and every
    other byte of modelDescription.xml as built; fmpy's validation and the FMI XSD pass."""
    comp = next(c for c, m in sim4.loop.components.items() if m == model)
    values = sim4.loop.parameters(sim4, "adaptive", any_fmus)[comp]
    path = _packaged_fmu(packages4(any_fmus), model, tmp_path)
    starts, built = read_interface(path), read_interface(any_fmus[model])
    assert {n: starts[n].start for n in values} == values
    changed = {n for n in starts if starts[n].start != built[n].start}
    assert changed <= set(values)
    assert changed >= ({"r2"} if model == "IWIPPlant" else {"phi", "K"})
    with zipfile.ZipFile(path) as new, zipfile.ZipFile(any_fmus[model]) as old:
        assert new.namelist() == old.namelist()
        for info in old.infolist():
            if info.filename != "modelDescription.xml":
                assert new.read(info.filename) == old.read(info), info.filename
        md_new, md_old = new.read("modelDescription.xml"), old.read("modelDescription.xml")
    # byte for byte apart from start values, and only the scenario's starts changed (above)
    assert md_new != md_old and _without_starts(md_new) == _without_starts(md_old)
    assert validate_fmu(str(path)) == []
    version = etree.fromstring(md_new).get("fmiVersion")[0]               # as test_metadata
    xsd = (Path(fmpy.__file__).parent / "schema" / f"fmi{version}" /
           f"fmi{version}ModelDescription.xsd")
    schema = etree.XMLSchema(etree.parse(str(xsd)))
    assert schema.validate(etree.fromstring(md_new)), schema.error_log


def _read_back(fmu, fmi3, typ, vr):
    """The value of ``vr`` by fmi2GetReal/Integer/Boolean or fmi3GetFloat64/Int32/Boolean."""
    names = {"Real": ("getReal", "getFloat64"), "Integer": ("getInteger", "getInt32"),
             "Boolean": ("getBoolean", "getBoolean")}[typ]
    value = getattr(fmu, names[fmi3])([vr])[0]
    return bool(value) if typ == "Boolean" else value


def test_packaged_fmu_instantiated_alone_has_the_scenario_values(any_fmus, sim4, packages4,
                                                                 tmp_path):
    """An FMU taken out of the package and instantiated by fmpy with no start values applied
    reports the scenario's parameter values: the slave reads them from its own
    modelDescription.xml (fmu_src/fmu_starts.py, fmu_common.py). The FMUs as built report their defaults."""
    package = packages4(any_fmus)
    values = sim4.loop.parameters(sim4, "adaptive", any_fmus)
    iface = sim4.loop.interface(any_fmus)
    for comp, model in sim4.loop.components.items():
        for source, expected in ((_packaged_fmu(package, model, tmp_path / "pkg"), values[comp]),
                                 (any_fmus[model], {n: iface[comp][n].start
                                                    for n in values[comp]})):
            fmu, vr = open_fmu(source, name=f"{comp}-alone", initialize=False)
            try:
                fmi3 = hasattr(fmu, "getFloat64")
                got = {n: _read_back(fmu, fmi3, iface[comp][n].type, vr[n]) for n in expected}
            finally:
                release(fmu)
            assert got == expected, (comp, str(source))
    assert values["controller"]["K"] == 2.08e-5 and values["controller"]["phi"] == 2
    assert values["plant"]["r2"] == 0.0017


@pytest.mark.skipif(not external.available("ecos"), reason="ecospy or Debian's libtbb12 missing")
def test_ecos_binary_without_parameter_set_runs_the_scenario(any_fmus, sim4, ours4, packages4,
                                                             tmp_path):
    """``ecos simulate`` on sim4's package with no --parameterSet (FMI 2.0 and FMI 3.0 FMUs):
    sim4's adaptive run to the CSV's six decimals, not the nominal plant. Measured at 10 s:
    q1 = 6.44e-4 rad, theta_hat = 1.077e-3 (r2 = 1.7e-3); largest difference to our Jacobi
    master 5.0e-7 (the CSV's rounding)."""
    ec = external.run_ecos_cli(packages4(any_fmus), STOP4, STEP, workdir=tmp_path)
    assert len(ec) == len(ours4)
    _runs_sim4_adaptive(ec, ours4, sim4, any_fmus, tol=5.1e-7)


def test_fmpy_simulate_ssp_without_parameter_set_runs_the_scenario(fmus, sim4, ours4,
                                                                   packages4):
    """fmpy's ``simulate_ssp`` on sim4's package with no parameter_set: exactly fmpy's
    schedule (connectors start at 0) of sim4's adaptive run, emulated with our model
    functions (measured difference 0.0). Measured at 10 s: q1 = 6.01e-4 rad (its start-up
    differs from our master's), theta_hat = 1.089e-3. fmpy's SSP runner loads FMI 2.0 only."""
    res = external.isolated(_simulate_ssp, str(packages4(fmus)), None, STOP4)
    q1, theta_hat = _fmpy_schedule(sim4, fmus, res["time"])
    np.testing.assert_allclose(res["plant.q1"], q1, atol=1e-13)
    np.testing.assert_allclose(res["controller.theta_hat"], theta_hat, atol=1e-15)
    theta = sim4.loop.true_theta(sim4, fmus)
    assert 0.5 * theta < res["controller.theta_hat"][-1] < theta
    assert 5e-4 < abs(res["plant.q1"][-1]) < 8e-4


@pytest.mark.skipif(not external.available("libcosim"), reason="libcosimpy not installed")
def test_libcosim_runs_the_scenario_from_the_ssp(fmus, sim4, ours4, packages4):
    """libcosim on sim4's package (its own SSP reader): our Jacobi master to rounding
    (measured 3e-16 rad on q1, 5e-13 rad on q2, 5e-18 on theta_hat)."""
    lc = external.isolated(external.run_libcosim_ssp, packages4(fmus), fmus, STOP4, STEP)
    assert len(lc) == len(ours4) - 1                       # sampled at t_1..t_N
    _runs_sim4_adaptive(lc, ours4, sim4, fmus, tol=1e-12, offset=1)


def _instantiate_unzipped(unzipdir, md, name):
    """``(fmu, messages)``: an fmpy instance of the FMU unzipped in ``unzipdir`` (model
    description ``md``), no start values applied, its log messages collected."""
    from fmpy.fmi2 import (FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE,
                           fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE)
    from fmpy.fmi1 import calloc, free
    from fmpy.fmi3 import FMU3Slave

    messages = []
    kwargs = dict(guid=md.guid, unzipDirectory=str(unzipdir),
                  modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    if md.fmiVersion.startswith("3"):
        fmu = FMU3Slave(**kwargs)
        fmu.instantiate(loggingOn=True, logMessage=lambda env, status, category, message:
                        messages.append(message.decode()))
    else:
        fmu = FMU2Slave(**kwargs)
        callbacks = fmi2CallbackFunctions()
        callbacks.logger = fmi2CallbackLoggerTYPE(
            lambda env, inst, status, category, message: messages.append(message.decode()))
        callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        fmu.instantiate(callbacks=callbacks, loggingOn=True)
    return fmu, messages


_BROKEN = {
    "truncated": lambda xml: xml[:len(xml) // 2],
    "integer-start-not-integral": lambda xml: re.sub(   # phi = 2 -> 2.5; K stays valid
        rb'(name="phi".*?start=")2(")', rb"\g<1>2.5\2", xml, count=1, flags=re.S),
    "another-model": lambda xml: xml.replace(b'modelName="AdaptiveIDAPBC"', b'modelName="X"', 1),
}


@pytest.mark.parametrize("broken", sorted(_BROKEN))
def test_unusable_start_values_keep_the_built_in_defaults(any_fmus, sim4, packages4, broken,
                                                          tmp_path):
    """The slave reads its model description at instantiation and never raises: when the
    file does not parse, a start value does not fit its parameter's type, or the file
    describes another model, the instance keeps every built-in default (none of the valid
    scenario values either), logs a warning and works."""
    from fmpy import extract

    path = _packaged_fmu(packages4(any_fmus), "AdaptiveIDAPBC", tmp_path)
    md = read_model_description(str(path))
    unzipdir = Path(extract(str(path), unzipdir=str(tmp_path / "unzipped")))
    xml = (unzipdir / "modelDescription.xml").read_bytes()
    changed = _BROKEN[broken](xml)
    assert changed != xml
    (unzipdir / "modelDescription.xml").write_bytes(changed)
    fmu, messages = _instantiate_unzipped(unzipdir, md, f"broken-{broken}")
    try:
        fmi3 = md.fmiVersion.startswith("3")
        vr = {v.name: v.valueReference for v in md.modelVariables}
        got = {"K": _read_back(fmu, fmi3, "Real", vr["K"]),
               "phi": _read_back(fmu, fmi3, "Integer", vr["phi"])}
        assert _read_back(fmu, fmi3, "Real", vr["u"]) == 0.0      # the instance answers
    finally:
        release(fmu)
    assert got == {"K": 1.0, "phi": 0}
    assert any("start values of" in m and "not applied" in m for m in messages), messages
