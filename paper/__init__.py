"""The reproduction of Towell, Howard & Vijayakumar, IROS 2010 (research code).

Run from the repository's root: ``python -m paper reproduce toy|planar|kuka``
(and ``python -m paper kuka RUN`` for the KUKA development runs); see
``paper/README.md`` for the results and what each run writes.

One module per plant: :mod:`paper.toy` (section IV-A, Tables I-II, Fig. 4),
:mod:`paper.planar` (IV-B, Tables III-V, Fig. 5) and :mod:`paper.kuka`
(IV-C, Tables VI-VII). Each offers ``run(n_trials=..., n_jobs=..., out=...)``,
which runs the experiment, writes CSV, markdown and PNG files into ``out``
(default ``paper/results``) and returns the paths written. The modules use
the public API of :mod:`sklearn_nullspace` only, and import matplotlib only
inside their plotting functions.
"""

import importlib

__all__ = ["EXPERIMENTS"]

_MODULES = ("toy", "planar", "kuka")  # the order of the paper and the CLI


def _runner(name):
    """The ``run`` of module ``name``, imported when first called."""

    def run(**kwargs):
        return importlib.import_module(f"{__name__}.{name}").run(**kwargs)

    run.__name__ = run.__qualname__ = f"run_{name}"
    run.__doc__ = f"Call :func:`paper.{name}.run`."
    return run


#: Name -> ``run`` function of each reproducible experiment.
EXPERIMENTS = {name: _runner(name) for name in _MODULES}
