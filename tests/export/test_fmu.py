"""The controller as an FMI 3.0 / 2.0 co-simulation FMU, checked by a real importer (FMPy):
valid by FMPy's validator, bit-identical to the Python kernel through ``simulate_fmu`` and
through FMPy's low-level API on the digital twin, and refused cleanly when it cannot be built."""

import math
import os
import re
import shutil
import subprocess
import zipfile

import numpy as np
import pytest

fmpy = pytest.importorskip("fmpy")  # the test extra installs it; the export itself never needs it

from fmpy import extract, read_model_description, simulate_fmu  # noqa: E402
from fmpy.fmi2 import FMU2Slave  # noqa: E402
from fmpy.fmi3 import FMU3Slave  # noqa: E402
from fmpy.model_description import read_build_description  # noqa: E402
from fmpy.validation import validate_fmu  # noqa: E402

from rdht.cli import main  # noqa: E402
from rdht.control.controller import TorqueController  # noqa: E402
from rdht.export import c as cexport  # noqa: E402
from rdht.export import fmu as fmuexport  # noqa: E402
from rdht.model.plant import PlantModel  # noqa: E402

PLANT = PlantModel.from_table1(150)
STRUCTURES = ("smith", "filtered_smith")
VERSIONS = ("3", "2")
#: samples of the open-loop stream through simulate_fmu: the shortest stream that still takes
#: every path of the kernel a 100,000-sample one takes (what
#: test_the_short_streams_take_every_path_the_long_one_takes shows, line by line and branch by
#: branch), in three consecutive calls (the first, a middle and the last)
N_OPEN_LOOP = 3_000
#: samples of the one plain simulate_fmu call over a whole table (its cost per step grows with
#: the table); the same coverage test shows it too takes the long stream's paths
N_WHOLE_TABLE = 3_000
#: the long stream the short ones are compared with
N_LONG = 100_000


@pytest.fixture(scope="module")
def ctl_files(tmp_path_factory):
    """ctl.json of each structure, as ``rdht tune --save`` writes them."""
    d = tmp_path_factory.mktemp("ctl")
    out = {}
    for s in STRUCTURES:
        path = d / f"ctl_{s}.json"
        TorqueController.design(PLANT, 25.0, 0.7071, structure=s, design_only=True).save(path)
        out[s] = path
    return out


def readme_fmu_section() -> tuple[list[str], str]:
    """(the shell commands, the Python example) of the README's FMU section."""
    import pathlib

    text = (pathlib.Path(__file__).resolve().parents[2] / "README.md").read_text()
    section = text[text.index("### FMU (FMI 3.0 and 2.0 co-simulation)") :]
    commands = re.search(r"```bash\n(.*?)```", section, re.S).group(1).strip().splitlines()
    return commands, re.search(r"```python\n(.*?)```", section, re.S).group(1)


@pytest.fixture(scope="module")
def readme_folder(ctl_files, tmp_path_factory):
    """A folder in which the README's FMU commands ran as written (``rdht`` as
    :func:`rdht.cli.main`), its ctl.json the smith design: they write the module's smith FMUs
    (:func:`fmus`), so the commands a reader copies are the export every test here checks."""
    import shlex

    d = tmp_path_factory.mktemp("readme")
    shutil.copy(ctl_files["smith"], d / "ctl.json")
    with pytest.MonkeyPatch.context() as mp:
        mp.chdir(d)
        for line in readme_fmu_section()[0]:
            argv = shlex.split(line.split("#")[0])
            assert argv[0] == "rdht" and main(argv[1:]) == 0, line
    return d


@pytest.fixture(scope="module")
def fmus(ctl_files, readme_folder, tmp_path_factory):
    """{(structure, fmi): path of the .fmu}, exported through the command line: the smith
    design's by the README's commands (fmu/ctl.fmu, FMI 3; fmu2/ctl.fmu, FMI 2)."""
    out = {("smith", "3"): readme_folder / "fmu" / "ctl.fmu", ("smith", "2"): readme_folder / "fmu2" / "ctl.fmu"}
    for v in VERSIONS:
        d = tmp_path_factory.mktemp(f"fmu-filtered_smith-{v}")
        path = ctl_files["filtered_smith"]
        assert main(["export", str(path), "--target", "fmu", "--out", str(d), "--fmi", v]) == 0
        out["filtered_smith", v] = d / "ctl_filtered_smith.fmu"
    assert set(out) == {(s, v) for s in STRUCTURES for v in VERSIONS}
    return out


# --- the archive and its model description ------------------------------------------------------


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("structure", STRUCTURES)
def test_fmpy_validator_reports_no_problems(fmus, structure, fmi):
    path = fmus[structure, fmi]
    assert validate_fmu(str(path)) == []
    md = read_model_description(str(path), validate=True)
    assert md.fmiVersion == ("3.0" if fmi == "3" else "2.0")
    assert md.coSimulation is not None and md.modelExchange is None
    assert md.coSimulation.canHandleVariableCommunicationStepSize is False
    assert float(md.defaultExperiment.stepSize) == 1e-3


@pytest.mark.parametrize("fmi", VERSIONS)
def test_archive_holds_the_binary_for_this_platform_and_the_sources(fmus, fmi):
    path = fmus["smith", fmi]
    ident = path.stem
    folder = "x86_64-linux" if fmi == "3" else "linux64"
    with zipfile.ZipFile(path) as zf:
        names = set(zf.namelist())
        c_text = zf.read("sources/rdht_ctl.c").decode()
        h_text = zf.read("sources/rdht_ctl.h").decode()
    assert f"binaries/{folder}/{ident}.so" in names
    headers = fmuexport.HEADERS[fmi]
    assert {f"sources/{h}" for h in headers} <= names
    assert "sources/LICENSE-fmi-headers.txt" in names
    md = read_model_description(str(path))
    if fmi == "3":
        assert "sources/buildDescription.xml" in names
        (bc,) = read_build_description(str(path))
        assert bc.modelIdentifier == ident
        assert sorted(bc.sourceFileSets[0].sourceFiles) == sorted(["rdht_ctl.c", "fmi3_rdht.c"])
    else:
        (bc,) = md.buildConfigurations  # FMPy's reading of CoSimulation/SourceFiles
        assert sorted(bc.sourceFileSets[0].sourceFiles) == sorted(["rdht_ctl.c", "fmi2_rdht.c"])
    assert "rdht_ctl_step" in c_text and "rdht_ctl_t" in h_text


def test_sources_are_the_c_export(fmus, ctl_files):
    ctl = TorqueController.load(ctl_files["filtered_smith"], design_only=True)
    expected = cexport.generate_for(ctl, "double")
    with zipfile.ZipFile(fmus["filtered_smith", "3"]) as zf:
        for name, text in expected.items():
            assert zf.read(f"sources/{name}").decode() == text, name


@pytest.mark.parametrize("fmi", VERSIONS)
def test_model_description_carries_units_and_the_design(fmus, ctl_files, fmi):
    import json

    design = json.loads(ctl_files["filtered_smith"].read_text())
    md = read_model_description(str(fmus["filtered_smith", fmi]))
    v = {x.name: x for x in md.modelVariables}
    assert (v["setpoint"].causality, v["setpoint"].unit) == ("input", "Nm")
    assert (v["measurement"].causality, v["measurement"].unit) == ("input", "Nm")
    assert (v["reset"].causality, v["reset"].type) == ("input", "Boolean")
    assert (v["command"].causality, v["command"].unit) == ("output", "Nm")
    assert v["fault"].causality == "output" and v["fault"].type == ("Int32" if fmi == "3" else "Integer")
    assert all(x.description for x in md.modelVariables)
    units = {u.name for u in md.unitDefinitions}
    assert {"Nm", "s", "Hz"} <= units
    # the design: read-only (FMI constants), the numbers of ctl.json exactly
    for key in ("freq_hz", "zeta", "delay_s", "gain"):
        x = v[f"design.plant.{key}"]
        assert (x.causality, x.variability) == ("local", "constant")
        assert float(x.start) == design["plant"][key], key
    for key in ("freq_hz", "zeta"):
        assert float(v[f"design.target.{key}"].start) == design["target"][key]
    assert v["design.structure"].start == "filtered_smith"
    assert v["design.plant.freq_hz"].unit == "Hz" and v["design.plant.delay_s"].unit == "s"
    for key in ("c0", "r_i", "r_f", "a"):
        assert float(v[f"design.gains.{key}"].start) == design["gains"]["discrete"][key]
    for key, opt in design["structure_options"].items():
        assert float(v[f"design.structure_options.{key}"].start) == opt


def _exported(path, fmi, tmp_path):
    d = extract(str(path), unzipdir=str(tmp_path / f"x{fmi}"))
    folder = "x86_64-linux" if fmi == "3" else "linux64"
    lib = os.path.join(d, "binaries", folder, os.path.basename(str(path))[:-4] + ".so")
    out = subprocess.run(["nm", "-D", "--defined-only", lib], capture_output=True, text=True, check=True).stdout
    return {line.split()[-1] for line in out.splitlines() if line.split()[-2] == "T"}


@pytest.mark.parametrize("fmi", VERSIONS)
def test_binary_exports_exactly_the_standard_functions(fmus, fmi, tmp_path):
    """Every function the standard's header declares, and nothing else (the rdht_ctl_* of two
    FMUs loaded in one process cannot clash)."""
    with open(os.path.join(os.path.dirname(fmuexport.__file__), "fmi_headers", f"fmi{fmi}Functions.h")) as fh:
        declared = set(re.findall(rf"FMI{fmi}_Export\s+fmi{fmi}(\w+)TYPE\s+fmi{fmi}\1;", fh.read()))
    declared = {f"fmi{fmi}{n}" for n in declared}
    assert len(declared) > 40
    assert _exported(fmus["smith", fmi], fmi, tmp_path) == declared


# --- simulate_fmu on an input table == the Python kernel, bit for bit ---------------------------


def open_loop_inputs(n: int, seed: int):
    """(setpoint, measurement, reset) for ``n`` samples: steps, a chirp, a long saturation, a
    sensor outage, NaN/inf/huge values on both channels and resets (single and held)."""
    from scipy.signal import lfilter

    rng = np.random.default_rng(seed)
    k = np.arange(n)
    t = k * 1e-3
    r = np.where((k // 700) % 2 == 1, 4.0, -2.0)
    seg = (k >= n // 4) & (k < n // 2)
    ts = t[seg] - t[seg][0]
    r[seg] = 3.0 * np.sin(2 * np.pi * (1.0 + 20.0 * ts / ts[-1]) * ts)
    r[n // 2 : n // 2 + n // 10] = 60.0  # far beyond the limit: a long saturation
    r = r + 0.05 * rng.standard_normal(n)
    y = lfilter([0.02], [1.0, -0.98], r) + 0.02 * rng.standard_normal(n)  # a slow, noisy follower
    bad = [math.nan, math.inf, -math.inf, 1e300, -1e300, 2e9, -1e12]
    for i, j in enumerate(rng.choice(n, size=60, replace=False)):
        y[j] = bad[i % len(bad)]
    for i, j in enumerate(rng.choice(n, size=30, replace=False)):
        r[j] = bad[(i + 3) % len(bad)]
    y[n // 3 : n // 3 + 40] = math.nan  # a sensor outage
    reset = np.zeros(n, dtype=bool)
    reset[rng.choice(n, size=8, replace=False)] = True
    reset[(3 * n) // 4 : (3 * n) // 4 + 25] = True  # held for 25 samples
    return r, y, reset


def input_table(r, y, reset, dt, t0=0.0):
    """The structured array simulate_fmu takes, from time ``t0`` (its time column computed as
    FMPy computes communication points, t0 + n dt, so they meet exactly). FMPy interpolates
    continuous inputs linearly, w0 v0 + w1 v1, which at a sample time is exactly v1 unless v0
    is not finite (0 * inf is NaN); so a non-finite sample and the one after it are written as
    a step (two rows at the same time), which FMPy applies without arithmetic."""
    n = r.size
    t = t0 + np.arange(n) * dt
    bad = ~(np.isfinite(r) & np.isfinite(y))
    step = bad | np.concatenate([[False], bad[:-1]])
    reps = np.where(step, 2, 1)
    rows = np.repeat(np.arange(n), reps)
    table = np.zeros(
        rows.size,
        dtype=[("time", np.float64), ("setpoint", np.float64), ("measurement", np.float64), ("reset", np.bool_)],
    )
    table["time"], table["setpoint"], table["measurement"], table["reset"] = t[rows], r[rows], y[rows], reset[rows]
    return table


#: samples per simulate_fmu call: FMPy binary-searches the table's time column, a strided view
#: it copies on every step, so one call over a table of n rows costs O(n) per step; the
#: stream goes through one FMU instance as consecutive calls (initialize once, terminate once),
#: three of them for N_OPEN_LOOP (a first, a middle and a last)
CHUNK = 1_000


def simulate_in_chunks(path, r, y, reset, dt):
    """simulate_fmu over the whole input, one FMU instance carried from call to call; returns
    (command, fault), the values at the start and after each step."""
    from fmpy.simulation import instantiate_fmu

    d = extract(str(path))
    md = read_model_description(d)
    inst = instantiate_fmu(d, md, fmi_type="CoSimulation")
    n = r.size
    commands, faults = [], []
    for k0 in range(0, n, CHUNK):
        k1 = min(n, k0 + CHUNK)
        t0 = k0 * dt
        res = simulate_fmu(
            d,
            model_description=md,
            fmu_instance=inst,
            start_time=t0,
            stop_time=t0 + (k1 - k0) * dt,
            output_interval=dt,
            input=input_table(r[k0:k1], y[k0:k1], reset[k0:k1], dt, t0),
            output=["command", "fault"],
            initialize=k0 == 0,
            terminate=k1 == n,
        )
        assert res.size == k1 - k0 + 1  # the chunk's start and one row per step
        skip = 0 if k0 == 0 else 1  # a later chunk starts with the previous one's last row
        commands.append(res["command"][skip:])
        faults.append(res["fault"][skip:])
    inst.freeInstance()
    return np.concatenate(commands), np.concatenate(faults)


def kernel_commands(ctl, r, y, reset):
    """(command, fault) of the Python kernel after each sample of the stream, a reset before
    the samples that ask for one."""
    u = np.empty(r.size)
    f = np.empty(r.size, dtype=int)
    for k in range(r.size):
        if reset[k]:
            ctl.reset()
        u[k] = ctl.step(r[k], y[k])
        f[k] = ctl.fault
    return u, f


@pytest.fixture(scope="module")
def open_loop_reference(ctl_files):
    """{structure: (setpoint, measurement, reset, command, fault)}: the open-loop stream and
    the Python kernel's answer to it, computed once for both FMI versions."""
    out = {}
    for s, path in ctl_files.items():
        r, y, reset = open_loop_inputs(N_OPEN_LOOP, seed=3)
        out[s] = (r, y, reset, *kernel_commands(TorqueController.load(path), r, y, reset))
    return out


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("structure", STRUCTURES)
def test_simulate_fmu_equals_the_kernel_bit_for_bit(fmus, ctl_files, open_loop_reference, structure, fmi):
    ctl = TorqueController.load(ctl_files[structure])
    r, y, reset, u_py, f_py = open_loop_reference[structure]
    n = N_OPEN_LOOP
    # the stream reaches saturation and both input fault bits, and comes back from them
    assert np.any(np.abs(u_py) == ctl.torque_limit) and np.any(f_py & 1) and np.any(f_py & 2)
    assert np.count_nonzero(~np.isfinite(r)) > 5 and np.count_nonzero(~np.isfinite(y)) > 40
    assert n > 2 * CHUNK  # a first, a middle and a last call

    command, fault = simulate_in_chunks(fmus[structure, fmi], r, y, reset, ctl.dt)
    assert command.size == n + 1
    assert command[0] == 0.0 and fault[0] == 0  # at rest after initialization
    # the output at t_k+1 is the sample of the inputs at t_k: same IEEE operations, same order
    assert np.array_equal(command[1:], u_py), np.flatnonzero(command[1:] != u_py)[:5]
    assert np.array_equal(fault[1:], f_py)


def test_one_simulate_fmu_call_over_a_whole_table(fmus, ctl_files):
    """The plain call, one table for the whole run (shorter: its cost per step grows with the
    table), gives the same commands."""
    ctl = TorqueController.load(ctl_files["smith"])
    n = N_WHOLE_TABLE
    r, y, reset = open_loop_inputs(n, seed=8)
    u_py, _ = kernel_commands(ctl, r, y, reset)
    res = simulate_fmu(
        str(fmus["smith", "3"]),
        stop_time=n * ctl.dt,
        output_interval=ctl.dt,
        input=input_table(r, y, reset, ctl.dt),
        output=["command"],
    )
    assert res.size == n + 1 and np.array_equal(res["command"][1:], u_py)


#: a program that feeds the controller C a stream of (setpoint, measurement, reset) doubles
#: from stdin as the FMU's doStep does (a reset first where asked) and writes each command
_COVERAGE_DRIVER = """#include <stdio.h>
#include "rdht_ctl.h"
int main(void)
{
    double in[3];
    double u;
    rdht_ctl_t c;
    rdht_ctl_init(&c);
    while (fread(in, sizeof in[0], 3, stdin) == 3) {
        if (in[2] != 0.0) {
            rdht_ctl_reset(&c);
        }
        u = rdht_ctl_step(&c, in[0], in[1]);
        fwrite(&u, sizeof u, 1, stdout);
    }
    return 0;
}
"""


def _coverage_build(fmu_path, d):
    """The FMU's own rdht_ctl.c (from its sources/) built with gcov instrumentation into the
    driver program, in folder ``d``; returns the program's path."""
    import pathlib

    d = pathlib.Path(d)
    with zipfile.ZipFile(fmu_path) as zf:
        for name in ("rdht_ctl.c", "rdht_ctl.h"):
            (d / name).write_bytes(zf.read(f"sources/{name}"))
    (d / "driver.c").write_text(_COVERAGE_DRIVER)
    cc = [shutil.which("gcc")]  # gcov reads GCC's coverage data (clang writes LLVM's)
    flags = ["-std=c99", "-O0", "-ffp-contract=off"]
    subprocess.run([*cc, *flags, "--coverage", "-c", "rdht_ctl.c", "-o", "rdht_ctl.o"], cwd=d, check=True)
    subprocess.run([*cc, *flags, "-c", "driver.c", "-o", "driver.o"], cwd=d, check=True)
    subprocess.run([*cc, "--coverage", "driver.o", "rdht_ctl.o", "-o", "driver"], cwd=d, check=True)
    return d / "driver"


def _paths_taken(driver, r, y, reset):
    """(lines executed, branches taken, commands) of rdht_ctl.c over one stream, as gcov
    counts them: lines by number, branches as (line, index)."""
    import json

    d = driver.parent
    (d / "rdht_ctl.gcda").unlink(missing_ok=True)  # counts of this stream only
    stream = np.column_stack([r, y, reset.astype(float)]).astype("<f8").tobytes()
    out = subprocess.run([str(driver)], input=stream, capture_output=True, check=True, cwd=d).stdout
    report = subprocess.run(["gcov", "-b", "-j", "-t", "rdht_ctl.c"], cwd=d, check=True, capture_output=True).stdout
    (f,) = [f for f in json.loads(report)["files"] if f["file"] == "rdht_ctl.c"]
    lines = {ln["line_number"] for ln in f["lines"] if ln["count"] > 0}
    branches = {(ln["line_number"], i) for ln in f["lines"] for i, b in enumerate(ln["branches"]) if b["count"] > 0}
    return lines, branches, np.frombuffer(out, dtype="<f8")


# off CI a machine without gcov skips it; with CI=true it must run (the short streams above
# rest on it), as .ci/run's C compiler check requires cc
@pytest.mark.skipif(
    os.environ.get("CI") != "true" and not (shutil.which("gcc") and shutil.which("gcov")),
    reason="needs gcc and its gcov",
)
@pytest.mark.parametrize("structure", STRUCTURES)
def test_the_short_streams_take_every_path_the_long_one_takes(fmus, open_loop_reference, structure, tmp_path):
    """Why the bit-for-bit tests above check with N_OPEN_LOOP (and N_WHOLE_TABLE) samples what
    100,000 would: bit-identity holds operation by operation, so a longer stream adds to the
    check only the code paths it takes that a shorter one does not. The FMU's rdht_ctl.c,
    built with gcov and driven by each stream, executes the same lines and takes the same
    branches for the short streams as for the 100,000-sample one: input faults and the
    bumpless restart after them, the error clip and saturation both ways, the resets, the
    delay line's wrap."""
    driver = _coverage_build(fmus[structure, "3"], tmp_path)
    long_lines, long_branches, _ = _paths_taken(driver, *open_loop_inputs(N_LONG, seed=3))
    r, y, reset, u_py, _ = open_loop_reference[structure]
    lines, branches, u_c = _paths_taken(driver, r, y, reset)
    assert np.array_equal(u_c, u_py)  # the instrumented build computes the commands compared above
    assert lines == long_lines, sorted(long_lines - lines)
    assert branches == long_branches, sorted(long_branches - branches)
    whole_lines, whole_branches, _ = _paths_taken(driver, *open_loop_inputs(N_WHOLE_TABLE, seed=8))
    assert whole_lines == long_lines, sorted(long_lines - whole_lines)
    assert whole_branches == long_branches, sorted(long_branches - whole_branches)
    # and those paths are the ones that matter: each of these statements runs
    text = (tmp_path / "rdht_ctl.c").read_text().splitlines()
    step = text.index(next(t for t in text if t.startswith("double rdht_ctl_step(")))
    ran = {text[i - 1].strip() for i in lines if i > step}
    for stmt in (
        "flt = (flt + 1);",  # setpoint fault
        "flt = (flt + 2);",  # measurement fault
        "c->i = ((c->u - (c->k.c0 * err)) - c->f);",  # the bumpless restart after a fault
        "uu = c->k.u_max;",  # saturation, both ways
        "uu = (-c->k.u_max);",
        "uu = c->k.safe;",  # the safe output on a fault
        "c->head = 0;",  # the delay line wraps
        "jb = (jb + c->k.nb);",
    ):
        assert stmt in ran, stmt


# --- the low-level API: an FMU instance as the controller of the digital twin ------------------


class FmuController:
    """An FMU instance through FMPy's low-level API (FMU3Slave / FMU2Slave) with the interface
    :meth:`rdht.twin.bench.Bench.run` steps: ``dt``, ``copy()``, ``prime(command)``,
    ``step(setpoint, measurement)``. ``prime`` is the FMU's own path: reset the instance, set
    the fixed parameter initial_command, initialize again."""

    def __init__(self, path, unzipdir=None, md=None):
        self.path = str(path)
        self.md = md or read_model_description(self.path)
        self.unzipdir = unzipdir or extract(self.path)
        self.fmi3 = self.md.fmiVersion.startswith("3")
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.fmu = cls(
            guid=self.md.guid,
            unzipDirectory=self.unzipdir,
            modelIdentifier=self.md.coSimulation.modelIdentifier,
            instanceName="rdht",
        )
        self.fmu.instantiate()
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.dt = float(self.md.defaultExperiment.stepSize)
        self._set = self.fmu.setFloat64 if self.fmi3 else self.fmu.setReal
        self._get = self.fmu.getFloat64 if self.fmi3 else self.fmu.getReal
        self._inputs = [self.vr["setpoint"], self.vr["measurement"]]
        self._command = [self.vr["command"]]
        self._initialized = False
        self.prime(0.0)

    def prime(self, command):
        if self._initialized:
            self.fmu.reset()
        self._set([self.vr["initial_command"]], [float(command)])
        if self.fmi3:
            self.fmu.enterInitializationMode(startTime=0.0)
        else:
            self.fmu.setupExperiment(startTime=0.0)
            self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()
        self._initialized = True
        self.k = 0

    def step(self, setpoint, measurement):
        self._set(self._inputs, [setpoint, measurement])
        self.fmu.doStep(self.k * self.dt, self.dt)
        self.k += 1
        return self._get(self._command)[0]

    @property
    def fault(self):
        get = self.fmu.getInt32 if self.fmi3 else self.fmu.getInteger
        return get([self.vr["fault"]])[0]

    def copy(self):
        """A second instance of the FMU in this one's state, carried over as a serialized FMU
        state (the standard's way to move a state between instances)."""
        new = FmuController(self.path, self.unzipdir, self.md)
        get, serialize, free, _, _ = new._state_api(self.fmu)
        _, _, free_new, deserialize, install = new._state_api(new.fmu)
        st = get()
        blob = serialize(st)
        free(st)
        st2 = deserialize(blob)
        install(st2)
        free_new(st2)
        new.k = self.k
        return new

    def _state_api(self, fmu):
        """get, serialize, free, deserialize and set of an FMU state, as the version spells them."""
        if self.fmi3:
            names = ("getFMUState", "serializeFMUState", "freeFMUState", "deserializeFMUState", "setFMUState")
        else:
            names = ("getFMUstate", "serializeFMUstate", "freeFMUstate", "deSerializeFMUstate", "setFMUstate")
        return [getattr(fmu, n) for n in names]

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


@pytest.mark.parametrize("fmi", VERSIONS)
@pytest.mark.parametrize("structure", STRUCTURES)
def test_closed_loop_on_the_twin_equals_bench_run_with_the_python_controller(fmus, ctl_files, structure, fmi):
    from rdht.twin.bench import Bench, clamped

    ctl = TorqueController.load(ctl_files[structure])
    k = np.arange(3000)
    sp = np.where((k // 600) % 2 == 1, 3.0, 0.5) + 0.5 * np.sin(2 * np.pi * 7.0 * k * 1e-3)
    sp[2000:2300] = 40.0  # a saturation episode
    log_py = Bench(seed=11).run(clamped(), controller=ctl, setpoint=sp)
    ext = FmuController(fmus[structure, fmi])
    log_fmu = Bench(seed=11).run(clamped(), controller=ext, setpoint=sp)
    for name, v in log_py.channels.items():
        assert np.array_equal(log_fmu[name], v), name  # bit for bit, every channel
    assert np.max(np.abs(log_py["T_d"])) == ctl.torque_limit
    ext.close()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_saved_state_continues_identically(fmus, fmi):
    """getFMUState / serialize / deserialize into another instance: both continue alike."""
    a = FmuController(fmus["filtered_smith", fmi])
    rng = np.random.default_rng(5)
    for r, y in rng.normal(0, 3, (300, 2)):
        a.step(r, y)
    b = a.copy()
    for r, y in rng.normal(0, 3, (300, 2)):
        assert a.step(r, y) == b.step(r, y)
    a.close()
    b.close()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_initial_command_primes_like_the_kernel(fmus, ctl_files, fmi):
    ctl = TorqueController.load(ctl_files["smith"])
    fc = FmuController(fmus["smith", fmi])
    for u0 in (2.5, 1e3, math.nan):  # inside, beyond the limit (saturated), not finite (fault 4)
        ctl.prime(u0)
        fc.prime(u0)
        assert fc._get(fc._command)[0] == ctl.last_output and fc.fault == ctl.fault
        for _ in range(50):
            assert fc.step(1.0, 0.5) == ctl.step(1.0, 0.5)
    assert ctl.fault == 0
    fc.close()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_design_constants_are_read_only_and_read_back(fmus, fmi):
    fc = FmuController(fmus["smith", fmi])
    vr = fc.vr
    assert fc._get([vr["design.plant.freq_hz"], vr["design.dt_s"]]) == [PLANT.freq_hz, 1e-3]
    with pytest.raises(Exception, match="failed with status 3"):
        fc._set([vr["design.plant.freq_hz"]], [1.0])
    with pytest.raises(Exception, match="failed with status 3"):  # fixed: only before initialization ends
        fc._set([vr["initial_command"]], [1.0])
    fc.close()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_a_step_size_other_than_dt_is_refused(fmus, fmi, capfd):
    fc = FmuController(fmus["smith", fmi])
    fc._set(fc._inputs, [1.0, 0.0])
    with pytest.raises(Exception, match="failed with status 3"):
        fc.fmu.doStep(0.0, 2e-3)
    assert "is not the controller's fixed sample period" in capfd.readouterr().out
    fc.fmu.doStep(0.0, 1e-3 * (1 + 1e-12))  # rounding of a communication point is dt
    fc.close()


def _steps_as_the_kernel(path, unzipdir, ctl_file, seed):
    """The FMU at ``path``, its binary the one in ``unzipdir``, computes what the kernel of
    ``ctl_file`` computes, bit for bit, over 2000 random steps."""
    fc = FmuController(path, unzipdir=unzipdir)
    ctl = TorqueController.load(ctl_file)
    rng = np.random.default_rng(seed)
    for r, y in rng.normal(0, 5, (2000, 2)):
        assert fc.step(r, y) == ctl.step(r, y)
    fc.close()


@pytest.mark.parametrize("fmi", VERSIONS)
def test_sources_build_elsewhere_cleanly_with_strict_warnings(fmus, ctl_files, fmi, tmp_path):
    """What an importer on another platform does: compile the files the build description
    lists (FMI 3: buildDescription.xml, with its include directory; FMI 2: the SourceFiles of
    modelDescription.xml, from sources/), here with the strict flags of a firmware build:
    no diagnostic at all, and the binary is the same controller."""
    path = fmus["smith", fmi]
    d = extract(str(path), unzipdir=str(tmp_path / "u"))
    src = os.path.join(d, "sources")
    if fmi == "3":
        (bc,) = read_build_description(d)
        include = bc.sourceFileSets[0].includeDirectories
    else:
        (bc,) = read_model_description(d).buildConfigurations
        include = ["."]  # FMI 2 names no include directory: the importer adds sources/
    folder = "x86_64-linux" if fmi == "3" else "linux64"
    lib = os.path.join(d, "binaries", folder, bc.modelIdentifier + ".so")
    os.remove(lib)
    flags = ["-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2", "-ffp-contract=off", "-fPIC", "-shared"]
    proc = subprocess.run(
        [*fmuexport.find_compiler(), *flags, *(f"-I{os.path.join(src, i)}" for i in include), "-o", lib]
        + [os.path.join(src, f) for f in bc.sourceFileSets[0].sourceFiles],
        capture_output=True,
        text=True,
    )
    assert proc.returncode == 0 and not proc.stderr, proc.stderr
    _steps_as_the_kernel(path, d, ctl_files["smith"], seed=9)


@pytest.mark.skipif(shutil.which("cmake") is None, reason="FMPy builds source FMUs with CMake, which is not installed")
@pytest.mark.parametrize("fmi", VERSIONS)
def test_fmpy_rebuilds_the_binary_from_the_sources(fmus, ctl_files, fmi, tmp_path):
    """FMPy's own source-FMU build (CMake, from buildDescription.xml or the SourceFiles of
    FMI 2) gives a binary that computes what the kernel computes. CMake's default flags do not
    turn contraction off; on x86-64, whose baseline has no FMA instruction, nothing is
    contracted, so the bits still agree (on an FMA target the build needs -ffp-contract=off, as
    buildDescription.xml says)."""
    from fmpy.build import build_platform_binary

    path = fmus["smith", fmi]
    d = extract(str(path), unzipdir=str(tmp_path / "u"))
    folder = "x86_64-linux" if fmi == "3" else "linux64"
    os.remove(os.path.join(d, "binaries", folder, f"{path.stem}.so"))
    build_platform_binary(d, build_dir=None)
    _steps_as_the_kernel(path, d, ctl_files["smith"], seed=4)


# --- bad input, all or nothing ------------------------------------------------------------------


def test_precision_float_is_refused_for_an_fmu(ctl_files, tmp_path, capsys):
    rc = main(["export", str(ctl_files["smith"]), "--target", "fmu", "--out", str(tmp_path), "--precision", "float"])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("rdht: error: ") and err.count("\n") == 1
    assert "--precision" in err and list(tmp_path.iterdir()) == []


def test_fmi_flag_needs_target_fmu(ctl_files, tmp_path, capsys):
    rc = main(["export", str(ctl_files["smith"]), "--target", "c", "--out", str(tmp_path), "--fmi", "2"])
    err = capsys.readouterr().err
    assert rc == 2 and "--fmi" in err and err.count("\n") == 1 and list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("how", ["no-path", "cc-nowhere"])
def test_missing_compiler_is_one_sentence_naming_what_to_install(ctl_files, tmp_path, capsys, monkeypatch, how):
    if how == "no-path":
        monkeypatch.delenv("CC", raising=False)
        monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    else:
        monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    out = tmp_path / "out"
    rc = main(["export", str(ctl_files["smith"]), "--target", "fmu", "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and err.startswith("rdht: error: ") and err.count("\n") == 1, err
    assert "apt install gcc" in err and "compiler" in err
    assert not out.exists()  # the directory the export would have created is not left behind


def test_a_failing_compiler_leaves_the_old_fmu_and_nothing_else(fmus, ctl_files, tmp_path, monkeypatch):
    shutil.copy(fmus["smith", "3"], tmp_path / "ctl_smith.fmu")  # the FMU an earlier export wrote
    old = (tmp_path / "ctl_smith.fmu").read_bytes()
    monkeypatch.setenv("CC", shutil.which("false"))
    with pytest.raises(RuntimeError, match="failed"):
        main(["export", str(ctl_files["smith"]), "--target", "fmu", "--out", str(tmp_path), "--fmi", "2"])
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ctl_smith.fmu"]
    assert (tmp_path / "ctl_smith.fmu").read_bytes() == old


def test_model_identifier_is_a_c_identifier():
    assert fmuexport.model_identifier("ctl") == "ctl"
    assert fmuexport.model_identifier("my ctl-2") == "my_ctl_2"
    assert fmuexport.model_identifier("150cm") == "rdht_150cm"


def test_readme_fmu_commands_and_fmpy_example_run_as_written(readme_folder, fmus, monkeypatch):
    """The commands ran in :func:`readme_folder` and wrote the smith FMUs that
    test_fmpy_validator_reports_no_problems validates (FMI 3.0 and 2.0); the Python example,
    run there as written, gives the kernel's commands."""
    monkeypatch.chdir(readme_folder)
    assert fmus["smith", "3"] == readme_folder / "fmu/ctl.fmu" and fmus["smith", "2"] == readme_folder / "fmu2/ctl.fmu"
    assert read_model_description("fmu2/ctl.fmu").fmiVersion == "2.0"
    ns: dict = {}
    exec(compile(readme_fmu_section()[1], "README.md", "exec"), ns)
    ctl = TorqueController.load("ctl.json")
    u = ns["u"]
    expected = [ctl.step(r, y) for r, y in zip(u["setpoint"], u["measurement"], strict=True)]
    assert np.array_equal(ns["res"]["command"][1:], expected)


def test_what_the_fmu_cannot_be_is_refused_in_one_sentence(ctl_files, monkeypatch):
    from rdht._validate import InputError

    ctl = TorqueController.load(ctl_files["smith"], design_only=True)
    with pytest.raises(InputError, match=r"fmi must be one of \('3', '2'\), got '1'"):
        fmuexport.build(ctl, "ctl", "1")
    monkeypatch.setattr(fmuexport.platform, "machine", lambda: "aarch64")
    with pytest.raises(InputError, match="FMI 2.0 names no binaries folder for linux on aarch64; export with --fmi 3"):
        fmuexport.build(ctl, "ctl", "2")
    assert fmuexport.platform_folder("3") == ("aarch64-linux", ".so")
    monkeypatch.setattr(fmuexport.sys, "platform", "win32")
    with pytest.raises(InputError, match="for Linux or macOS on x86_64 or aarch64; this machine is win32 aarch64"):
        fmuexport.build(ctl, "ctl", "3")


def test_fmi2_instance_without_memory_callbacks_and_a_wrong_guid(fmus, ctl_files):
    """An importer that passes no memory functions gets the C library's; a modelDescription
    of another FMU (a different guid) is refused at instantiation."""
    from fmpy.fmi2 import fmi2CallbackFunctions

    path = str(fmus["smith", "2"])
    md = read_model_description(path)
    d = extract(path)
    slave = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier, instanceName="a")
    slave.instantiate(callbacks=fmi2CallbackFunctions())
    slave.setupExperiment(startTime=0.0)
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    vr = {v.name: v.valueReference for v in md.modelVariables}
    ctl = TorqueController.load(ctl_files["smith"])
    for k in range(200):
        slave.setReal([vr["setpoint"], vr["measurement"]], [2.0, 0.01 * k])
        slave.doStep(k * 1e-3, 1e-3)
        assert slave.getReal([vr["command"]])[0] == ctl.step(2.0, 0.01 * k)
    slave.terminate()
    slave.freeInstance()
    other = FMU2Slave(guid="{not-this-one}", unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier)
    with pytest.raises(Exception, match="Failed to instantiate"):
        other.instantiate()


def test_the_same_design_gives_the_same_archive_and_needs_no_fmpy(fmus, ctl_files, tmp_path):
    """Reproducible: fixed entry times, no temporary path in the binary; another design has
    another instantiation token. The archives ``rdht export`` wrote (the fixture's) are the
    first build of each design: one build here, in another temporary folder and in a process
    where FMPy cannot be imported (the export runs without it: a test dependency only), is the
    second."""
    import io
    import sys

    def token(data):
        md = zipfile.ZipFile(io.BytesIO(data)).read("modelDescription.xml").decode()
        return re.search(r'instantiationToken="([^"]+)"', md)[1]

    code = (
        "import sys; sys.modules['fmpy'] = None\n"
        "from rdht.control.controller import TorqueController\n"
        "from rdht.export import fmu\n"
        f"ctl = TorqueController.load({str(ctl_files['smith'])!r}, design_only=True)\n"
        f"print(fmu.write(ctl, {str(tmp_path)!r}, {fmus['smith', '3'].stem!r}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.strip()
    assert out == str(tmp_path / fmus["smith", "3"].name) and zipfile.is_zipfile(out)
    data = (tmp_path / fmus["smith", "3"].name).read_bytes()
    assert data == fmus["smith", "3"].read_bytes()
    assert token(data) != token(fmus["filtered_smith", "3"].read_bytes())


def test_a_directory_where_the_fmu_goes_is_refused_and_kept(ctl_files, tmp_path, capsys, monkeypatch):
    """Refused before the compile (a compiler that fails would raise): one sentence, the
    directory and what it holds kept."""
    monkeypatch.setenv("CC", shutil.which("false"))
    (tmp_path / "ctl_smith.fmu").mkdir()
    (tmp_path / "ctl_smith.fmu" / "mine.txt").write_text("kept")
    rc = main(["export", str(ctl_files["smith"]), "--target", "fmu", "--out", str(tmp_path)])
    err = capsys.readouterr().err
    assert rc == 2 and "is a directory" in err and err.count("\n") == 1, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ctl_smith.fmu"]
    assert (tmp_path / "ctl_smith.fmu" / "mine.txt").read_text() == "kept"
