"""Kinematics of any serial arm from its URDF, through pinocchio.

Notation: ``q`` of shape (..., d) the joint state (radians for revolute
joints, metres for prismatic ones), ``p`` (..., 3) and ``R`` (..., 3, 3) the
position and rotation of a frame of the arm in the world (the URDF's root
link), ``J`` (..., 6, d) its geometric Jacobian, linear rows first::

    [v ; omega] = J(q) dq,

``v`` the velocity of the frame's origin and ``omega`` its angular velocity.
With ``reference="world"`` both are expressed along the world axes
(pinocchio's ``LOCAL_WORLD_ALIGNED``), the rows a task in world or tilted
task-frame coordinates is made of; with ``reference="local"`` along the
frame's own axes (``LOCAL``), for tasks on a tool's axes.

:class:`FrameJacobian` is the candidate rows of
:class:`~sklearn_nullspace.TaskConstraintEstimator` for a robot given as a
URDF: ``TaskConstraintEstimator(FrameJacobian("arm.urdf", "tool0"))``.
The URDF is read by pinocchio, an optional dependency: ``pip install
"sklearn-nullspace[robots]"``. Importing this module does not need it; making
or calling a :class:`FrameJacobian` does.

Supported are serial chains (each joint's parent the previous joint) of
revolute and prismatic joints, any number of fixed joints between them and
after them. Continuous (unbounded revolute), floating, planar and mimic
joints, and branching trees, raise a ``ValueError``.
"""

import os
import xml.etree.ElementTree as ET

import numpy as np

__all__ = ["FrameJacobian"]

INSTALL_HINT = 'pip install "sklearn-nullspace[robots]"'

_REFERENCES = ("world", "local")

# pinocchio's joint models of the URDF's 1-DOF revolute and prismatic joints
# (axis along x, y or z of the joint frame, or any other axis).
_ONE_DOF = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
}


def _import_pinocchio():
    try:
        import pinocchio
    except ImportError as exc:
        raise ImportError(
            "Reading a URDF needs pinocchio (the 'pin' package), an optional "
            f"dependency of sklearn-nullspace; install it with: {INSTALL_HINT}"
        ) from exc
    return pinocchio


def _read_urdf(urdf):
    """The URDF's XML text and its path (None for an XML string)."""
    if isinstance(urdf, str) and urdf.lstrip().startswith("<"):
        return urdf, None
    if not isinstance(urdf, (str, os.PathLike)):
        raise TypeError(
            "urdf must be the path of a URDF file or a URDF XML string, got "
            f"{type(urdf).__name__}."
        )
    path = os.fspath(urdf)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"URDF file not found: {path!r}.")
    with open(path, encoding="utf-8") as file:
        return file.read(), path


def _urdf_joints(xml):
    """Joint name -> URDF type, and the names of mimic joints, from the XML."""
    try:
        root = ET.fromstring(xml)
    except ET.ParseError as exc:
        raise ValueError(f"The URDF is not valid XML: {exc}.") from exc
    if root.tag != "robot":
        raise ValueError(f"The URDF's root element must be <robot>, got <{root.tag}>.")
    types = {j.get("name"): j.get("type") for j in root.iter("joint")}
    mimic = [j.get("name") for j in root.iter("joint") if j.find("mimic") is not None]
    return types, mimic


def _label(xml, path):
    """How messages and reprs name a URDF: its path, or a summary of its XML."""
    if path is not None:
        return repr(path)
    return f"<URDF XML, {len(xml)} characters>"


class _Model:
    """The pinocchio model of a URDF, checked to be a serial 1-DOF chain."""

    def __init__(self, xml, label):
        pin = _import_pinocchio()  # first: without it, nothing below can be checked
        types, mimic = _urdf_joints(xml)
        if mimic:
            raise ValueError(
                f"The URDF {label} has mimic joints ({', '.join(map(repr, mimic))}); "
                "only independent revolute and prismatic joints are supported."
            )
        try:
            model = pin.buildModelFromXML(xml)
        except (ValueError, RuntimeError) as exc:
            raise ValueError(
                f"pinocchio could not read the URDF {label}: {exc}"
            ) from exc
        names = list(model.names)[1:]  # [0] is pinocchio's "universe"
        if not names:
            raise ValueError(f"The URDF {label} has no movable joint.")
        for i, name in enumerate(names, start=1):
            joint = model.joints[i]
            if joint.shortname() not in _ONE_DOF or joint.nq != 1 or joint.nv != 1:
                kind = types.get(name, joint.shortname())
                raise ValueError(
                    f"Joint {name!r} of the URDF {label} is of type {kind!r} "
                    f"(nq={joint.nq}, nv={joint.nv}); only revolute and prismatic "
                    "joints are supported (no continuous, floating or planar "
                    "joints: joint states must be one coordinate per joint)."
                )
            if model.parents[i] != i - 1:
                raise ValueError(
                    f"The URDF {label} is not a serial chain: joint {name!r} "
                    f"follows {(['the root'] + names)[model.parents[i]]!r}, not "
                    f"{(['the root'] + names)[i - 1]!r}; only serial arms are "
                    "supported."
                )
        self.pin = pin
        self.model = model
        self.joint_names = names
        self.frame_names = list(dict.fromkeys(f.name for f in model.frames))
        self.lower = np.array(model.lowerPositionLimit, dtype=np.float64)
        self.upper = np.array(model.upperPositionLimit, dtype=np.float64)


class FrameJacobian:
    """Geometric Jacobian of a frame of a serial arm described by a URDF.

    A picklable callable: ``FrameJacobian(urdf, frame)(q)`` maps joint states
    of shape (n_samples, d) to the frame's Jacobian rows, of shape
    (n_samples, 6, d), linear rows (m per unit of joint motion) then angular
    rows (rad per unit). Pass it as the candidate rows of
    :class:`~sklearn_nullspace.TaskConstraintEstimator` to learn task
    constraints that are any combination of the frame's velocity coordinates
    (positions, orientations, in any task frame).

    Parameters
    ----------
    urdf : str or path-like
        The path of a URDF file, or the URDF's XML text. Only the kinematic
        tree is read (meshes need not exist).
    frame : str
        A frame of the model: a link's name, or a joint's (see
        :attr:`frame_names`).
    reference : {"world", "local"}, default="world"
        Axes of the rows. ``"world"``: the world's (the root link's) axes at
        the frame's origin (pinocchio's ``LOCAL_WORLD_ALIGNED``), so the
        linear rows are the derivatives of the frame's world position.
        ``"local"``: the frame's own axes (pinocchio's ``LOCAL``).

    Attributes
    ----------
    urdf, frame, reference
        As given.
    n_joints : int
        ``d``, the number of joints (revolute and prismatic).
    joint_names : list of str
        The URDF's joint names, in the order of the state's columns.
    lower_limits, upper_limits : ndarray of shape (d,)
        Joint position limits from the URDF.
    frame_names : list of str
        Every frame of the model (links, joints, fixed joints).

    Raises
    ------
    ImportError
        Without pinocchio: ``pip install "sklearn-nullspace[robots]"``.
    FileNotFoundError
        If ``urdf`` is neither XML nor an existing file.
    ValueError
        For an unknown ``frame`` (the message lists the frames), a bad
        ``reference``, a URDF pinocchio cannot read, or one that is not a
        serial chain of revolute and prismatic joints.

    See Also
    --------
    sklearn_nullspace.datasets.URDFArm : the arm as a plant, for simulated
        demonstrations and rollouts.

    Notes
    -----
    Each state is one call of pinocchio's ``computeFrameJacobian`` (C++);
    ``python benchmarks/bench_kinematics.py`` measures it (about 0.4 s for
    1e5 states of a 7-joint arm). The pinocchio model is built when the
    object is made and again, lazily, after unpickling or copying: a pickle
    holds the URDF's text, not the model, and so loads where the URDF file
    does not exist. Every call uses its own pinocchio ``Data``, so one
    object can serve several threads.

    Examples
    --------
    >>> import os
    >>> import numpy as np
    >>> import pybullet_data
    >>> from sklearn_nullspace.kinematics import FrameJacobian
    >>> urdf = os.path.join(pybullet_data.getDataPath(), "kuka_iiwa/model.urdf")
    >>> jacobian = FrameJacobian(urdf, "lbr_iiwa_link_7")
    >>> jacobian(np.zeros((5, 7))).shape
    (5, 6, 7)
    >>> position, rotation = jacobian.frame_pose(np.zeros(7))
    >>> position.round(4)
    array([0.   , 0.   , 1.261])
    """

    def __init__(self, urdf, frame, reference="world"):
        self.urdf = urdf
        self.frame = frame
        self.reference = reference
        if reference not in _REFERENCES:
            raise ValueError(
                f"reference must be 'world' or 'local', got {reference!r}."
            )
        if not isinstance(frame, str):
            raise ValueError(f"frame must be a frame's name (str), got {frame!r}.")
        self._xml, self._path = _read_urdf(urdf)
        self._cache = None
        self._built()  # check the model and the frame now, not at the first call

    # ------------------------------------------------------------ the model
    def _built(self):
        if self._cache is None:
            label = _label(self._xml, self._path)
            model = _Model(self._xml, label)
            if not model.model.existFrame(self.frame):
                raise ValueError(
                    f"Unknown frame {self.frame!r} in the URDF {label}; the "
                    "frames are: " + ", ".join(map(repr, model.frame_names)) + "."
                )
            pin = model.pin
            reference = {
                "world": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
                "local": pin.ReferenceFrame.LOCAL,
            }[self.reference]
            self._cache = (model, model.model.getFrameId(self.frame), reference)
        return self._cache

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_cache"] = None  # the pinocchio model is rebuilt from _xml
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)

    @property
    def n_joints(self):
        return len(self._built()[0].joint_names)

    @property
    def joint_names(self):
        return list(self._built()[0].joint_names)

    @property
    def lower_limits(self):
        return self._built()[0].lower.copy()

    @property
    def upper_limits(self):
        return self._built()[0].upper.copy()

    @property
    def frame_names(self):
        return list(self._built()[0].frame_names)

    def _check_states(self, q):
        d = self.n_joints
        try:
            q = np.asarray(q, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"joint states must be numbers, got {q!r}.") from exc
        if q.ndim == 0 or q.shape[-1] != d:
            raise ValueError(
                f"joint states must be of shape (n_samples, {d}): the URDF has "
                f"{d} joints ({', '.join(self.joint_names)}), got shape {q.shape}."
            )
        if not np.all(np.isfinite(q)):
            raise ValueError("joint states contain NaN or infinity.")
        return np.ascontiguousarray(q.reshape(-1, d)), q.shape[:-1]

    # ------------------------------------------------------------ kinematics
    def __call__(self, q):
        """The frame's geometric Jacobian.

        Parameters
        ----------
        q : array-like of shape (n_samples, d) or (..., d)
            Joint states.

        Returns
        -------
        J : ndarray of shape (n_samples, 6, d) or (..., 6, d)
            Linear rows, then angular rows, along the axes of ``reference``.
        """
        model, frame_id, reference = self._built()
        states, lead = self._check_states(q)
        pin, data = model.pin, model.model.createData()
        out = np.empty((len(states), 6, states.shape[1]))
        for i, state in enumerate(states):
            out[i] = pin.computeFrameJacobian(
                model.model, data, state, frame_id, reference
            )
        return out.reshape(*lead, 6, states.shape[1])

    def frame_pose(self, q):
        """Forward kinematics: the frame's position and rotation in the world.

        Parameters
        ----------
        q : array-like of shape (n_samples, d) or (..., d)
            Joint states.

        Returns
        -------
        position : ndarray of shape (n_samples, 3) or (..., 3)
            The frame's origin, in world coordinates.
        rotation : ndarray of shape (n_samples, 3, 3) or (..., 3, 3)
            Its rotation: the columns are the frame's axes in world
            coordinates.
        """
        model, frame_id, _ = self._built()
        states, lead = self._check_states(q)
        pin, data = model.pin, model.model.createData()
        position = np.empty((len(states), 3))
        rotation = np.empty((len(states), 3, 3))
        for i, state in enumerate(states):
            pin.forwardKinematics(model.model, data, state)
            placement = pin.updateFramePlacement(model.model, data, frame_id)
            position[i] = placement.translation
            rotation[i] = placement.rotation
        return position.reshape(*lead, 3), rotation.reshape(*lead, 3, 3)

    def joint_origins(self, q):
        """World positions of every joint's origin, of shape (..., d, 3).

        For drawing the arm as a chain of segments, with the root link's
        origin (the world origin) before and :meth:`frame_pose`'s position
        after.
        """
        model, _, _ = self._built()
        states, lead = self._check_states(q)
        pin, data = model.pin, model.model.createData()
        d = states.shape[1]
        out = np.empty((len(states), d, 3))
        for i, state in enumerate(states):
            pin.forwardKinematics(model.model, data, state)
            for j in range(d):
                out[i, j] = data.oMi[j + 1].translation
        return out.reshape(*lead, d, 3)

    def _urdf_label(self):
        """The URDF's path (repr), or a summary of its XML text."""
        return _label(self._xml, self._path)

    def __repr__(self):
        args = f"{self._urdf_label()}, {self.frame!r}"
        if self.reference != "world":
            args += f", reference={self.reference!r}"
        return f"FrameJacobian({args})"
