"""fmurig's Python API (docs/api.md): the command line's jobs as typed functions.

`simulate` runs a system and returns its tables in memory (a `Result`), writing files only
where `output` says; `load` reads a results folder back; `sweep` and `compare` run the
studies. Each is the function its command (`fmurig run`, `sweep`, `compare`) calls."""
from __future__ import annotations

import os
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal, Union

if TYPE_CHECKING:
    from fmurig.master.result import Result
    from fmurig.studies.frequency_response import FrequencyResponse

PathLike = Union[str, "os.PathLike[str]"]
Value = Union[float, int, bool, str]
Algorithm = Literal["feedthrough", "jacobi"]   # the master core's algorithms (docs/master_timing.md)
TableFormat = Literal["csv", "parquet"]


def simulate(system: PathLike, *, parameter_set: PathLike | None = None, stop_time: float | None = None,
             start_values: Mapping[str, Value] | None = None, step_sizes: Mapping[str, float] | None = None,
             algorithm: Algorithm = "feedthrough", record: Sequence[str] = (), output: PathLike | None = None,
             format: TableFormat = "csv", overwrite: bool = False, checkpoint_at: Sequence[float] = (),
             resume: PathLike | None = None, progress: Callable[[int, int], None] | None = None,
             input_file: PathLike | None = None, interpolation: Literal["linear", "hold"] = "linear") -> Result:
    """Run `system` — a built system's name (`fmurig list`), an `.ssp` archive or an
    unpacked folder — and return its `Result`: `result["PanTilt"]["alpha"]` is a numpy
    array, `result.units["PanTilt"]["alpha"]` its unit, `result.metadata` the run's facts.

    `parameter_set`: one of the system's sets or an `.ssv` file; `start_values` maps
    'COMPONENT.VARIABLE' to a start value; `step_sizes` a component to its communication
    step [s]; `record`: variables to record besides the outputs ('COMPONENT.VARIABLE').
    With `output` the tables and run.json are written there as the run goes (refused if
    the folder holds results, unless `overwrite`), as `fmurig run` writes them; without it
    nothing is written. `checkpoint_at` (needs `output`) saves the system at those times;
    `resume` continues from a checkpoint file (`system` may then be None). `progress` is
    called with (ticks done, ticks in all). `input_file`: a CSV table driving open inputs
    (a `time` column, one column per 'COMPONENT.VARIABLE'), `linear`ly interpolated or held.

    Raises `fmurig.InputError` for bad input (nothing run), `fmurig.RunFailure` when the
    run stops early (its `result` holds what was recorded) and `fmurig.RunInterrupted`
    on SIGINT/SIGTERM."""
    from fmurig import master

    return master.run(system, parameter_set=parameter_set, stop_time=stop_time, overrides=start_values,
                      algorithm=algorithm, output=output, format=format, record=record, progress=progress,
                      step_sizes=step_sizes, checkpoint_at=checkpoint_at, resume=resume, overwrite=overwrite,
                      input_file=input_file, interpolation=interpolation)


def load(folder: PathLike) -> Result:
    """The `Result` a run left in `folder` (its tables read when first used)."""
    from fmurig.master.result import Result

    return Result.load(folder)


def sweep(system: PathLike, *, parameter_set: PathLike | None = None, variations: Sequence[str] = (),
          samples: int = 1, seed: int = 0, metrics: Sequence[str] | None = None, stop_time: float | None = None,
          output: PathLike | None = None, traces: bool = False, from_checkpoint: PathLike | None = None,
          scheduler: str | None = None, workers: int | None = None) -> Path:
    """Run a sweep (`fmurig sweep`, docs/README.md "Sweeps") and return the path of its
    Parquet table, one row per run. `variations` are texts as `--vary` takes them
    ('COMP.VAR=a:b:n', 'COMP.VAR=normal(mu,sigma)', …); `scheduler` a Dask scheduler
    address, or None for the processes of this machine."""
    from fmurig.studies.sweep import Sweep

    run = Sweep(system, parameter_set=parameter_set, variations=variations, samples=samples, seed=seed,
                metrics=metrics, stop_time=stop_time, output=output, traces=traces, from_checkpoint=from_checkpoint)
    return Path(run.run(scheduler, workers, log=lambda *_: None))


def compare(parameter_set: str = "ship", *, stop_time: float | None = None, output: PathLike | None = None,
            systems: Sequence[str] | None = None, algorithm: Algorithm = "feedthrough", latency: float = 0.0,
            start_values: Mapping[str, Value] | None = None) -> tuple[dict[str, dict[str, Any]], Path, Path]:
    """The pan-tilt architectures under one condition (`fmurig compare`): returns
    ({system: metrics}, table path, figure path)."""
    from fmurig.studies.compare import compare as run_comparison

    metrics, table, figure = run_comparison(parameter_set, stop_time, output, systems, log=lambda *_: None,
                                            algorithm=algorithm, latency=latency, overrides=start_values)
    return metrics, Path(table), Path(figure)


def frequency_response(system: PathLike, *, input: str | None = None, output: str | None = None,
                       open_loop: str | None = None, frequencies: Sequence[float | str], amplitude: float | None = None,
                       at: float | None = None, periods: int = 4, settle: float = 2.0,
                       parameter_set: PathLike | None = None, start_values: Mapping[str, Value] | None = None,
                       step_sizes: Mapping[str, float] | None = None, algorithm: Algorithm = "feedthrough",
                       check_linearity: bool = False, folder: PathLike | None = None, overwrite: bool = False,
                       workers: int | None = None, scheduler: str | None = None) -> FrequencyResponse:
    """The frequency response of a path (`input` → `output`) or the loop gain at a connection
    (`open_loop="FROM=TO"`), by simulation from the state at `at` (`fmurig frequency-response`,
    docs/frequency_response.md). `frequencies` in Hz (or 'START:STOP:N' texts). Returns a
    `FrequencyResponse`: `.rows` (frequency, magnitude, phase [deg], real, imag, and the
    checks distortion, transient, linearity), `.response` (complex), `.margins` for a loop
    (gain_margin, gain_margin_db, phase_margin [deg], delay_margin [s], their crossover
    frequencies [Hz]); written to `folder` if given."""
    from fmurig.studies.frequency_response import frequency_response as measure

    return measure(system, input=input, output=output, open_loop=open_loop, frequencies=frequencies,
                   amplitude=amplitude, at=at, periods=periods, settle=settle, parameter_set=parameter_set,
                   start_values=start_values, step_sizes=step_sizes, algorithm=algorithm,
                   check_linearity=check_linearity, folder=folder, overwrite=overwrite, workers=workers,
                   scheduler=scheduler, log=lambda *_: None)
