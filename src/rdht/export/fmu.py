"""The designed controller as an FMI 3.0 or FMI 2.0 co-simulation FMU: the C of
:mod:`rdht.export.c` behind the standard's C API, compiled for this platform at export, with
its sources and their build description inside for every other platform.

One communication step of the controller's sample period is one sample: the inputs
``setpoint`` and ``measurement`` (Nm) set at the communication point t go through
``rdht_ctl_step``; the output ``command`` (Nm) read at t + dt is its result and ``fault`` its
fault bits; ``reset`` true puts the controller at rest before the step's sample. The fixed
parameter ``initial_command`` (Nm, default 0) starts it at rest at that command. The design
(plant, target, structure, limits, gains) is in modelDescription.xml as read-only variables
(FMI constants) with units and descriptions. The variables are declared once
(:func:`variables`); modelDescription.xml and the C getters and setters are generated from
that one list.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import platform
import re
import shlex
import shutil
import subprocess
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass

from rdht._validate import InputError
from rdht.codegen.c import c_literal
from rdht.control import equations as eq
from rdht.export import _fmu_c
from rdht.export import c as cexport

#: the FMI versions an FMU can be exported as, the default first
FMI_VERSIONS = ("3", "2")
#: flags of the build at export: C99, floating-point contraction off (bit-identical to the
#: kernel), only the FMI functions exported (two FMUs of rdht in one process do not clash)
CFLAGS = ("-std=c99", "-O2", "-ffp-contract=off", "-fPIC", "-shared", "-fvisibility=hidden")
#: the standard's headers, vendored under fmi_headers/ with their BSD-2-Clause license
HEADERS = {
    "3": ("fmi3Functions.h", "fmi3FunctionTypes.h", "fmi3PlatformTypes.h"),
    "2": ("fmi2Functions.h", "fmi2FunctionTypes.h", "fmi2TypesPlatform.h"),
}
_HEADER_DIR = os.path.join(os.path.dirname(__file__), "fmi_headers")
WRAPPER = {"3": "fmi3_rdht.c", "2": "fmi2_rdht.c"}
_UNITS = {"Nm": {"kg": "1", "m": "2", "s": "-2"}, "s": {"s": "1"}, "Hz": {"s": "-1"}}
_FIRST_CONSTANT_VR = 100
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)  # fixed entry times: the same design gives the same archive


class CompilerNotFound(InputError):
    """No C compiler to build the FMU's binary for this platform."""


@dataclass(frozen=True)
class Variable:
    """One variable of the FMU, as modelDescription.xml and the C getters know it.

    ``type`` is "real" (FMI 3 Float64, FMI 2 Real), "int" (Int32 / Integer), "bool" or "string";
    ``c_value`` is the C expression of its value (``s`` the FMU state) or, for a constant,
    its literal; ``start`` the start value for inputs, parameters and constants.
    """

    name: str
    vr: int
    type: str
    causality: str
    variability: str
    description: str
    c_value: str
    unit: str | None = None
    start: object = None
    fmi3_only: bool = False

    @property
    def initial(self) -> str | None:
        """The ``initial`` attribute modelDescription.xml gives this variable (None: the default for its causality)."""
        if self.causality == "independent":
            return None
        if self.causality == "output":
            return "calculated"
        return "exact"


def _fault_doc() -> str:
    return (
        f"fault bits of the last step, 0: none; {eq.FAULT_SETPOINT}: setpoint, {eq.FAULT_MEASUREMENT}: measurement "
        f"(not finite or beyond +/- design.input_limit_nm), {eq.FAULT_STATE}: internal state not finite "
        "(re-initialised at the safe output) or initial_command not finite; on a fault the command is the safe output"
    )


def _c_string(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _design(ctl) -> list[tuple[str, str, object, str | None, str]]:
    """(name, type, value, unit, description) of the design carried as constants."""
    cfg = ctl.config
    out: list[tuple[str, str, object, str | None, str]] = [
        (
            "design.structure",
            "string",
            cfg.structure,
            None,
            "controller structure (F(z) of the predictor's model error)",
        ),
        ("design.smith", "bool", bool(cfg.smith), None, "Smith predictor on (true) or the bare PID on r - y (false)"),
        ("design.delay_handling", "string", cfg.delay_handling, None, "predictor delay: exact fraction or rounded"),
        ("design.dt_s", "real", float(ctl.dt), "s", "sample period = the fixed communication step"),
        ("design.torque_limit_nm", "real", float(cfg.torque_limit), "Nm", "saturation of the command"),
        ("design.safe_output_nm", "real", float(cfg.safe_output), "Nm", "command on a fault"),
        ("design.error_limit_nm", "real", float(cfg.error_limit), "Nm", "clip of the predictor error"),
        (
            "design.input_limit_nm",
            "real",
            float(ctl.coefficients["in_max"]),
            "Nm",
            "larger |setpoint| or |measurement| is a fault",
        ),
    ]
    m = cfg.model
    if m is not None:
        out += [
            ("design.plant.freq_hz", "real", float(m.freq_hz), "Hz", "plant natural frequency, equation (2)"),
            ("design.plant.zeta", "real", float(m.zeta), None, "plant damping ratio"),
            ("design.plant.delay_s", "real", float(m.delay_s), "s", "plant delay (sampled convention)"),
            ("design.plant.gain", "real", float(m.gain), None, "plant static gain, Nm/Nm"),
        ]
    if ctl.target is not None:
        f, z = ctl.target
        out += [
            ("design.target.freq_hz", "real", float(f), "Hz", "closed-loop target natural frequency, equation (7)"),
            ("design.target.zeta", "real", float(z), None, "closed-loop target damping ratio"),
        ]
    for key, v in sorted(getattr(ctl, "_structure_options", {}).items()):
        if re.fullmatch(r"[A-Za-z_]\w*", key):
            out.append((f"design.structure_options.{key}", "real", float(v), None, f"structure option {key}"))
    pid = cfg.pid
    out += [
        ("design.gains.c0", "real", float(pid.c0), None, "direct gain of C(z), Nm/Nm"),
        ("design.gains.r_i", "real", float(pid.r_i), None, "integrator gain per sample, Nm/Nm"),
        ("design.gains.r_f", "real", float(pid.r_f), None, "gain of the filtered part, Nm/Nm"),
        ("design.gains.a", "real", float(pid.a), None, "pole of the filtered part"),
    ]
    return out


def variables(ctl) -> tuple[Variable, ...]:
    """Every variable of the FMU of ``ctl``, value references in order."""
    nm = "Nm"
    out = [
        Variable("time", 0, "real", "independent", "continuous", "simulation time", "s->time", "s", fmi3_only=True),
        Variable("setpoint", 1, "real", "input", "continuous", "torque setpoint T_sp", "s->setpoint", nm, 0.0),
        Variable("measurement", 2, "real", "input", "continuous", "measured torque T_p", "s->measurement", nm, 0.0),
        Variable(
            "reset",
            3,
            "bool",
            "input",
            "discrete",
            "true: the controller at rest before this step's sample",
            "s->reset",
            None,
            False,
        ),
        Variable(
            "command", 4, "real", "output", "discrete", "motor torque command T_d of the last step", "s->command", nm
        ),
        Variable("fault", 5, "int", "output", "discrete", _fault_doc(), "rdht_ctl_fault(&s->ctl)"),
        Variable(
            "initial_command",
            6,
            "real",
            "parameter",
            "fixed",
            "at the end of initialization the controller is at rest at this command (a bench already settled "
            "there); 0: at rest, as after reset",
            "s->initial_command",
            nm,
            0.0,
        ),
    ]
    for k, (name, typ, value, unit, doc) in enumerate(_design(ctl)):
        if typ == "real":
            lit = c_literal(value, "double")
        elif typ == "bool":
            lit = "1" if value else "0"
        else:
            lit = _c_string(value)
        out.append(Variable(name, _FIRST_CONSTANT_VR + k, typ, "local", "constant", doc, lit, unit, value))
    return tuple(out)


def model_identifier(name: str) -> str:
    """A C identifier from a file name stem: the FMU's modelIdentifier, binary and file name."""
    ident = re.sub(r"\W", "_", name, flags=re.ASCII)
    if not ident or not (ident[0].isalpha() or ident[0] == "_"):
        ident = "rdht_" + ident
    return ident


def file_name(name: str) -> str:
    """The FMU's file name for the model name ``name``: ``<modelIdentifier>.fmu``."""
    return model_identifier(name) + ".fmu"


def _token(ctl, ident: str, fmi: str) -> str:
    payload = json.dumps(
        {"coefficients": ctl.coefficients, "meta": cexport.meta_of(ctl), "id": ident, "fmi": fmi},
        sort_keys=True,
        default=str,
    )
    return "{" + str(uuid.UUID(bytes=hashlib.sha256(payload.encode()).digest()[:16])) + "}"


def _start_text(v: Variable) -> str:
    if v.type == "bool":
        return "true" if v.start else "false"
    if v.type == "real":
        return repr(float(v.start))
    if v.type == "int":
        return str(int(v.start))
    return str(v.start)


def _xml(root: ET.Element) -> str:
    ET.indent(root, space="  ")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _description(ctl) -> str:
    cfg = ctl.config
    return (
        f"rdht torque controller (structure {cfg.structure}, smith={cfg.smith}, "
        f"+/- {cfg.torque_limit:g} Nm) sampled every {ctl.dt:g} s"
    )


def _units(parent: ET.Element, used: set[str]) -> None:
    units = ET.SubElement(parent, "UnitDefinitions")
    for name in sorted(used):
        u = ET.SubElement(units, "Unit", name=name)
        ET.SubElement(u, "BaseUnit", _UNITS[name])


def _variable_attrs(v: Variable) -> dict:
    """The attributes a variable has in both FMI versions' modelDescription.xml."""
    attrs = {
        "name": v.name,
        "valueReference": str(v.vr),
        "description": v.description,
        "causality": v.causality,
        "variability": v.variability,
    }
    if v.initial and v.causality != "input":
        attrs["initial"] = v.initial
    return attrs


def _model_variables(root: ET.Element, used: set[str], dt: str) -> ET.Element:
    """What both versions put between the co-simulation element and the variables (unit
    definitions, the log category, the default experiment); returns the new ModelVariables."""
    _units(root, used)
    logs = ET.SubElement(root, "LogCategories")
    ET.SubElement(logs, "Category", name="logStatusError", description="errors of a call")
    ET.SubElement(root, "DefaultExperiment", startTime="0", stepSize=dt)
    return ET.SubElement(root, "ModelVariables")


def _common_attrs(ctl, ident: str) -> dict:
    from rdht._version import __version__

    return {
        "modelName": ident,
        "description": _description(ctl),
        "generationTool": f"rdht {__version__}",
        "variableNamingConvention": "structured",
    }


def model_description(ctl, ident: str, fmi: str, token: str, source_files=()) -> str:
    """modelDescription.xml of the FMU (FMI ``fmi`` "3" or "2")."""
    vs = [v for v in variables(ctl) if fmi == "3" or not v.fmi3_only]
    used = {v.unit for v in vs if v.unit}
    dt = repr(float(ctl.dt))
    outputs = [v for v in vs if v.causality == "output"]
    init_dep = next(v for v in vs if v.name == "initial_command")
    if fmi == "3":
        root = ET.Element(
            "fmiModelDescription", fmiVersion="3.0", **_common_attrs(ctl, ident), instantiationToken=token
        )
        ET.SubElement(
            root,
            "CoSimulation",
            modelIdentifier=ident,
            canHandleVariableCommunicationStepSize="false",
            fixedInternalStepSize=dt,
            canGetAndSetFMUState="true",
            canSerializeFMUState="true",
            hasEventMode="false",
        )
        mv = _model_variables(root, used, dt)
        tag = {"real": "Float64", "int": "Int32", "bool": "Boolean", "string": "String"}
        for v in vs:
            attrs = _variable_attrs(v)
            if v.unit:
                attrs["unit"] = v.unit
            el = ET.SubElement(mv, tag[v.type], attrs)
            if v.start is not None:
                if v.type == "string":
                    ET.SubElement(el, "Start", value=str(v.start))
                else:
                    el.set("start", _start_text(v))
        ms = ET.SubElement(root, "ModelStructure")
        for v in outputs:  # outputs change at communication points only: no direct feedthrough
            ET.SubElement(ms, "Output", valueReference=str(v.vr), dependencies="")
        for v in outputs:
            ET.SubElement(ms, "InitialUnknown", valueReference=str(v.vr), dependencies=str(init_dep.vr))
        return _xml(root)
    root = ET.Element("fmiModelDescription", fmiVersion="2.0", **_common_attrs(ctl, ident), guid=token)
    cs = ET.SubElement(
        root,
        "CoSimulation",
        modelIdentifier=ident,
        canHandleVariableCommunicationStepSize="false",
        canGetAndSetFMUstate="true",
        canSerializeFMUstate="true",
    )
    if source_files:
        sf = ET.SubElement(cs, "SourceFiles")
        for name in source_files:
            ET.SubElement(sf, "File", name=name)
    mv = _model_variables(root, used, dt)
    tag = {"real": "Real", "int": "Integer", "bool": "Boolean", "string": "String"}
    index = {}
    for k, v in enumerate(vs, start=1):
        index[v.name] = k
        sv = ET.SubElement(mv, "ScalarVariable", _variable_attrs(v))
        t = {}
        if v.unit:
            t["unit"] = v.unit
        if v.start is not None:
            t["start"] = _start_text(v)
        ET.SubElement(sv, tag[v.type], t)
    ms = ET.SubElement(root, "ModelStructure")
    out_el = ET.SubElement(ms, "Outputs")
    for v in outputs:
        ET.SubElement(out_el, "Unknown", index=str(index[v.name]), dependencies="")
    iu = ET.SubElement(ms, "InitialUnknowns")
    for v in outputs:
        ET.SubElement(iu, "Unknown", index=str(index[v.name]), dependencies=str(index[init_dep.name]))
    return _xml(root)


def build_description(ident: str, source_files) -> str:
    """sources/buildDescription.xml (FMI 3): how to build the binary from sources/ elsewhere."""
    root = ET.Element("fmiBuildDescription", fmiVersion="3.0")
    bc = ET.SubElement(root, "BuildConfiguration", modelIdentifier=ident)
    sfs = ET.SubElement(
        bc,
        "SourceFileSet",
        language="C99",
        compilerOptions="-ffp-contract=off (GCC/Clang: keeps a*b + c two roundings, bit-identical to the "
        "Python kernel; never -ffast-math)",
    )
    for name in source_files:
        ET.SubElement(sfs, "SourceFile", name=name)
    ET.SubElement(sfs, "IncludeDirectory", name=".")
    return _xml(root)


def wrapper_source(ctl, fmi: str, token: str) -> str:
    """The C of the FMI API (``fmi`` "3" or "2") around rdht_ctl.c for ``ctl``."""
    vs = variables(ctl)
    by = {v.name: v for v in vs}

    def cases(typ: str) -> str:
        lines = []
        for v in vs:
            if v.type == typ:
                lines += [f"    case {v.vr}: /* {v.name} */", f"        *v = {v.c_value};", "        break;"]
        return "\n".join(lines)

    def not_settable(typ: str) -> str:
        settable = {"setpoint", "measurement", "initial_command", "reset"}
        return "\n".join(f"    case {v.vr}: /* {v.name} */" for v in vs if v.type == typ and v.name not in settable)

    text = _fmu_c.FMI3 if fmi == "3" else _fmu_c.FMI2
    subs = {
        "FMI": "3.0" if fmi == "3" else "2.0",
        "DT": c_literal(ctl.dt, "double"),
        "TOKEN": token,
        **{f"GET_{typ.upper()}": cases(typ) for typ in _fmu_c.GETTER_TYPES},
        "NOT_SETTABLE_REAL": not_settable("real"),
        "NOT_SETTABLE_BOOL": not_settable("bool"),
        "START_SETPOINT": c_literal(by["setpoint"].start, "double"),
        "START_MEASUREMENT": c_literal(by["measurement"].start, "double"),
        "START_INITIAL_COMMAND": c_literal(by["initial_command"].start, "double"),
    }
    for name in ("time", "setpoint", "measurement", "reset", "command", "fault", "initial_command"):
        subs[f"VR_{name.upper()}"] = str(by[name].vr)
    for key, value in subs.items():
        text = text.replace(f"@@{key}@@", value)
    left = re.findall(r"@@\w+@@", text)
    if left:
        raise AssertionError(f"unfilled placeholders in the FMU wrapper: {left}")
    return text


def platform_folder(fmi: str) -> tuple[str, str]:
    """(binaries/ folder name, shared library extension) of this machine in FMI ``fmi``;
    InputError where the standard names none or no cc-style compiler is expected."""
    machine = platform.machine().lower()
    arch = {"x86_64": "x86_64", "amd64": "x86_64", "aarch64": "aarch64", "arm64": "aarch64"}.get(machine)
    system = "linux" if sys.platform.startswith("linux") else "darwin" if sys.platform == "darwin" else None
    if arch is None or system is None:
        raise InputError(
            f"the FMU's binary is built with a cc-style compiler for Linux or macOS on x86_64 or aarch64; "
            f"this machine is {sys.platform} {machine}"
        )
    ext = ".so" if system == "linux" else ".dylib"
    if fmi == "3":
        return f"{arch}-{system}", ext
    fmi2 = {("x86_64", "linux"): "linux64", ("x86_64", "darwin"): "darwin64", ("aarch64", "darwin"): "darwin64"}
    if (arch, system) not in fmi2:
        raise InputError(f"FMI 2.0 names no binaries folder for {system} on {arch}; export with --fmi 3 instead")
    return fmi2[arch, system], ext


def find_compiler() -> list[str]:
    """The C compiler command (``$CC``, else cc, gcc or clang on PATH) as an argument list."""
    cc = os.environ.get("CC", "").strip()
    install = (
        "install a C compiler (Debian/Ubuntu: apt install gcc; Fedora: dnf install gcc; "
        "macOS: xcode-select --install) or set CC to one"
    )
    if cc:
        parts = shlex.split(cc)
        exe = shutil.which(parts[0])
        if exe is None:
            raise CompilerNotFound(
                f"CC={cc!r} is not an executable on PATH, and the FMU's binary is compiled at export: {install}"
            )
        return [exe, *parts[1:]]
    for cand in ("cc", "gcc", "clang"):
        exe = shutil.which(cand)
        if exe:
            return [exe]
    raise CompilerNotFound(
        f"no C compiler found (CC is not set and none of cc, gcc, clang is on PATH), and the FMU's binary is compiled at export: {install}"
    )


def sources(ctl, ident: str, fmi: str, token: str) -> dict[str, str]:
    """{file name: text} of the FMU's sources/ folder (C, the standard's headers, FMI 3's
    buildDescription.xml)."""
    files = dict(cexport.generate_for(ctl, "double"))
    files[WRAPPER[fmi]] = wrapper_source(ctl, fmi, token)
    for h in HEADERS[fmi]:
        with open(os.path.join(_HEADER_DIR, h), encoding="utf-8") as fh:
            files[h] = fh.read()
    with open(os.path.join(_HEADER_DIR, "LICENSE.txt"), encoding="utf-8") as fh:
        files["LICENSE-fmi-headers.txt"] = fh.read()
    if fmi == "3":
        files["buildDescription.xml"] = build_description(ident, _compiled(fmi))
    return files


def _compiled(fmi: str) -> tuple[str, str]:
    return (cexport.SOURCE, WRAPPER[fmi])


def _check(fmi: str) -> None:
    if fmi not in FMI_VERSIONS:
        raise InputError(f"fmi must be one of {FMI_VERSIONS}, got {fmi!r}")


def compile_binary(src_dir: str, out_path: str, fmi: str) -> None:
    """Compile the FMU's C in ``src_dir`` into the shared library ``out_path``. It runs in
    ``src_dir`` on relative names, so no temporary path ends up in the binary and the same
    design gives the same bytes. A compiler that fails on the generated C is a bug
    (RuntimeError with its diagnostics)."""
    cc = find_compiler()
    out_path = os.path.abspath(out_path)
    cmd = [*cc, *CFLAGS, "-I.", "-o", out_path, *_compiled(fmi)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=src_dir)
    if proc.returncode != 0 or not os.path.isfile(out_path):
        raise RuntimeError(f"{shlex.join(cmd)} (in {src_dir}) failed (exit {proc.returncode}):\n{proc.stderr}")


def _zip_entry(zf: zipfile.ZipFile, arcname: str, data: bytes, mode: int) -> None:
    info = zipfile.ZipInfo(arcname, date_time=_ZIP_TIME)
    info.external_attr = (0o100000 | mode) << 16
    info.compress_type = zipfile.ZIP_DEFLATED
    zf.writestr(info, data)


def build(ctl, name: str, fmi: str = "3") -> tuple[str, bytes]:
    """The FMU of a controller, compiled for this platform, as a file name and its bytes.

    Parameters
    ----------
    ctl : TorqueController
        The designed controller (``design_only`` is enough: the kernel is not needed).
    name : str
        The FMU's name, usually the ctl.json file name without extension; made a C identifier
        (:func:`model_identifier`), which is the modelIdentifier, the binary's and the file's name.
    fmi : {"3", "2"}
        FMI 3.0 (default) or FMI 2.0 co-simulation.

    Returns
    -------
    (file_name, data) : (str, bytes)
        ``<ident>.fmu`` and the archive: modelDescription.xml, the binary for this platform in
        binaries/, the sources with their build description in sources/.

    Everything is compiled in a temporary folder that is removed afterwards; nothing else is
    written. CompilerNotFound (an InputError) when there is no C compiler, InputError on a
    platform the FMI version names no binaries folder for.
    """
    _check(fmi)
    folder, ext = platform_folder(fmi)
    find_compiler()  # before any work: the error names what to install
    ident = model_identifier(name)
    token = _token(ctl, ident, fmi)
    src = sources(ctl, ident, fmi, token)
    md = model_description(ctl, ident, fmi, token, source_files=_compiled(fmi) if fmi == "2" else ())
    work = tempfile.mkdtemp(prefix="rdht_fmu_")
    try:
        src_dir = os.path.join(work, "sources")
        os.mkdir(src_dir)
        for fname, text in src.items():
            with open(os.path.join(src_dir, fname), "w", encoding="utf-8", newline="\n") as fh:
                fh.write(text)
        lib = os.path.join(work, ident + ext)
        compile_binary(src_dir, lib, fmi)
        with open(lib, "rb") as fh:
            binary = fh.read()
    finally:
        shutil.rmtree(work, ignore_errors=True)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        _zip_entry(zf, "modelDescription.xml", md.encode(), 0o644)
        _zip_entry(zf, f"binaries/{folder}/{ident}{ext}", binary, 0o755)
        for fname in sorted(src):
            _zip_entry(zf, f"sources/{fname}", src[fname].encode(), 0o644)
    return file_name(name), buf.getvalue()


def write_archive(out_dir, file_name: str, data: bytes) -> str:
    """Write a built FMU with :func:`rdht.export.files.write_all`: a temporary name, then one
    rename, so an error leaves the old file or none, never half of one; a directory or a
    device of that name is refused, not replaced.

    Parameters
    ----------
    out_dir : path
        An existing directory.
    file_name, data : str, bytes
        What :func:`build` returns.

    Returns
    -------
    str
        The path written.
    """
    from rdht.export.files import write_all

    return write_all(out_dir, {file_name: data})[0]


def write(ctl, out_dir, name: str, fmi: str = "3") -> str:
    """:func:`build` the FMU and write it into ``out_dir`` with :func:`write_archive`.

    Parameters
    ----------
    ctl, name, fmi
        As in :func:`build`.
    out_dir : path
        An existing directory.

    Returns
    -------
    str
        The path of ``<ident>.fmu``.
    """
    return write_archive(out_dir, *build(ctl, name, fmi))
