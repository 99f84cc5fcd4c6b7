"""`fmurig build`: every FMU of the catalogue, self-contained and FMI-complete.

For each FMU class the build

1. bundles the project modules the class imports under a package name unique to
   their content (`fmurig.toolchain.bundle`);
2. lets pythonfmu package the bundle;
3. rewrites modelDescription.xml: UnitDefinitions and a unit on every Real, min and
   max from each parameter's declared domain, Output `dependencies` from the class's
   declarations, InitialUnknowns, a DefaultExperiment and the model description, a
   GUID derived from the FMU's content and no build time, and writes the archive with
   fixed timestamps in name order, so the same sources give byte-identical FMUs;
4. replaces the FMU binary by the status shim (`fmurig/fmu/fmi_status_shim.c`,
   compiled here for each FMU with its GUID, its entry module and this interpreter's
   path), which starts a Python in hosts that have none, checks fmi2Instantiate's
   arguments and answers fmi2Error where the model logged an error instead of
   pythonfmu's fmi2Discard/fmi2Fatal.

Besides the benchmark's monolithic reference loop and the gain-design formulas that
`fmurig design` and `tune` use, this is the only module of fmurig that imports model
code (it loads each FMU class to bundle it and write its model description).
"""
import ast
import hashlib
import importlib
import inspect
import json
import math
import os
import sys
import tempfile
import uuid
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from pythonfmu import FmuBuilder

from fmurig.master.archive import write_reproducible_zip
from fmurig.master.native import CompileError, compile_library, fmi_headers
from fmurig.toolchain.bundle import (PACKAGE, ROOT, SHIM_SOURCE, SHIM_SOURCES, BuildError, bundle_files,
                                     bundle_tag, byte_code, in_bundle, rewrite_imports)
from fmurig.toolchain.documentation import index_html
from fmurig.toolchain.fmi3 import FOLDER as FMI3_FOLDER, build_fmi3
from fmurig.toolchain.model_description import dependencies, fmurig_version, unit_definitions, xml_bytes
from fmurig.toolchain.references import layer

INNER_LIBRARY = "pythonfmu-export.so"
# pythonfmu's package as the FMU carries it starts with its builders, whose imports
# (argparse, tempfile, zipfile, inspect, minidom) cost an FMU's start-up 30 ms: they
# are imported when first asked for
RUNTIME_INIT = "resources/pythonfmu/__init__.py"
LEAN_PYTHONFMU_INIT = b'''"""pythonfmu, as an fmurig FMU carries it: the builders imported only when asked for."""
from ._version import __version__
from .enums import Fmi2Causality, Fmi2Initial, Fmi2Variability
from .fmi2slave import Fmi2Slave
from .variables import Boolean, Integer, Real, String
from .default_experiment import DefaultExperiment

_BUILDERS = {"FmuBuilder": "builder"}


def __getattr__(name):
    if name in _BUILDERS:
        from importlib import import_module

        return getattr(import_module(f".{_BUILDERS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
'''

# pythonfmu 0.7.0's loader (findClass) re-runs the entry file at every instantiation
# and then releases a reference to the module's globals that it never took: the
# globals are freed while still in use and the host crashes, at once or at exit.
# Each run of the file takes one reference that no Python object owns, which
# balances that release (the globals then live until the process ends).
ENTRY_SCRIPT = '''"""FMU entry point of {name}."""
import ctypes

from {bundle}.{module} import {name}

ctypes.pythonapi.Py_IncRef(ctypes.py_object(globals()))
'''

CATALOGUE = (
    ("fmurig.models.plants.target.fmu", "Target"),
    ("fmurig.models.plants.pantilt.fmu", "PanTilt"),
    ("fmurig.models.plants.camera.fmu", "Camera"),
    ("fmurig.models.plants.encoder.fmu", "Encoder"),
    ("fmurig.models.plants.rate_gyro.fmu", "RateGyro"),
    ("fmurig.models.plants.signal.fmu", "Signal"),
    ("fmurig.models.plants.signal.fmu", "AngleSignal"),
    ("fmurig.models.plants.signal.fmu", "VoltageSignal"),
    ("fmurig.models.plants.signal.fmu", "TorqueSignal"),
    ("fmurig.models.controllers.vision_pid.fmu", "VisionPID"),
    ("fmurig.models.controllers.pointing.fmu", "Pointing"),
    ("fmurig.models.controllers.joint_pid.fmu", "JointPID"),
    ("fmurig.models.controllers.fuzzy_pursuit.fmu", "FuzzyPursuit"),
    ("fmurig.models.controllers.rate_stabilizer.fmu", "RateStabilizer"),
    ("fmurig.models.plants.quadrotor_identified.fmu", "QuadrotorRigIdentified"),
    ("fmurig.models.plants.imu.fmu", "IMU"),
    ("fmurig.models.controllers.attitude_estimator.fmu", "AttitudeEstimator"),
    ("fmurig.models.plants.quadrotor_rig.fmu", "QuadrotorRig"),
    ("fmurig.models.plants.mixer.fmu", "Mixer"),
    ("fmurig.models.controllers.attitude_pid.fmu", "AttitudePID"),
    ("fmurig.models.controllers.attitude_lyapunov.fmu", "AttitudeLyapunov"),
)


# -- model description ----------------------------------------------------------
def complete_model_description(pythonfmu_xml, slave):
    """modelDescription.xml with units, dependencies and InitialUnknowns added."""
    root = ET.fromstring(pythonfmu_xml)
    cls = type(slave)
    root.set("guid", "")   # derived from the content once every entry is final
    root.attrib.pop("generationDateAndTime", None)   # a build time would make builds differ
    root.set("description", cls.description)
    root.set("author", "fmurig")
    root.set("version", fmurig_version())
    variables = root.find("ModelVariables")
    index = {}
    for position, sv in enumerate(variables.findall("ScalarVariable"), start=1):
        name = sv.get("name")
        index[name] = position
        real = sv.find("Real")
        if real is not None:
            real.set("unit", slave.units[name])
        domain = slave.domains.get(name)
        if domain is not None:
            value = sv.find("Real") if real is not None else sv.find("Integer")
            for attribute, bound in (("min", domain.low), ("max", domain.high)):
                if math.isfinite(bound):
                    value.set(attribute, repr(float(bound)) if real is not None else str(int(bound)))
        if not sv.get("description"):
            raise BuildError(f"{cls.__name__}.{name} has no description")
    cosimulation = root.find("CoSimulation")
    # the FMU runs its own model in the host's process (with a CPython library), it is no
    # front end of an external tool: docs/fmi_semantics.md, "needsExecutionTool"
    cosimulation.set("needsExecutionTool", "false")
    cosimulation.set("canGetAndSetFMUstate", "true")   # fmurig/fmu/state.py, through the shim
    cosimulation.set("canSerializeFMUstate", "true")
    children = list(root)
    root.insert(children.index(cosimulation) + 1,
                unit_definitions(set(slave.units.values())))
    if root.find("DefaultExperiment") is None:
        raise BuildError(f"{cls.__name__} declares no default_experiment")
    parameters = [index[sv.get("name")] for sv in variables.findall("ScalarVariable")
                  if sv.get("causality") == "parameter"]
    structure = root.find("ModelStructure")
    for child in list(structure):
        structure.remove(child)
    outputs = ET.SubElement(structure, "Outputs")
    initial = ET.SubElement(structure, "InitialUnknowns")
    for name in sorted(slave.dependencies, key=index.get):
        direct = sorted(index[d] for d in slave.dependencies[name])
        initializing = {index[d] for d in slave.initial_dependencies[name]}
        ET.SubElement(outputs, "Unknown", dependencies(index[name], direct))
        ET.SubElement(initial, "Unknown", dependencies(index[name], sorted(initializing | set(parameters))))
    return xml_bytes(root)


# -- binaries -------------------------------------------------------------------
def _c_string(text):
    return json.dumps(text, ensure_ascii=False)


def compile_shim(directory, guid, entry_module):
    """Compile the status shim for the FMU with `guid` and `entry_module` into
    `directory`; returns the library path."""
    defines = {"INNER_LIBRARY": INNER_LIBRARY, "FMU_GUID": guid, "ENTRY_MODULE": entry_module,
               "BUILD_PYTHON": os.path.realpath(sys.executable)}   # `python` and `python3` of one venv: one binary
    try:
        return compile_library([SHIM_SOURCE], Path(directory) / "shim.so",
                               [f"-D{name}={_c_string(value)}" for name, value in defines.items()]
                               + [f"-I{fmi_headers()}", "-ldl", "-lpthread", "-lm"])
    except CompileError as exc:
        raise BuildError(str(exc)) from None


# -- one FMU --------------------------------------------------------------------
def build_fmu(module, class_name, dest, root=ROOT, standalone=False):
    """Build `class_name` from `module` into `dest`/<class_name>.fmu (and its FMI 3.0
    version into `dest`/fmi3/); `standalone`: the FMI 2.0 FMU only, carrying its own
    CPython (fmurig/toolchain/standalone.py)."""
    files = bundle_files(module, root)
    bundle = f"_fmurig_{class_name}_{bundle_tag(files, root)}"
    with tempfile.TemporaryDirectory(prefix="fmurig_build_") as temp:
        temp = Path(temp)
        package = temp / bundle
        package.mkdir()
        (package / "__init__.py").write_text(f'"""Bundled model code of {class_name}."""\n')
        for rel in files:
            target = package.joinpath(*rel.parts[rel.parts[0] == "fmurig":])
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_text(rewrite_imports((root / rel).read_text(), rel, bundle))
        script = temp / f"{bundle}_entry.py"
        script.write_text(ENTRY_SCRIPT.format(name=class_name, bundle=bundle, module=in_bundle(module)))
        try:
            raw = Path(FmuBuilder.build_FMU(script, dest=temp / "out", project_files=[package]))
            model_module = importlib.import_module(f"{bundle}.{in_bundle(module)}")
            slave = getattr(model_module, class_name)(instance_name="build")
        finally:
            # pythonfmu leaves the build folder on sys.path and the bundle imported
            while str(temp) in sys.path:
                sys.path.remove(str(temp))
            for name in [m for m in sys.modules if m.split(".")[0] in (bundle, script.stem)]:
                del sys.modules[name]
        target = Path(dest) / f"{class_name}.fmu"
        target.parent.mkdir(parents=True, exist_ok=True)
        folder = root.joinpath(*module.split(".")[:-1])
        readme = folder / "README.md"
        # the equations: the FMU's docstrings, then those of the law modules it wraps
        laws = [ast.get_docstring(ast.parse((root / rel).read_text())) for rel in files
                if Path(rel).parts[:2] != ("fmurig", "fmu") and Path(rel).name != "__init__.py"
                and Path(rel).with_suffix("").parts != tuple(module.split("."))]
        equations = [inspect.getdoc(model_module), inspect.getdoc(type(slave)), *laws]
        extra = {**layer(folder, class_name), "documentation/index.html": index_html(
            class_name, type(slave).description or "", "\n\n".join(e for e in equations if e),
            readme.read_text() if readme.is_file() else "")}
        write_reproducible_zip(target, _entries(raw, class_name, slave, temp, extra, standalone))
        if not standalone:
            build_fmi3(target, Path(dest) / FMI3_FOLDER, temp, INNER_LIBRARY, os.path.realpath(sys.executable))
    return target


def _entries(raw, class_name, slave, temp, extra, standalone=False):
    """The FMU's entries: pythonfmu's (its byte code replaced by ours, `bundle.byte_code`)
    with the completed model description,
    `extra` (the committed reference results, FMI-LS-REF, fmurig/toolchain/references.py, and the
    documentation, fmurig/toolchain/documentation.py), a GUID derived
    from the content, and the shim as the binary. The same sources and tools give the
    same bytes."""
    with zipfile.ZipFile(raw) as source:
        # pythonfmu's stock binaries for other platforms (win64) have none of the shim's
        # semantics, and no test here loads them: left out (README, "Platforms")
        entries = {item.filename: source.read(item) for item in source.infolist()
                   if not item.is_dir() and "__pycache__" not in item.filename
                   and not (item.filename.startswith("binaries/") and not item.filename.startswith("binaries/linux64/"))}
    entries.update(extra)
    entries[RUNTIME_INIT] = LEAN_PYTHONFMU_INIT
    entries.update(byte_code({name: data for name, data in entries.items() if name.startswith("resources/")}))
    binary = f"binaries/linux64/{class_name}.so"
    entries[f"binaries/linux64/{INNER_LIBRARY}"] = entries.pop(binary)
    entries["modelDescription.xml"] = complete_model_description(entries["modelDescription.xml"], slave)
    if standalone:
        from fmurig.toolchain.standalone import runtime_entries

        step = float(ET.fromstring(entries["modelDescription.xml"]).find("DefaultExperiment").get("stepSize"))
        entries.update(runtime_entries([(entries, class_name, step)]))
    digest = hashlib.sha256(b"".join(source.read_bytes() for source in SHIM_SOURCES))
    for name in sorted(entries):
        digest.update(name.encode() + b"\0" + entries[name])
    guid = str(uuid.uuid5(uuid.NAMESPACE_URL, f"fmurig:{class_name}:{digest.hexdigest()}"))
    entries["modelDescription.xml"] = entries["modelDescription.xml"].replace(b'guid=""', f'guid="{guid}"'.encode(), 1)
    entry_module = entries["resources/slavemodule.txt"].decode().strip()
    entries[binary] = Path(compile_shim(temp, guid, entry_module)).read_bytes()
    return entries


# -- building only what changed ------------------------------------------------------------
MANIFEST = ".fmurig-build.json"   # in the FMU folder: {output: {"inputs": digest, "sha256": of the file}}


def _tools_digest():
    """What every output depends on: the toolchain, the FMU base and shim, the master's
    modules the build uses (archives, compiling, SSP names), the interpreter, pythonfmu and
    FMPy (the FMI headers), the C compiler, the sanitizer flags and fmurig's version."""
    import subprocess

    import fmpy
    import pythonfmu

    from fmurig.master.native import sanitizer_flags

    digest = hashlib.sha256()
    for folder in ("toolchain", "fmu", "master"):
        for path in sorted((PACKAGE / folder).rglob("*")):
            if path.is_file() and "__pycache__" not in path.parts:
                digest.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes())
    compiler = subprocess.run(["cc", "--version"], capture_output=True, text=True).stdout
    for text in (os.path.realpath(sys.executable), sys.version, pythonfmu.__version__, fmpy.__version__, compiler,
                 repr(sanitizer_flags()), fmurig_version()):
        digest.update(str(text).encode() + b"\0")
    return digest.hexdigest()


def _fmu_inputs(module, class_name, tools):
    """The digest of everything the FMU `class_name` is built from: its bundled model code,
    its model folder (readme, committed reference results) and the tools."""
    digest = hashlib.sha256(f"{tools}:{module}:{class_name}".encode())
    folder = ROOT.joinpath(*module.split(".")[:-1])
    paths = {ROOT / rel for rel in bundle_files(module)} | {p for p in folder.rglob("*") if p.is_file()}
    for path in sorted(p for p in paths if "__pycache__" not in p.parts):
        digest.update(str(path.relative_to(ROOT)).encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _system_inputs(folder, dest, tools):
    """The digest of a system's archives' inputs: its ssp/ folder, every FMU in `dest`, the tools."""
    digest = hashlib.sha256(f"{tools}:{folder.name}".encode())
    for path in sorted(p for p in folder.rglob("*") if p.is_file()) + sorted(Path(dest).glob("*.fmu")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()


def _read_manifest(dest):
    try:
        manifest = json.loads((Path(dest) / MANIFEST).read_text())
    except (OSError, ValueError):
        return {}
    return manifest if isinstance(manifest, dict) else {}


def _unchanged(manifest, outputs, inputs, dest):
    """Whether every output exists as the manifest recorded it, from these inputs."""
    for output in outputs:
        entry = manifest.get(str(Path(output).relative_to(dest)))
        if not (isinstance(entry, dict) and entry.get("inputs") == inputs and output.is_file()
                and hashlib.sha256(output.read_bytes()).hexdigest() == entry.get("sha256")):
            return False
    return True


def _record(manifest, outputs, inputs, dest):
    for output in outputs:
        key = str(Path(output).relative_to(dest))
        manifest[key] = {"inputs": inputs, "sha256": hashlib.sha256(Path(output).read_bytes()).hexdigest()}


STANDALONE_FOLDER = "standalone"   # fmus/standalone/<Name>.fmu: `fmurig build --standalone`


def build_all(dest=Path("fmus"), names=None, log=print, force=False, standalone=False):
    """Build the catalogue (or the FMUs named) into `dest` and, for a full build, pack
    every system under ssp/ into `dest/<system>.ssp` (and `dest/single-rate/`); an output
    whose inputs (`_fmu_inputs`, `_system_inputs`) are those it was made from, and whose
    bytes are those written then, is kept (`force`: everything is made again). Returns the
    paths written or kept."""
    from fmurig.master.files import replace_atomically

    dest = Path(dest)
    if dest.exists() and not dest.is_dir():
        raise BuildError(f"--dest {dest}: is a file, not a folder")
    wanted = [(m, c) for m, c in CATALOGUE if names is None or c in names]
    unknown = set(names or ()) - {c for _, c in CATALOGUE}
    if unknown:
        raise BuildError(f"no FMU named {', '.join(sorted(unknown))} in the catalogue")
    tools = _tools_digest()
    manifest = {} if force else _read_manifest(dest)
    built = []
    for module, class_name in wanted:
        inputs, target = _fmu_inputs(module, class_name, tools), dest / f"{class_name}.fmu"
        outputs = [target, dest / FMI3_FOLDER / target.name]
        if _unchanged(manifest, outputs, inputs, dest):
            log(f"unchanged {target}")
        else:
            build_fmu(module, class_name, dest)
            _record(manifest, outputs, inputs, dest)
            log(f"built {target} and {outputs[1]}")
        built.append(target)
        if standalone:
            alone = dest / STANDALONE_FOLDER / target.name
            if _unchanged(manifest, [alone], inputs, dest):
                log(f"unchanged {alone}")
            else:
                build_fmu(module, class_name, alone.parent, standalone=True)
                _record(manifest, [alone], inputs, dest)
                log(f"built {alone}")
    if names is None:
        from fmurig.toolchain.pack import SINGLE_RATE, pack_system
        from fmurig.master.ssp import SSD_NAME

        for folder in sorted(p.parent for p in (PACKAGE / "systems").glob(f"*/{SSD_NAME}")):
            outputs = [dest / f"{folder.name}.ssp", dest / SINGLE_RATE / f"{folder.name}.ssp"]
            inputs = _system_inputs(folder, dest, tools)
            if _unchanged(manifest, outputs, inputs, dest):
                log(f"unchanged {outputs[0]}")
            else:
                outputs = pack_system(folder, dest, *outputs)
                _record(manifest, outputs, inputs, dest)
                for path in outputs:
                    log(f"packed {path}")
            built.append(outputs[0])
    dest.mkdir(parents=True, exist_ok=True)
    replace_atomically(dest / MANIFEST, json.dumps(manifest, indent=1, sort_keys=True) + "\n")
    return built
