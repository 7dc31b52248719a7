"""Simulated plants and data generators of the paper's experiments.

Five plants, each with vectorised kinematics (every function broadcasts over
leading axes of ``q`` of shape (..., n_joints)) and a generator returning a
:class:`~sklearn.utils.Bunch` with the observations and the ground truth:

- :class:`ToySystem` and :func:`make_toy`: a point in the plane under 1-D
  linear constraints (paper section IV-A);
- :class:`PlanarArm` and :func:`make_planar_arm`: a planar arm, three links
  by default as in the paper (IV-B), any number from two, with task spaces
  such as ``"xy"``, ``"x_theta"``, ``"y_theta"`` or rows ``S J`` of its
  Jacobian given as matrices;
- :class:`KukaLWR` and :func:`make_kuka_lwr`: the 7-DOF KUKA LWR-III with
  task spaces such as ``"xyz"``, ``"xy_thetax"`` (IV-C);
- :class:`DrawingSurface` and :func:`make_surface_drawing`: a fingertip
  drawing circles on a tilted plane or a sphere, as a motion tracker sees
  it (noisy positions, glitches), constrained by the surface normal
  (after Lin, Howard & Vijayakumar, ICRA 2015);
- :class:`URDFArm` and :func:`make_urdf_arm`: any serial arm given by its
  URDF, with the LWR's task spaces on one of its frames (needs the
  ``robots`` extra, pinocchio).

Notation: ``q`` (``x`` for the toy) the state, of shape (n_samples, d); ``u``
(``dq``) the action; ``r`` the task-space coordinates and ``A = J`` the
task-space rows of the Jacobian, of shape (n_samples, k, d); ``b`` the
task-space command; ``N = I - A^+ A`` the nullspace projector; ``pi`` the
nullspace policy; ``u = ts + ns`` with ``ts = A^+ b`` and ``ns = N pi``.
Angles are in radians.

Every plant offers ``task_spaces`` (valid names), ``task_position(q, space)``
(..., k), ``task_jacobian(q, space)`` (..., k, d), ``forward_kinematics`` and
``jacobian`` (all coordinates), and ``dt`` (its default time step), which is
what :func:`sklearn_nullspace.control.rollout` needs. An unknown task-space
name raises a ``ValueError`` that lists the valid ones.

References
----------
.. [1] C. Towell, M. Howard and S. Vijayakumar, "Learning nullspace
   policies", IEEE/RSJ IROS 2010.
"""

from ._kuka_lwr import (
    LWR_DEFAULT_POSTURE,
    KukaLWR,
    make_kuka_lwr,
    random_task_frames,
)
from ._planar_arm import PlanarArm, make_planar_arm
from ._policies import (
    JointLimitAvoidancePolicy,
    LimitCyclePolicy,
    LinearAttractorPolicy,
    SinusoidalPolicy,
)
from ._surface import CircleDrawingPolicy, DrawingSurface, make_surface_drawing
from ._toy import ToySystem, make_toy
from ._urdf_arm import URDFArm, make_urdf_arm

__all__ = [
    "LWR_DEFAULT_POSTURE",
    "CircleDrawingPolicy",
    "DrawingSurface",
    "JointLimitAvoidancePolicy",
    "KukaLWR",
    "LimitCyclePolicy",
    "LinearAttractorPolicy",
    "PlanarArm",
    "SinusoidalPolicy",
    "ToySystem",
    "URDFArm",
    "make_kuka_lwr",
    "make_planar_arm",
    "make_surface_drawing",
    "make_toy",
    "make_urdf_arm",
    "random_task_frames",
]
