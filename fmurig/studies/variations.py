"""What a sweep varies, and study files.

A variation is `TARGETS=SPEC`: TARGETS one or more `component.variable` (a parameter or
input start value) or `component@step` (the component's communication step),
comma-separated, all taking the same value; SPEC a list (`[36, 64, 128]` or `36,64,128`), a
range (`START:STOP:STEP`, STOP included, or `linspace(START, STOP, N)`) or a distribution
(`uniform(LOW, HIGH)`, `normal(MEAN, SD)`). Lists and ranges span a grid (their cartesian
product, in the order given); each grid point is run `samples` times; run i =
point·samples + sample. Run i's seed is derived from the sweep seed and i alone
(`numpy.random.SeedSequence([seed, i])`); it draws the distribution values and the `seed`
parameter of every noisy component (component k gets `SeedSequence([run seed, k])`), so a
sweep is reproducible bit for bit. A sweep has at most `MAX_RUNS` runs.
"""
import itertools
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fmurig.master import InputError, xsd_double

MAX_RUNS = 1_000_000
_NUMBER = r"\s*([-+]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?)\s*"
_CALL = re.compile(r"^\s*(uniform|normal|linspace)\s*\((.*)\)\s*$")
_RANGE = re.compile(rf"^{_NUMBER}:{_NUMBER}:{_NUMBER}$")
_TARGET = re.compile(r"^[A-Za-z_][\w.-]*(\.[A-Za-z_][\w\[\].]*|@step)$")


def _number(text):
    """An xs:double or xs:int text (as parameter values are read), ValueError otherwise."""
    value = xsd_double(text)
    if value is None:
        raise ValueError(f"'{text.strip()}' is not a finite number")
    return int(text) if re.fullmatch(r"\s*[-+]?[0-9]+\s*", text) else value


@dataclass(frozen=True)
class Variation:
    """TARGETS=SPEC: `values` for a list or range, else `distribution` and its parameters."""

    text: str
    targets: tuple
    values: tuple = ()
    distribution: str = None
    parameters: tuple = ()

    @property
    def is_grid(self):
        return self.distribution is None

    def draw(self, rng):
        a, b = self.parameters
        return float(rng.uniform(a, b) if self.distribution == "uniform" else rng.normal(a, b))


def parse_variation(text):
    targets_text, eq, spec = text.partition("=")
    targets = tuple(t.strip() for t in targets_text.split(",") if t.strip())
    if not eq or not targets or not spec.strip():
        raise InputError(f"--vary '{text}': expected TARGET[,TARGET...]=SPEC")
    for target in targets:
        if not _TARGET.match(target):
            raise InputError(f"--vary '{text}': '{target}' is not component.variable or component@step")
    spec = spec.strip()
    try:
        call = _CALL.match(spec)
        if call:
            name, args = call.group(1), call.group(2).split(",")
            if any(not a.strip() for a in args):
                raise ValueError(f"{name}({call.group(2)}) has an empty argument: write {name}("
                                 + ("START, STOP, N" if name == "linspace" else "LOW, HIGH" if name == "uniform"
                                    else "MEAN, SD") + ")")
            numbers = [float(_number(a)) for a in args]
            if not all(map(math.isfinite, numbers)):
                raise ValueError(f"{name} needs finite numbers")
            if name == "linspace":
                if len(numbers) != 3:
                    raise ValueError("linspace needs START, STOP, N")
                start, stop, count = numbers
                if count < 1 or not float(count).is_integer():
                    raise ValueError("linspace needs a whole number of points")
                if count > MAX_RUNS:
                    raise ValueError(f"linspace with {count:.0f} points: a sweep has at most {MAX_RUNS} runs")
                return Variation(text, targets, tuple(float(v) for v in np.linspace(start, stop, int(count))))
            if len(numbers) != 2 or (name == "normal" and numbers[1] < 0) or (
                    name == "uniform" and numbers[1] < numbers[0]):
                raise ValueError(f"{name} needs two parameters" + (" with LOW <= HIGH" if name == "uniform"
                                                                    else " with SD >= 0"))
            return Variation(text, targets, distribution=name, parameters=tuple(numbers))
        step = _RANGE.match(spec)
        if step:
            start, stop, increment = (float(g) for g in step.groups())
            if not all(map(math.isfinite, (start, stop, increment))):
                raise ValueError("a range needs finite numbers")
            if increment <= 0 or stop < start:
                raise ValueError("a range needs STEP > 0 and STOP >= START")
            count = math.floor((stop - start) / increment + 1e-9) + 1
            if count > MAX_RUNS:
                raise ValueError(f"the range has {count} values: a sweep has at most {MAX_RUNS} runs")
            integral = all(re.fullmatch(r"[-+]?\d+", g.strip()) for g in step.groups())
            values = [start + k * increment for k in range(count)]
            return Variation(text, targets, tuple(int(round(v)) if integral else round(v, 12) for v in values))
        listed = spec.strip()
        if listed.startswith("[") != listed.endswith("]"):
            raise ValueError("a list must be written [a, b, ...]")
        items = listed.strip("[]").split(",")
        if not listed.strip("[] "):
            raise ValueError("an empty list")
        if any(not item.strip() for item in items):
            raise ValueError("an empty item in the list")
        values = tuple(_number(item) for item in items)
        if not all(map(math.isfinite, values)):
            raise ValueError("the values must be finite numbers")
        return Variation(text, targets, values)
    except (ValueError, OverflowError) as exc:   # overflow: a range too long to count
        raise InputError(f"--vary '{text}': {exc}") from None


@dataclass(frozen=True)
class RunSpec:
    index: int
    seed: int
    values: dict          # target → value
    overrides: dict       # 'comp.var' → value
    step_sizes: dict      # 'comp' → seconds


def run_seed(sweep_seed, index):
    return int(np.random.SeedSequence([sweep_seed, index]).generate_state(1)[0])


def _plain(value):
    """A Python value of a sweep's value (numpy scalars become float, int or bool)."""
    return value.item() if isinstance(value, np.generic) else value


def run_specs(variations, samples, sweep_seed, seeded_components):
    """Every run of the sweep, in order. `seeded_components`: names of the components with
    a `seed` parameter, in system order."""
    if not isinstance(samples, int) or isinstance(samples, bool) or samples < 1:
        raise InputError(f"--samples {samples!r}: must be a whole number, at least 1")
    grid = [v for v in variations if v.is_grid]
    drawn = [v for v in variations if not v.is_grid]
    count = samples * math.prod(len(v.values) for v in grid)
    if count > MAX_RUNS:
        raise InputError(f"the sweep would have {count} runs (at most {MAX_RUNS})")
    specs = []
    for point_index, point in enumerate(itertools.product(*[v.values for v in grid])):
        for sample in range(samples):
            index = point_index * samples + sample
            seed = run_seed(sweep_seed, index)
            rng = np.random.Generator(np.random.PCG64(seed))
            values = {}
            for variation, value in zip(grid, point):
                values.update({t: value for t in variation.targets})
            for variation in drawn:
                value = variation.draw(rng)
                values.update({t: value for t in variation.targets})
            overrides = {t: _plain(v) for t, v in values.items() if "@" not in t}
            steps = {t.split("@")[0]: _plain(v) for t, v in values.items() if "@" in t}
            explicit = {t.split(".")[0] for t in values if t.endswith(".seed")}
            for k, component in enumerate(seeded_components):
                if component not in explicit:
                    component_seed = int(np.random.SeedSequence([seed, k]).generate_state(1)[0] >> 1)
                    overrides[f"{component}.seed"] = component_seed
            specs.append(RunSpec(index, seed, values, overrides, steps))
    return specs


def shipped_study(name):
    """The path of a study shipped with fmurig (fmurig/systems/studies/NAME.toml, installed with the
    package), or None."""
    from importlib.resources import files

    folder = Path(str(files("fmurig.systems") / "studies"))
    candidate = folder / f"{Path(name).stem}.toml"
    return candidate if "/" not in str(name) and candidate.is_file() else None


def load_study(path):
    """A study file (TOML): system, parameter_set, vary {TARGETS: SPEC}, samples, seed,
    metrics, stop_time, from_checkpoint. `path` may also name a shipped study (`quadrotor_inertia_pid`)."""
    import tomllib

    if not Path(path).exists() and shipped_study(path) is not None:
        path = shipped_study(path)
    try:
        study = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:   # TOMLDecodeError and UnicodeDecodeError are ValueErrors
        raise InputError(f"study {path}: {exc}") from None
    known = {"system": str, "parameter_set": str, "vary": dict, "samples": int, "seed": int,
             "metrics": list, "stop_time": (int, float), "description": str, "from_checkpoint": str}
    unknown = set(study) - set(known)
    if unknown or "system" not in study:
        raise InputError(f"study {path}: needs 'system'" + (f"; unknown keys {', '.join(sorted(unknown))}"
                                                             if unknown else ""))
    for key, value in study.items():
        if not isinstance(value, known[key]) or isinstance(value, bool):
            raise InputError(f"study {path}: '{key}' must be {_kind(known[key])}, not {value!r}")
    if not all(isinstance(k, str) and isinstance(v, str) for k, v in study.get("vary", {}).items()):
        raise InputError(f"study {path}: every 'vary' entry must be \"TARGETS\" = \"SPEC\" (strings)")
    if not all(isinstance(m, str) for m in study.get("metrics", [])):
        raise InputError(f"study {path}: 'metrics' must be a list of strings")
    study["vary"] = [f"{targets}={spec}" for targets, spec in study.get("vary", {}).items()]
    return study


def _kind(types):
    names = {str: "a string", dict: "a table", int: "an integer", list: "a list", float: "a number"}
    return " or ".join(names[t] for t in (types if isinstance(types, tuple) else (types,)))
