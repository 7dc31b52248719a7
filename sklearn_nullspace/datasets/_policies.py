"""The true nullspace policies ``pi(x)`` of the simulated plants.

Each policy is a small picklable callable: ``policy(X)`` (or, like a fitted
estimator, ``policy.predict(X)``) maps states of shape (n_samples, d) -- or
any (..., d) -- to unconstrained actions of the same shape.

References
----------
.. [1] C. Towell, M. Howard and S. Vijayakumar, "Learning nullspace
   policies", IROS 2010, section IV.
"""

import numpy as np

from ._base import _check_scalar, _check_vector


class _Policy:
    n_features = None

    def _check_X(self, X):
        X = np.asarray(X, dtype=np.float64)
        if X.ndim == 0 or (
            self.n_features is not None and X.shape[-1] != self.n_features
        ):
            raise ValueError(
                f"{type(self).__name__} expects states of shape (..., "
                f"{self.n_features}), got shape {X.shape}."
            )
        return X

    def predict(self, X):
        """Return ``pi(X)``; the same as calling the policy."""
        return self(X)

    def __repr__(self):
        args = ", ".join(f"{k}={v!r}" for k, v in self._repr_args().items())
        return f"{type(self).__name__}({args})"


class LinearAttractorPolicy(_Policy):
    """Linear attractor ``pi(x) = beta (x0 - x)`` (paper eq. 14).

    Parameters
    ----------
    attractor : array-like of shape (d,)
        The attractor point ``x0`` (radians for the arms).
    beta : float, default=0.1
        Gain, per unit time.

    Examples
    --------
    >>> from sklearn_nullspace.datasets import LinearAttractorPolicy
    >>> LinearAttractorPolicy([0.0, 0.0], beta=0.1)([[1.0, -2.0]])
    array([[-0.1,  0.2]])
    """

    def __init__(self, attractor, beta=0.1):
        self.attractor = _check_vector(attractor, "attractor")
        self.beta = _check_scalar(beta, "beta")
        self.n_features = self.attractor.shape[0]

    def __call__(self, X):
        return self.beta * (self.attractor - self._check_X(X))

    def _repr_args(self):
        return {"attractor": self.attractor.tolist(), "beta": self.beta}


class SinusoidalPolicy(_Policy):
    """Gradient of ``phi(x) = -beta sin(x1) cos(x2)`` in the plane.

    ``pi(x) = beta (-cos x1 cos x2, sin x1 sin x2)`` (paper section IV-A).

    Parameters
    ----------
    beta : float, default=0.1
        Amplitude of the potential.
    """

    n_features = 2

    def __init__(self, beta=0.1):
        self.beta = _check_scalar(beta, "beta")

    def __call__(self, X):
        X = self._check_X(X)
        x1, x2 = X[..., 0], X[..., 1]
        return self.beta * np.stack(
            [-np.cos(x1) * np.cos(x2), np.sin(x1) * np.sin(x2)], axis=-1
        )

    def _repr_args(self):
        return {"beta": self.beta}


class LimitCyclePolicy(_Policy):
    """Limit cycle ``rdot = r (rho2 - r^2)``, ``thetadot = omega`` in the plane.

    The polar coordinates are scaled, ``x = scale * r (cos theta, sin theta)``,
    and the vector field is multiplied by ``beta``::

        pi(x) = beta * [(rho2 - |x|^2 / scale^2) x + omega (-x2, x1)]

    so the cycle is the circle ``|x| = scale * sqrt(rho2)`` travelled at
    angular speed ``beta * omega`` per unit time.

    Parameters
    ----------
    rho2 : float, default=2.0
        Squared radius of the cycle in the scaled coordinates.
    omega : float, default=-2.0
        Angular velocity (radians per unit of the cycle's own time).
    scale : float, default=1.0
        Position scale; the cycle has radius ``scale * sqrt(rho2)``.
    beta : float, default=0.1
        Speed factor: one time unit of the data is ``beta`` time units of the
        cycle's ODE.

    Notes
    -----
    The paper uses ``x = 0.01 r (cos theta, sin theta)`` and no speed factor.
    With the toy's data range [-2, 2]^2 and Euler steps of ``dt = 1`` that
    cycle is far smaller than the data and its field far too fast to
    integrate (at ``|x| = 2`` the radial speed would be about 8 x 10^4). The
    defaults here put the cycle at radius ``sqrt(2) = 1.41`` inside the data
    range, give a speed of ``0.28`` on the cycle (the linear attractor's
    speed at the same radius is ``0.14``, the sinusoid's at most ``0.1``),
    and keep the Euler step stable: the radial map
    ``r -> r + beta r (rho2 - r^2)`` contracts onto the cycle with factor
    ``1 - 2 beta rho2 = 0.6`` per step.
    """

    n_features = 2

    def __init__(self, rho2=2.0, omega=-2.0, scale=1.0, beta=0.1):
        self.rho2 = _check_scalar(rho2, "rho2", low=0.0, strict=True)
        self.omega = _check_scalar(omega, "omega")
        self.scale = _check_scalar(scale, "scale", low=0.0, strict=True)
        self.beta = _check_scalar(beta, "beta")

    def __call__(self, X):
        X = self._check_X(X)
        radial = self.rho2 - np.sum(X**2, axis=-1, keepdims=True) / self.scale**2
        rotation = np.stack([-X[..., 1], X[..., 0]], axis=-1)
        return self.beta * (radial * X + self.omega * rotation)

    def _repr_args(self):
        return {
            "rho2": self.rho2,
            "omega": self.omega,
            "scale": self.scale,
            "beta": self.beta,
        }


class JointLimitAvoidancePolicy(_Policy):
    """Gradient descent ``pi(q) = -alpha grad Phi`` on ``Phi = sum_i |q_i|^p``.

    ``pi_i(q) = -alpha p |q_i|^(p - 1) sign(q_i)`` (paper section IV-C): it
    pulls every joint towards zero, harder far from zero for larger ``p``.

    Parameters
    ----------
    p : float, default=2.0
        Exponent, > 1 (the paper uses 2.0, 1.8 and 1.5).
    alpha : float, default=0.005
        Step size of the gradient descent, per unit time.
    """

    def __init__(self, p=2.0, alpha=0.005):
        self.p = _check_scalar(p, "p", low=1.0, strict=True)
        self.alpha = _check_scalar(alpha, "alpha")

    def potential(self, X):
        """``Phi(q) = sum_i |q_i|^p``, of shape (...)."""
        return np.sum(np.abs(self._check_X(X)) ** self.p, axis=-1)

    def __call__(self, X):
        X = self._check_X(X)
        return -self.alpha * self.p * np.abs(X) ** (self.p - 1) * np.sign(X)

    def _repr_args(self):
        return {"p": self.p, "alpha": self.alpha}
