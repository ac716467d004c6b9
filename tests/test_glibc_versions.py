"""The native FMUs' Linux binaries need glibc 2.17 at most: the symbol versions each binary
requires (its ELF ``.gnu.version_r`` section) are read here, for the IWIP's FMUs (FMI 2.0
and 3.0) and a described system's. Pinning libm's original symbol versions
(``fmu_src/native/portable.h``) changes no result: the controller built without the pins
gives the same law values, bit for bit, at random parameters and states."""
import random
import struct
import sys
import zipfile

import pytest
from fmpy import read_model_description

from cosim.core.loading import release
from tests.fmu_helpers import open_fmu

pytestmark = pytest.mark.skipif(sys.platform != "linux",
                                reason="the glibc symbol versions are Linux's")

SHT_GNU_VERNEED = 0x6FFFFFFE
OLDEST = (2, 17)


def needed_versions(data):
    """``{library: {version name}}`` an ELF64 little-endian shared object requires, from
    its ``SHT_GNU_verneed`` section (the versions its undefined symbols are bound to)."""
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:
        raise ValueError("not an ELF64 little-endian file")
    shoff, = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + i * shentsize)
                for i in range(shnum)]
    needed = {}
    for _, kind, _, _, offset, _, link, info, _, _ in sections:
        if kind != SHT_GNU_VERNEED:
            continue
        strtab = sections[link][4]

        def name(at):
            end = data.index(b"\0", strtab + at)
            return data[strtab + at:end].decode()

        entry = offset
        for _ in range(info):                   # Elf64_Verneed entries
            _, count, file, aux, nxt = struct.unpack_from("<HHIII", data, entry)
            versions = needed.setdefault(name(file), set())
            a = entry + aux
            for _ in range(count):              # Elf64_Vernaux entries
                _, _, _, vname, anext = struct.unpack_from("<IHHII", data, a)
                versions.add(name(vname))
                a += anext
            entry += nxt
    return needed


def glibc_needed(data):
    """The newest ``GLIBC_x.y`` any library of the binary is required at, as a tuple."""
    found = [tuple(int(n) for n in v[len("GLIBC_"):].split("."))
             for versions in needed_versions(data).values() for v in versions
             if v.startswith("GLIBC_") and v[len("GLIBC_"):].replace(".", "").isdigit()]
    assert found, "no GLIBC_ version required: not a glibc binary?"
    return max(found)


def _binaries(fmus):
    out = {}
    for model, path in fmus.items():
        with zipfile.ZipFile(path) as z:
            so = [n for n in z.namelist() if n.startswith("binaries/") and n.endswith(".so")]
            assert so, f"{model}: no Linux binary"
            out.update({f"{model}:{n}": z.read(n) for n in so})
    return out


def test_iwip_binaries_need_glibc_2_17_at_most(native_pairs):
    for name, data in _binaries(native_pairs[1]).items():
        assert glibc_needed(data) <= OLDEST, (name, needed_versions(data))


def test_a_described_systems_binaries_need_glibc_2_17_at_most(described_fmus):
    for name, data in _binaries(described_fmus("ball_and_beam", runtime="native")).items():
        assert glibc_needed(data) <= OLDEST, (name, needed_versions(data))


def _unpinned(fmu, tmp_path):
    """The FMU rebuilt from its own sources with ``portable.h`` left out (its include guard
    defined): what the compiler and this machine's glibc give without the pins."""
    from cosim.fmus.native import _compile

    unzip = tmp_path / "unpinned"
    with zipfile.ZipFile(fmu) as z:
        z.extractall(unzip)
    for f in (unzip / "binaries").rglob("*"):
        if f.is_file():
            f.unlink()
    _compile(unzip, tmp_path / "build", fmu.stem, c_flags="-DPORTABLE_H")
    out = tmp_path / f"unpinned_{fmu.name}"
    with zipfile.ZipFile(out, "w") as z:
        for f in unzip.rglob("*"):
            if f.is_file():
                z.write(f, f.relative_to(unzip).as_posix())
    return out


@pytest.fixture(scope="module")
def unpinned_controller(native_fmus, tmp_path_factory):
    return _unpinned(native_fmus["AdaptiveIDAPBC"], tmp_path_factory.mktemp("unpinned"))


def _libm_has_new_pow():
    for folder in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64"):
        try:
            with open(f"{folder}/libm.so.6", "rb") as f:
                return b"GLIBC_2.29" in f.read()
        except OSError:
            continue
    return False


def test_without_the_pins_the_controller_needs_a_newer_glibc(unpinned_controller):
    """The check can fail: the same sources without portable.h, linked against this
    machine's libm, require GLIBC_2.29 (pow) where libm has it."""
    if not _libm_has_new_pow():
        pytest.skip("this machine's libm has no GLIBC_2.29 symbols: nothing to pin")
    data = _binaries({"unpinned": unpinned_controller})
    assert [glibc_needed(d) for d in data.values()] == [(2, 29)]


NOMINAL = dict(m=3.228, M=0.33081, l=0.06, L=0.044, I_A=0.043, I_2=0.0004176, g=9.81,
               gamma1=6.1284, gamma2=542.447, Kp=0.0011, Kv=1.98, K1=1e-6)
INPUTS = ("q1", "q2", "p1", "p2", "theta1", "theta2", "dtheta1", "dtheta2")


def law_values(path, cases):
    """Every output of the controller FMU at each case's states, one 1 ms step apart
    (the estimate moving), or the refusal; one list per case."""
    md = read_model_description(str(path))
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    got = []
    for params, states in cases:
        try:
            fmu, vr = open_fmu(path, "c", params)
        except Exception as err:        # fmpy raises on fmi2Error: a refused configuration
            got.append(("refused", type(err).__name__))
            continue
        rows = []
        try:
            for k, x in enumerate(states):
                fmu.setReal([vr[n] for n in INPUTS], x)
                rows.append(fmu.getReal([vr[n] for n in outputs]))
                fmu.doStep(k * 1e-3, 1e-3)
        finally:
            release(fmu)
        got.append(rows)
    return got


def random_cases(n, seed):
    """Parameters within 30 % of the nominal ones, every law and regressor code, and 20
    states per case (momenta and rates over the thesis' ranges)."""
    rng = random.Random(seed)
    cases = []
    for _ in range(n):
        p = {k: v * rng.uniform(0.7, 1.3) for k, v in NOMINAL.items()}
        p["law"] = rng.choice([0, 1, 2])
        p["phi"] = rng.choice([0, 1, 2, 3]) if p["law"] == 0 else 0
        p["K"] = rng.choice([1.08, 2.08e-5, 7.08e3])
        p["input_coordinates"] = 1 if p["law"] else rng.choice([0, 1])
        states = [[rng.uniform(-1, 1), rng.uniform(-10, 10), rng.uniform(-0.2, 0.2),
                   rng.uniform(-0.01, 0.01), rng.uniform(-1, 1), rng.uniform(-10, 10),
                   rng.uniform(-5, 5), rng.uniform(-30, 30)] for _ in range(20)]
        cases.append((p, states))
    return cases


def test_the_pinned_libm_gives_the_same_law_values_bit_for_bit(native_fmus,
                                                              unpinned_controller):
    """200 random configurations, 20 states each: every output of the pinned controller
    (libm's GLIBC_2.2.5 pow) equals the unpinned one's (this machine's newest pow)."""
    cases = random_cases(200, seed=34)
    pinned = law_values(native_fmus["AdaptiveIDAPBC"], cases)
    unpinned = law_values(unpinned_controller, cases)
    ran = [rows for rows in pinned if isinstance(rows, list)]
    assert len(ran) > 190                         # nearly every configuration is valid
    assert [_bits(r) for r in pinned] == [_bits(r) for r in unpinned]


def _bits(rows):
    """A case's outputs as their IEEE 754 bytes (-0.0 and 0.0, NaNs, told apart)."""
    if not isinstance(rows, list):
        return rows
    return [struct.pack(f"<{len(row)}d", *row) for row in rows]
