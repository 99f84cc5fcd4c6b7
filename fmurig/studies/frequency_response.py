"""`fmurig frequency-response`: the frequency response of a path through a co-simulated
system, and for a loop its stability margins, estimated by simulation (docs/frequency_response.md).

Stepped sine, from one operating point. The system runs to `at` once and its state is
saved (every component's FMU state and the master's, as a checkpoint holds it); each
frequency f then starts from that state, a sinusoid d(t) = A·sin(2πf(t − at)) is added to
the injected input, and after a settling time the input actually applied v and the
measured output y are each fitted, over a whole number of periods, by

    x(t_k) ≈ c0 + c1·(t_k − t_m) + a·cos ωt_k + b·sin ωt_k,   X = a − j·b    (least squares)

at the samples of the components that take and give them (the constant and the trend
absorb the operating point and a slow drift). H(jω) = Y/V. Three checks per frequency:
`distortion` — the RMS of y's residual over the RMS of its fitted sine (noise, harmonics:
nonlinearity); `transient` — |H over the first half − H over the second half|/|H| (not
settled yet: raise `settle`); with `check_linearity`, `linearity` — |H(A) − H(A/2)|/|H(A)|.

A loop (`open_loop="FROM=TO"`, a connection): d is added at the connection's end, y is
FROM's output, v = y + d is what TO takes, and the loop stays closed (so the operating
point holds); −Y/V is the loop gain L(jω) of a negative-feedback loop broken there.
Margins by python-control's `stability_margins` on the measured points, after measuring
again at the crossovers found; delay margin = phase margin / gain-crossover frequency.
"""
import math
from dataclasses import dataclass, field

from fmurig.master import InputError

TABLE = "frequency_response.csv"
SUMMARY = "frequency_response.json"
COLUMNS = ("frequency", "omega", "magnitude", "magnitude_db", "phase", "real", "imag", "distortion",
           "transient", "linearity")
COLUMN_UNITS = {"frequency": "Hz", "omega": "rad/s", "magnitude_db": "dB", "phase": "deg"}
REFINEMENTS = 4   # rounds of measuring again at a loop's crossovers, until they are measured points
CLOSE = 2e-3      # a crossover this near (relative) a measured frequency counts as measured


@dataclass
class Experiment:
    """What every frequency's run shares (picklable: it travels to Dask workers)."""

    archive: str
    parameter_set: object
    start_values: dict
    step_sizes: dict
    algorithm: str
    injected: str            # 'COMPONENT.VARIABLE' the sinusoid is added to
    measured: str            # 'COMPONENT.VARIABLE' recorded
    loop: bool               # measured = the connection's start, injected its end
    at: float
    amplitude: float
    periods: int
    settle: float
    horizon: float           # s after `at` the longest experiment needs
    check_linearity: bool = False


@dataclass
class FrequencyResponse:
    """Measured points (rows of COLUMNS, by frequency), and for a loop its margins."""

    experiment: Experiment
    rows: list
    units: dict              # input, output: their units
    margins: dict = field(default_factory=dict)
    status: str = "completed"
    figures: list = field(default_factory=list)   # the paths written

    @property
    def response(self):
        return [complex(r["real"], r["imag"]) for r in self.rows]


def frequencies_from(texts):
    """Hz from `--frequencies` texts: numbers, or START:STOP:N (N log-spaced, both included)."""
    found = []
    for text in texts:
        parts = str(text).split(":")
        try:
            if len(parts) == 3:
                start, stop, count = float(parts[0]), float(parts[1]), int(parts[2])
                if not (start > 0 and stop > start and count >= 2):
                    raise ValueError
                found += [start * (stop / start) ** (i / (count - 1)) for i in range(count)]
            elif len(parts) == 1:
                found.append(float(parts[0]))
            else:
                raise ValueError
        except ValueError:
            raise InputError(f"--frequencies '{text}': give frequencies in Hz, or START:STOP:N "
                             "(N ≥ 2 log-spaced from START > 0 to STOP)") from None
    if not found or not all(math.isfinite(f) and f > 0 for f in found):
        raise InputError("--frequencies: give positive, finite frequencies in Hz")
    return sorted(set(found))


def _fit(times, values, omega, middle):
    """The phasor a − j·b of x ≈ c0 + c1·(t − middle) + a·cos ωt + b·sin ωt, and the RMS
    of the residual."""
    import numpy as np

    basis = np.column_stack([np.ones_like(times), times - middle, np.cos(omega * times), np.sin(omega * times)])
    coefficients, *_ = np.linalg.lstsq(basis, values, rcond=None)
    residual = values - basis @ coefficients
    return complex(coefficients[2], -coefficients[3]), float(np.sqrt(np.mean(residual ** 2)))


def _held(times, values, at):
    """The values visible at the times `at` of a table recorded at `times` (held)."""
    import numpy as np

    return values[np.searchsorted(times, at + 1e-9 * (times[1] - times[0] if len(times) > 1 else 1.0),
                                  side="right") - 1]


def _estimate(experiment, rows, sink, frequency, start, window):
    """(H, distortion, transient) from one experiment's tables."""
    import numpy as np

    omega = 2.0 * math.pi * frequency
    measured_component, measured_name = experiment.measured.split(".", 1)
    output = rows[measured_component]
    inputs = rows[sink.name]
    t_in = inputs["time"]
    disturbance = experiment.amplitude * np.sin(omega * (t_in - experiment.at))
    if experiment.loop:
        applied = _held(output["time"], output[measured_name], t_in) + disturbance
    else:
        applied = disturbance   # an open input's start value, and the trend, fall into c0
    halves = []
    for lo, hi in ((start, start + window), (start, start + window / 2), (start + window / 2, start + window)):
        pick_in = (t_in >= lo - 1e-9) & (t_in < hi - 1e-9)
        pick_out = (output["time"] >= lo - 1e-9) & (output["time"] < hi - 1e-9)
        middle = 0.5 * (lo + hi)
        v, _ = _fit(t_in[pick_in], applied[pick_in], omega, middle)
        y, residual = _fit(output["time"][pick_out], output[measured_name][pick_out], omega, middle)
        response = -y / v if experiment.loop else y / v
        halves.append((response, residual / (abs(y) / math.sqrt(2.0)) if y else math.inf))
    (response, distortion), (first, _), (second, _) = halves
    return response, distortion, abs(first - second) / abs(response) if response else math.inf


def _timing(experiment, frequency):
    """(settle start, window, end) of one frequency's experiment, in s after the start time."""
    settle = max(experiment.settle, 1.0 / frequency)
    window = experiment.periods / frequency
    return experiment.at + settle, window, experiment.at + settle + window


def measure(experiment, frequencies, snapshot=None, signals=None, on_row=None):
    """Run the experiments of `frequencies` (Hz) from the operating point — `snapshot` of
    this experiment's plan at `at`, or None to run there first — and return
    (rows, snapshot). `on_row(row)` hears of each row as it is measured."""
    import tempfile

    import numpy as np

    from fmurig.master import InputSignal, Master, MemoryRecorder, build_plan, load_system

    rows = []
    with tempfile.TemporaryDirectory(prefix="fmurig_frequency_") as workdir:
        description = load_system(experiment.archive, workdir)
        injection = InputSignal(experiment.injected, [], [], "hold", added=True,
                                source="--open-loop" if experiment.loop else "--input")
        plan = build_plan(description, experiment.parameter_set, experiment.start_values, experiment.algorithm,
                          experiment.at + experiment.horizon, [experiment.measured], experiment.step_sizes,
                          [injection])
        sink = plan.drives[0].component
        base, start_tick = plan.base_step, round((experiment.at - plan.start_time) / plan.base_step)
        recorder = MemoryRecorder(plan.components)
        with Master(plan, recorder, signals=signals) as session:
            if snapshot is None:
                session.advance(start_tick - 1)
                snapshot = session.snapshot()
            for frequency in frequencies:
                amplitudes = (1.0, 0.5) if experiment.check_linearity else (1.0,)
                found = []
                for scale in amplitudes:
                    session.restore(snapshot)
                    recorder.take()
                    settle_end, window, end = _timing(experiment, frequency)
                    last = min(start_tick + math.ceil((end - experiment.at) / base - 1e-9), plan.total_ticks)
                    ticks = np.arange(start_tick, last + 1)
                    times = plan.start_time + ticks * base
                    omega = 2.0 * math.pi * frequency
                    session.drive(0, times, scale * experiment.amplitude * np.sin(omega * (times - experiment.at)))
                    session.advance(last)
                    scaled = Experiment(**{**experiment.__dict__, "amplitude": scale * experiment.amplitude})
                    found.append(_estimate(scaled, recorder.take(), sink, frequency, settle_end, window))
                (response, distortion, transient) = found[0]
                row = _row(frequency, response, distortion, transient,
                           abs(found[0][0] - found[1][0]) / abs(response) if len(found) > 1 else None)
                rows.append(row)
                if on_row is not None:
                    on_row(row)
    return rows, snapshot


def _unwrapped(rows, loop=False):
    """The rows by frequency, the phase continued from the lowest frequency's principal
    value — for a loop gain the one in (−360°, 0°], where margins are read."""
    ordered = sorted(rows, key=lambda r: r["frequency"])
    if loop and ordered:
        ordered[0]["phase"] = math.degrees(math.atan2(ordered[0]["imag"], ordered[0]["real"]))
        ordered[0]["phase"] -= 360.0 if ordered[0]["phase"] > 0 else 0.0
    for previous, row in zip(ordered, ordered[1:]):
        row["phase"] -= 360.0 * round((row["phase"] - previous["phase"]) / 360.0)
    return ordered


def _row(frequency, response, distortion, transient, linearity):
    magnitude = abs(response)
    return {"frequency": frequency, "omega": 2.0 * math.pi * frequency, "magnitude": magnitude,
            "magnitude_db": 20.0 * math.log10(magnitude) if magnitude else -math.inf,
            "phase": math.degrees(math.atan2(response.imag, response.real)), "real": response.real,
            "imag": response.imag, "distortion": distortion, "transient": transient, "linearity": linearity}


# -- the study: checks, the experiments (here or on Dask), margins, the files -------------
def _experiment(system, input, output, open_loop, frequencies, amplitude, at, periods, settle, parameter_set,
                start_values, step_sizes, algorithm, check_linearity):
    """The checked `Experiment` and the units (input, output) of the measured path."""
    import tempfile

    from fmurig.master import InputSignal, build_plan, load_system, resolve_system

    if (open_loop is None) == (input is None and output is None) or (open_loop is None and not (input and output)):
        raise InputError("frequency-response: give --input COMPONENT.VARIABLE and --output COMPONENT.VARIABLE, "
                         "or --open-loop FROM=TO")
    if open_loop is not None:
        measured, equals, injected = str(open_loop).partition("=")
        if not equals or "." not in measured or "." not in injected:
            raise InputError(f"--open-loop '{open_loop}': give FROM=TO, a connection 'COMP.OUTPUT=COMP.INPUT'")
    else:
        injected, measured = str(input), str(output)
    if open_loop is not None and len(frequencies) < 2:
        raise InputError("--open-loop: give at least two frequencies (the margins are read between measured points)")
    if periods < 2 or settle < 0 or not math.isfinite(settle):
        raise InputError("frequency-response: --periods must be at least 2 (the transient check compares halves) "
                         "and --settle a time ≥ 0 s")
    path = str(resolve_system(system))
    with tempfile.TemporaryDirectory(prefix="fmurig_frequency_") as workdir:
        description = load_system(path, workdir)
        source = "--open-loop" if open_loop is not None else "--input"
        plan = build_plan(description, parameter_set, start_values, algorithm, None, (), step_sizes,
                          [InputSignal(injected, [], [], "hold", added=True, source=source)])
        drive = plan.drives[0]
        by_name = {c.name: c for c in plan.components}
        component, _, name = measured.partition(".")
        if component not in by_name or name not in by_name[component].variables:
            raise InputError(f"{'--open-loop' if open_loop else '--output'} '{measured}': no such component variable")
        variable = by_name[component].variables[name]
        if variable.type != "Real":
            raise InputError(f"--output '{measured}': a Real variable is needed, not {variable.type}")
        if open_loop is not None:
            feeds = [(s.name, s.outputs[p].name) for v, s, p in drive.component.inputs if v is drive.variable]
            if feeds != [(component, name)]:
                raise InputError(f"--open-loop '{open_loop}': no connection from {measured} to {injected}")
        if drive.variable.type != "Real":
            raise InputError(f"{source} '{injected}': a Real input is needed, not {drive.variable.type}")
        at = description.stop_time if at is None else float(at)
        if not (math.isfinite(at) and plan.start_time <= at):
            raise InputError(f"--at {at:g}: not a time after the start {plan.start_time:g} s")
        ticks = (at - plan.start_time) / plan.base_step
        if abs(ticks - round(ticks)) > 1e-9 * max(1.0, ticks) or round(ticks) < 1:
            raise InputError(f"--at {at:g}: not a whole number (≥ 1) of base steps ({plan.base_step:g} s) after the "
                             f"start {plan.start_time:g} s")
        sampled = max(drive.component.step_multiple, by_name[component].step_multiple) * plan.base_step
        nyquist = 0.5 / sampled
        if max(frequencies) >= nyquist:
            raise InputError(f"--frequencies: {max(frequencies):g} Hz is not below the Nyquist frequency "
                             f"{nyquist:g} Hz of the path (sampled every {sampled:g} s)")
        if amplitude is None:
            low, high = drive.variable.min, drive.variable.max
            if low is None or high is None:
                raise InputError(f"--amplitude: '{injected}' declares no range to take 1 % of: give the amplitude "
                                 f"in {drive.variable.unit or 'its unit'}")
            amplitude = 0.01 * (high - low)
        if not (math.isfinite(amplitude) and amplitude > 0):
            raise InputError(f"--amplitude {amplitude:g}: not a positive number")
        lowest = min(frequencies)
        horizon = plan.base_step * math.ceil((max(settle, 1.0 / lowest) + periods / lowest) / plan.base_step + 2)
        units = {"input": drive.variable.unit or "1", "output": variable.unit or "1"}
    experiment = Experiment(path, parameter_set, dict(start_values or {}), dict(step_sizes or {}), algorithm,
                            injected, measured, open_loop is not None, at, float(amplitude), int(periods),
                            float(settle), horizon, check_linearity)
    return experiment, units


def margins(rows):
    """Gain margin (ratio and dB), phase margin (deg), their crossover frequencies (Hz), the
    delay margin (s) and the stability margin of a loop's measured points (python-control)."""
    import control
    import numpy as np

    omega = np.array([r["omega"] for r in rows])
    response = np.array([complex(r["real"], r["imag"]) for r in rows])
    gm, pm, sm, wpc, wgc, wms = (float(x) for x in control.stability_margins(control.frd(response, omega)))

    def hz(w):
        return w / (2.0 * math.pi) if math.isfinite(w) and w > 0 else None

    finite = [math.isfinite(x) for x in (gm, pm)]
    return {"gain_margin": gm if finite[0] else None,
            "gain_margin_db": 20.0 * math.log10(gm) if finite[0] and gm > 0 else None,
            "phase_crossover_frequency": hz(wpc), "phase_margin": pm if finite[1] else None,
            "gain_crossover_frequency": hz(wgc),
            "delay_margin": math.radians(pm) / wgc if finite[1] and pm > 0 and hz(wgc) else None,
            "stability_margin": sm if math.isfinite(sm) else None, "stability_margin_frequency": hz(wms)}


def _on_dask(experiment, frequencies, snapshot, workers, scheduler, signals, on_row):
    """The rows of `frequencies`, each measured on a Dask worker from `snapshot`."""
    from fmurig.studies.sweep import completed_futures, dask_client

    with dask_client(scheduler, workers) as client:
        shared = client.scatter(snapshot, broadcast=True)
        futures = [client.submit(measure, experiment, [f], shared, pure=False) for f in frequencies]
        for future in completed_futures(futures, signals, "frequency response"):
            for row in future.result()[0]:
                on_row(row)


def frequency_response(system, *, input=None, output=None, open_loop=None, frequencies, amplitude=None, at=None,
                       periods=4, settle=2.0, parameter_set=None, start_values=None, step_sizes=None,
                       algorithm="feedthrough", check_linearity=False, folder=None, overwrite=False,
                       workers=None, scheduler=None, log=print):
    """Measure the frequency response (module docstring); returns a `FrequencyResponse`,
    written to `folder` (table, JSON, Bode and, for a loop, Nyquist figures) if given."""
    from fmurig.master import DeferredSignals, RunInterrupted, require
    from fmurig.studies.frequency_report import Writer

    frequencies = frequencies_from(frequencies) if not all(isinstance(f, (int, float)) for f in frequencies) \
        else frequencies_from([repr(float(f)) for f in frequencies])
    experiment, units = _experiment(system, input, output, open_loop, frequencies, amplitude, at, periods, settle,
                                    parameter_set, start_values, step_sizes, algorithm, check_linearity)
    if experiment.loop:
        require("control", "stability margins")
    if folder is not None:
        require("matplotlib", "Bode and Nyquist figures")
    if workers or scheduler:
        require("distributed", "frequency responses on Dask")
    writer = Writer(folder, overwrite, experiment, units) if folder is not None else None
    rows = []

    def on_row(row):
        rows.append(row)
        log(f"{row['frequency']:10.4g} Hz  |H| {row['magnitude']:10.4g}  {row['phase']:8.2f}°")
        if writer is not None:
            writer.rows(rows)

    with DeferredSignals() as signals:
        try:
            if workers or scheduler:
                _, snapshot = measure(experiment, [], signals=signals)
                _on_dask(experiment, frequencies, snapshot, workers, scheduler, signals, on_row)
            else:
                _, snapshot = measure(experiment, frequencies, signals=signals, on_row=on_row)
            result = FrequencyResponse(experiment, _unwrapped(rows, experiment.loop), units)
            for _ in range(REFINEMENTS if experiment.loop else 0):
                result.margins = margins(result.rows)
                measured = [r["frequency"] for r in rows]
                extra = sorted(m for m in (result.margins["gain_crossover_frequency"],
                                           result.margins["phase_crossover_frequency"])
                               if m is not None and all(abs(m - f) > CLOSE * f for f in measured))
                if not extra:
                    break
                measure(experiment, extra, snapshot, signals=signals, on_row=on_row)
                result.rows = _unwrapped(rows, experiment.loop)
            if experiment.loop:
                result.margins = margins(result.rows)
        except RunInterrupted:
            if writer is not None:
                interrupted = FrequencyResponse(experiment, _unwrapped(rows, experiment.loop), units,
                                                status="interrupted")
                writer.finish(interrupted)
            raise
    if writer is not None:
        result.figures = writer.finish(result)
    return result

