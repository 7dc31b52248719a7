"""Reproductions of the paper's experiments, one module per plant.

Each module offers ``run(n_trials=..., n_jobs=..., out=..., ...)`` that runs
the experiment, writes CSV, markdown and PNG files into ``out`` and returns
the paths written. :data:`EXPERIMENTS` maps the names accepted by
``python -m sklearn_nullspace reproduce NAME`` to these functions:
:mod:`.toy` (section IV-A), :mod:`.planar` (section IV-B) and :mod:`.kuka`
(section IV-C).

The modules import matplotlib only inside their plotting functions, so the
package does not need it.
"""

import importlib

__all__ = ["EXPERIMENTS", "kuka", "planar", "toy"]

_MODULES = ("toy", "planar", "kuka")  # the order of the paper and the CLI


def _runner(name):
    """The ``run`` of module ``name``, imported when first called."""

    def run(**kwargs):
        return importlib.import_module(f"{__name__}.{name}").run(**kwargs)

    run.__name__ = run.__qualname__ = f"run_{name}"
    run.__doc__ = f"Call :func:`sklearn_nullspace.experiments.{name}.run`."
    return run


def __getattr__(name):
    # The modules are imported on first use, not here: ``python -m
    # sklearn_nullspace.experiments.kuka`` would otherwise find the module
    # already imported by this package and run a second copy (runpy warns).
    if name in _MODULES:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


#: Name -> ``run`` function of each reproducible experiment.
EXPERIMENTS = {name: _runner(name) for name in _MODULES}
