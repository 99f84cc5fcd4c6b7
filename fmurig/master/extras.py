"""Optional dependencies: the core install runs, exports and validates FMUs; sweeps, Parquet
tables, plots and the peer masters come with pip extras (README "Install")."""
import importlib
import importlib.util

from fmurig.master.errors import InputError

# module: (extra, what needs it)
EXTRAS = {
    "pyarrow": ("parquet", "Parquet tables"),
    "dask": ("sweep", "sweeps"), "distributed": ("sweep", "sweeps"),
    "matplotlib": ("plots", "plots"), "scipy": ("plots", "the reproduced figures' step responses"),
    "libcosimpy": ("peers", "libcosim"), "control": ("control", "stability margins"),
}


class MissingExtra(InputError):
    """A command needs an optional dependency that is not installed (exit 2, one line)."""


def require(module, purpose=None):
    """`importlib.import_module(module)`, or MissingExtra naming the extra that installs it."""
    try:
        return importlib.import_module(module)
    except ImportError:
        top = module.split(".")[0]
        extra, needs = EXTRAS.get(top, (None, top))
        hint = f"pip install 'fmurig[{extra}]'" if extra else f"pip install {top}"
        raise MissingExtra(f"{purpose or needs} need{'' if (purpose or needs).endswith('s') else 's'} {top}, "
                           f"which is not installed: {hint}") from None


def available(module):
    """Whether `module` can be imported (without importing it)."""
    try:
        return importlib.util.find_spec(module) is not None
    except ImportError:   # a finder that refuses the name
        return False
