"""One sweep member, run where a Dask worker (or the serial scheduler) runs it: the archive
and the checkpoint arrive as bytes and are cached in a folder private to the user, used only
when their SHA-256 is the one the sweep computed (fmurig.studies.sweep)."""
import hashlib
import os
import shutil
import stat
import tempfile
from pathlib import Path

from fmurig.master import InputError, RunFailure, RunInterrupted, write_new
from fmurig.studies.metrics import MetricSpec


def _private_cache():
    """The worker's cache of archives and checkpoints: a folder of this user's only
    (mode 0700, not a link), so nobody else can plant a file in it."""
    folder = Path(tempfile.gettempdir()) / f"fmurig-sweep-{os.getuid()}"
    try:
        os.mkdir(folder, 0o700)
    except FileExistsError:
        pass
    info = os.lstat(folder)
    if not stat.S_ISDIR(info.st_mode) or info.st_uid != os.getuid() or info.st_mode & 0o077:
        raise RunFailure(f"{folder}: the sweep's cache is not a private folder of this user (a link, another "
                         "owner, or open to others): remove it")
    return folder


def _archive_on_worker(archive, sha256, suffix=".ssp"):
    """The archive (or checkpoint) as a local file: `archive` is its bytes (scattered) or a
    path. A cached copy is used only when its content has the SHA-256 `sha256`."""
    if isinstance(archive, (str, Path)):
        return Path(archive)
    cached = _private_cache() / f"{sha256}{suffix}"
    if cached.is_symlink() or not cached.is_file() or hashlib.sha256(cached.read_bytes()).hexdigest() != sha256:
        if hashlib.sha256(archive).hexdigest() != sha256:
            raise RunFailure(f"the bytes sent for {suffix[1:]} {sha256[:12]}… do not have that SHA-256")
        partial = cached.with_suffix(f".{os.getpid()}.part")
        write_new(partial, archive)
        os.replace(partial, cached)
    return cached


def execute_run(archive, sha256, definition, spec, traces=False, checkpoint=None):
    """Run one sweep member (from `checkpoint`, its bytes or path, if given); returns
    (row, traces {component: parquet bytes} or None)."""
    from fmurig import master

    metrics = [MetricSpec(m) for m in definition["metrics"]]
    row = {"run": spec.index, "seed": spec.seed, "status": "completed", "message": None}
    row.update({target: float(value) for target, value in spec.values.items()})
    for metric in metrics:
        row.update({column: float("nan") for column in metric.columns})
    recorded = None
    workdir = Path(tempfile.mkdtemp(prefix="fmurig_sweep_run_"))
    try:
        path = _archive_on_worker(archive, sha256)
        records = sorted({r for m in metrics for r in m.records})
        try:
            if checkpoint is not None:
                start = definition["from_checkpoint"]
                result = master.run(path, resume=_archive_on_worker(checkpoint, start["sha256"], ".checkpoint"),
                                    stop_time=definition["stop_time"], overrides=spec.overrides,
                                    output=workdir / "run", format="parquet")
            else:
                result = master.run(path, parameter_set=definition["parameter_set"],
                                    stop_time=definition["stop_time"], overrides=spec.overrides,
                                    step_sizes=spec.step_sizes, record=records,
                                    output=workdir / "run", format="parquet")
        except RunInterrupted:
            raise   # not an outcome of the run: the sweep stops and resume runs it again
        except (InputError, RunFailure) as exc:
            row.update(status="failed", message=str(exc))
        else:
            for metric in metrics:
                try:
                    row.update(metric.evaluate(result))
                except (KeyError, ValueError) as exc:
                    row.update(status="failed", message=f"metric '{metric.text}': {exc}")
        if traces:
            recorded = {p.stem: p.read_bytes() for p in sorted((workdir / "run").glob("*.parquet"))}
    except RunInterrupted:
        raise
    except Exception as exc:            # isolate the sweep from anything a run raises
        row.update(status="failed", message=f"{type(exc).__name__}: {exc}")
    finally:
        shutil.rmtree(workdir, ignore_errors=True)
    return row, recorded
