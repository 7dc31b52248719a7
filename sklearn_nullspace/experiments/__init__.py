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

from sklearn_nullspace.experiments import kuka, planar, toy

__all__ = ["EXPERIMENTS", "kuka", "planar", "toy"]

#: Name -> ``run`` function of each reproducible experiment.
EXPERIMENTS = {"toy": toy.run, "planar": planar.run, "kuka": kuka.run}
