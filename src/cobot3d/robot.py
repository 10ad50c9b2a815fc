"""``Robot``: one 3D Cobot's parameters bound to the kinematics and steering functions.

All methods take and return SI units (m, rad, s) and accept a leading batch axis:
``theta`` of shape (3,) or (..., 3). The per-step scalar path is :attr:`Robot.kernel`
(floats in, floats out, no numpy).

Every public method checks its input (issue 8: bad input gets a clear error naming the
argument, the value and what is allowed): real numbers only (complex →
:class:`~cobot3d.errors.InputTypeError`), finite, the right shape, unit tangents within
:data:`UNIT_TOL`, speeds >= 0 (:class:`~cobot3d.errors.InputError`), configurations off
the singular sets (:class:`~cobot3d.errors.SingularityError`) and, where documented,
inside the joint limits (:class:`~cobot3d.errors.JointLimitError`). A batch with some
bad rows raises one error whose ``rows`` attribute lists them all.

Joint limits: :meth:`Robot.forward_kinematics` and :meth:`Robot.inverse_kinematics` honour
them by default (``check_limits=False`` opts out) — they answer where the handle is or
should be, and a configuration the arm may not take is a caller's mistake there. The
differential maps :meth:`Robot.chain`, :meth:`Robot.steering_rates` and
:meth:`Robot.steering_for_tangent` do not by default (``check_limits=True`` opts in): they
are the batched twins of :class:`ChainKernel`, tested equal to it, and the kernel must
evaluate wherever the arm actually is — the limits are soft (estimates on the prototype,
MuJoCo soft constraints on the physics plant, which θ penetrates a little), and a
controller has to keep steering, back inside, when a joint is pushed past one. Their
domain is the regular set (the singular sets are always refused).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cobot3d import steering as _steer
from cobot3d._backend import MATH, backend, columns
from cobot3d.errors import InputError, WorkspaceError, check_real
from cobot3d.kinematics import chain as _chain
from cobot3d.kinematics import joint as _joint
from cobot3d.kinematics.coupling import coupling_jacobians
from cobot3d.kinematics.sphere import sphere_hessian, sphere_jacobian
from cobot3d.params import RobotParams

__all__ = ["UNIT_TOL", "ChainKernel", "ChainResult", "MaskedIK", "Robot", "SteeringState"]

F64 = NDArray[np.float64]
MaskedIK = _joint.MaskedIK

#: |‖T‖ − 1| above which a tangent is rejected as not a unit vector (Robot and kernel).
UNIT_TOL = 1e-6
_UNIT_LO2, _UNIT_HI2 = (1.0 - UNIT_TOL) ** 2, (1.0 + UNIT_TOL) ** 2


@dataclass(frozen=True, slots=True)
class ChainResult:
    """Every space's tangent and curvature for one (or a batch of) handle motion(s).

    Shapes for a batch of shape ``B`` (``()`` for a single configuration):

    ================================  ===========  =========================================
    field                              shape        meaning (unit)
    ================================  ===========  =========================================
    ``tangent``, ``curvature``         B + (3,)     configuration space T, kN (–, 1/m)
    ``joint_tangent``                  B + (3,)     T_J (4.7)
    ``joint_curvature``                B + (3,)     kN_J (1/rad) (4.8)
    ``joint_speed_ratio``              B            |J_J T| (rad/m)
    ``sphere_tangent``                 B + (3,)     T_B: unit rotation axis of the sphere
    ``sphere_curvature``               B + (3,)     kN_B (1/rad) (4.21, erratum 1)
    ``sphere_speed_ratio``             B            |J_B T_J| (–)
    ``coupling_tangent``               B + (3, 2)   t_wi per wheel (4.48)
    ``coupling_curvature``             B + (3, 2)   kN_wi (1/m) (4.52, erratum 2)
    ``coupling_signed_curvature``      B + (3,)     k_wi = dφ_i/ds_wi (1/m)
    ``coupling_speed_ratio``           B + (3,)     |j_wi T_B| (m/rad)
    ``rolling_speed``                  B + (3,)     u_i = U |J_J T||J_B T_J||j_wi T_B| (m/s)
    ``steering_rates``                 B + (3,)     φ̇_i = u_i k_wi (rad/s) (4.55, erratum 3)
    ``wheel_singular``                 B + (3,)     |j_wi T_B|/r_ball < WHEEL_TOL (rate = 0)
    ================================  ===========  =========================================
    """

    tangent: F64
    curvature: F64
    joint_tangent: F64
    joint_curvature: F64
    joint_speed_ratio: F64
    sphere_tangent: F64
    sphere_curvature: F64
    sphere_speed_ratio: F64
    coupling_tangent: F64
    coupling_curvature: F64
    coupling_signed_curvature: F64
    coupling_speed_ratio: F64
    rolling_speed: F64
    steering_rates: F64
    wheel_singular: NDArray[np.bool_]


class ChainKernel:
    """The scalar per-step path: plain floats in, tuples of floats out (STYLE.md rule 4).

    The methods are a checked front door (≈ 0.6 µs per call): every argument must be a
    finite number (:class:`~cobot3d.errors.InputError` naming the argument and value),
    the tangent a unit vector within :data:`UNIT_TOL`, the speed >= 0, and θ at least
    :data:`~cobot3d.kinematics.joint.SINGULAR_TOL` from the singular sets of J_J and J_B
    (:class:`~cobot3d.errors.SingularityError`), as for the :class:`Robot` methods. For
    such input the results are finite: no NaN steering angle or rate (at a wheel
    singularity the wheel keeps its previous angle and its rate is 0).

    A controller's trusted 1 kHz loop binds the unchecked cores instead
    (``functools.partial(chain.steering_core, MATH, chain.constants(params))``, as
    :mod:`cobot3d.control.laws` does): no checks, no wrapper.
    """

    __slots__ = ("_L1", "_L2", "_k")

    def __init__(self, params: RobotParams) -> None:
        self._k = _chain.constants(params)
        self._L1, self._L2 = params.L1, params.L2

    def _check(
        self,
        t1: float,
        t2: float,
        t3: float,
        Tx: float,
        Ty: float,
        Tz: float,
        more: tuple[float, ...],
        names: tuple[str, ...],
    ) -> None:
        """Raise for non-finite arguments, a non-unit tangent or a singular θ."""
        try:
            total = t1 + t2 + t3 + Tx + Ty + Tz + sum(more)
            bad = total - total != 0.0 or not isinstance(total, float)
        except TypeError:  # text, None, ...
            bad = True
        if bad:  # NaN, inf or not a real float somewhere (or an overflowing sum)
            values = (t1, t2, t3, Tx, Ty, Tz, *more)
            for name, v in zip(("t1", "t2", "t3", "Tx", "Ty", "Tz", *names), values, strict=True):
                check_real(name, v)  # InputTypeError for complex, text, None
                if not math.isfinite(v):
                    raise InputError(f"{name} = {v!r}: must be a finite number", name, v)
        n2 = Tx * Tx + Ty * Ty + Tz * Tz
        if not _UNIT_LO2 <= n2 <= _UNIT_HI2:
            n = math.sqrt(n2)
            raise InputError(
                f"tangent (Tx, Ty, Tz) = ({Tx!r}, {Ty!r}, {Tz!r}): must be a unit vector "
                f"(|T| = {n:.6g}; allowed 1 ± {UNIT_TOL:g})",
                "tangent",
                n,
            )
        c2, c3 = math.cos(t2), math.cos(t3)  # is_regular(..., sphere=True), inlined
        tol = _joint.SINGULAR_TOL
        if (
            abs(c3) < tol
            or abs(c2) < tol
            or abs(self._L2 * math.sin(t2 + t3) + self._L1 * c2) < tol
        ):
            _joint.check_theta(self._L1, self._L2, (t1, t2, t3), sphere=True)

    def steering_rates(
        self,
        t1: float,
        t2: float,
        t3: float,
        Tx: float,
        Ty: float,
        Tz: float,
        Kx: float,
        Ky: float,
        Kz: float,
        U: float,
    ) -> tuple[float, float, float]:
        """φ̇ (rad/s) from θ, T, kN (1/m), U (m/s): the full chain's output, compact form."""
        self._check(t1, t2, t3, Tx, Ty, Tz, (Kx, Ky, Kz, U), ("Kx", "Ky", "Kz", "U"))
        if not U >= 0.0:
            raise InputError(f"U = {U!r}: must be finite and >= 0 m/s", "U", U)
        r: tuple[float, float, float] = _chain.rates_core(
            MATH, self._k, t1, t2, t3, Tx, Ty, Tz, Kx, Ky, Kz, U
        )
        return r

    def chain(
        self,
        t1: float,
        t2: float,
        t3: float,
        Tx: float,
        Ty: float,
        Tz: float,
        Kx: float,
        Ky: float,
        Kz: float,
        U: float,
    ) -> tuple[float, ...]:
        """Every intermediate of the five-space walk (order: :func:`chain_core`)."""
        self._check(t1, t2, t3, Tx, Ty, Tz, (Kx, Ky, Kz, U), ("Kx", "Ky", "Kz", "U"))
        if not U >= 0.0:
            raise InputError(f"U = {U!r}: must be finite and >= 0 m/s", "U", U)
        out: tuple[float, ...] = _chain.chain_core(
            MATH, self._k, t1, t2, t3, Tx, Ty, Tz, Kx, Ky, Kz, U
        )
        return out

    def steering_for_tangent(
        self,
        t1: float,
        t2: float,
        t3: float,
        Tx: float,
        Ty: float,
        Tz: float,
        p1: float = 0.0,
        p2: float = 0.0,
        p3: float = 0.0,
        has_previous: bool = True,
    ) -> tuple[float, float, float]:
        """φ (rad) for tangent T at θ, nearest the previous angles (p1, p2, p3)."""
        self._check(t1, t2, t3, Tx, Ty, Tz, (p1, p2, p3), ("p1", "p2", "p3"))
        out: tuple[float, float, float] = _chain.steering_core(
            MATH, self._k, t1, t2, t3, Tx, Ty, Tz, p1, p2, p3, 1.0 if has_previous else 0.0
        )
        return out


def _scalar_or(value: F64) -> Any:
    return float(value) if value.ndim == 0 else value


class Robot:
    """A 3D Cobot: parameters plus the five-space kinematics and the steering space.

    >>> robot = Robot.prototype()
    >>> robot.forward_kinematics([0.0, 0.0, 0.0])
    array([0.25, 0.  , 0.4 ])
    """

    __slots__ = ("_jw", "_k", "kernel", "params")

    def __init__(self, params: RobotParams) -> None:
        if not isinstance(params, RobotParams):
            raise TypeError(f"params: expected RobotParams, got {type(params).__name__}")
        self.params = params
        self.kernel = ChainKernel(params)
        self._k = self.kernel._k
        self._jw = coupling_jacobians(params)

    def __repr__(self) -> str:
        p = self.params
        return f"Robot({p.name!r}, L1={p.L1} m, L2={p.L2} m, r_ball={p.r_ball} m, rho={p.rho})"

    # -- construction -----------------------------------------------------------------
    @classmethod
    def prototype(cls) -> Robot:
        """The thesis's prototype (``robots/prototype.toml``, shipped with the package)."""
        ref = resources.files("cobot3d") / "robots" / "prototype.toml"
        with resources.as_file(ref) as path:
            return cls.from_toml(path)

    @classmethod
    def from_toml(cls, path: str | Path, *, plausibility: bool = True) -> Robot:
        """Load and validate a robot file; :class:`ConfigError` names file, key and line.
        ``plausibility=False`` skips the plausibility ranges for a knowingly unusual robot
        (the structural rules hold: :func:`cobot3d.config.load_robot_params`)."""
        from cobot3d.config import load_robot_params

        return cls(load_robot_params(path, plausibility=plausibility))

    # -- configuration ↔ joint space --------------------------------------------------
    def forward_kinematics(self, theta: ArrayLike, *, check_limits: bool = True) -> F64:
        """Handle position R (..., 3) in m for joint angles θ (..., 3) in rad (4.5).

        With ``check_limits`` (default) a θ outside the joint limits raises
        :class:`JointLimitError` (naming the joint, the angle in rad and degrees and the
        limits; for a batch ``rows`` lists the offending rows); ``check_limits=False``
        evaluates (4.5) for any finite θ.
        """
        if check_limits:
            theta = _joint.check_joint_limits(self.params.joint_limits, theta)
        return _joint.forward_kinematics(self.params.L1, self.params.L2, theta)

    def inverse_kinematics(
        self, position: ArrayLike, branch: _joint.Branch = "home", *, check_limits: bool = True
    ) -> F64:
        """θ (..., 3) in rad for handle position (..., 3) in m (4.6); ``branch`` = "home"
        (contains θ = 0) or "other" (the other elbow).

        Raises :class:`WorkspaceError` outside the workspace, :class:`SingularityError`
        on the line y = z = 0 (``kind="theta1"``) and on the workspace boundary itself
        (``kind="elbow"``: |cos θ3| < :data:`~cobot3d.kinematics.joint.SINGULAR_TOL`, full
        stretch or the inner shell, where every other method refuses θ as singular).
        A solution outside the joint limits raises :class:`JointLimitError` (naming the
        joint, the value and the limits); ``check_limits=False`` returns it anyway (e.g.
        the other elbow at home, outside the prototype's θ3 limits). For a batch, every
        error's ``rows`` lists the bad rows; :meth:`inverse_kinematics_masked` marks them
        instead of raising.
        """
        p = _joint._as3(position, "position")
        far = self._far(p)
        if np.any(far):
            raise self._far_error(p, far)
        th = _joint.inverse_kinematics(self.params.L1, self.params.L2, p, branch)
        if check_limits:
            _joint.check_joint_limits(self.params.joint_limits, th)
        return th

    def inverse_kinematics_masked(
        self, position: ArrayLike, branch: _joint.Branch = "home", *, check_limits: bool = True
    ) -> MaskedIK:
        """IK of a batch without raising for bad rows: ``(theta, valid)`` (:class:`MaskedIK`)
        with ``theta`` (..., 3) NaN and ``valid`` (...,) False in every row that
        :meth:`inverse_kinematics` would refuse (non-finite, unreachable, y = z = 0, the
        workspace boundary, and with ``check_limits`` (default) outside the joint limits).
        Wrong types, shapes or branch names still raise. A row so far out that |R|²
        would overflow (a component beyond 2 (L1 + L2)) is unreachable: masked too."""
        limits = self.params.joint_limits if check_limits else None
        p = _joint._real(position, "position")
        far = self._far(p) if p.ndim and p.shape[-1] == 3 else np.zeros((), dtype=bool)
        if np.any(far):  # a harmless stand-in (FK(0)) for the IK, then masked
            home = np.array([self.params.L2, 0.0, self.params.L1])
            p = np.where(far[..., None], home, p)
        out = _joint.inverse_kinematics_masked(
            self.params.L1, self.params.L2, p, branch, limits=limits
        )
        if not np.any(far):
            return out
        theta = np.where(far[..., None], np.nan, out.theta)
        return MaskedIK(theta, np.asarray(out.valid & ~far))

    def inverse_kinematics_all(
        self, position: ArrayLike, *, check_limits: bool = False
    ) -> dict[str, F64]:
        """Both elbow solutions, labelled: ``{"home": θ, "other": θ}`` (see
        :meth:`inverse_kinematics`; by default without the joint-limit check)."""
        return {
            b: self.inverse_kinematics(position, b, check_limits=check_limits)
            for b in ("home", "other")
        }

    def fk_jacobian(self, theta: ArrayLike) -> F64:
        """∂R/∂θ (..., 3, 3) in m/rad."""
        return _joint.fk_jacobian(self.params.L1, self.params.L2, theta)

    def fk_hessian(self, theta: ArrayLike) -> F64:
        """∂²R/∂θ² (..., 3, 3, 3): ``[k]`` = ∂²R_k/∂θ²."""
        return _joint.fk_hessian(self.params.L1, self.params.L2, theta)

    def ik_jacobian(self, theta: ArrayLike) -> F64:
        """J_J = ∂θ/∂R (..., 3, 3) in rad/m (4.7; B.3–B.36), valid on both branches."""
        return _joint.ik_jacobian(self.params.L1, self.params.L2, theta)

    def ik_hessians(self, theta: ArrayLike) -> F64:
        """(..., 3, 3, 3) in rad/m²; ``[i]`` = ∂²θ_i/∂R² (4.8; B.40–B.85), both branches."""
        return _joint.ik_hessians(self.params.L1, self.params.L2, theta)

    def check_joint_limits(self, theta: ArrayLike) -> F64:
        """Return θ as an array, or raise :class:`JointLimitError` naming the joint, its
        angle (rad and degrees), the limits and the excess; for a batch ``rows`` lists
        every configuration outside (:func:`cobot3d.kinematics.joint.check_joint_limits`)."""
        return _joint.check_joint_limits(self.params.joint_limits, theta)

    # -- sphere and coupling spaces --------------------------------------------------
    def sphere_jacobian(self, theta: ArrayLike) -> F64:
        """J_B (..., 3, 3) (4.19): ω_B = J_B θ̇."""
        return sphere_jacobian(self.params.rho, theta)

    def sphere_hessian(self, theta: ArrayLike) -> F64:
        """H_B (..., 3, 3, 3), ``[i, j, k]`` = ∂J_B[i, j]/∂θ_k (4.25–4.27, erratum 7)."""
        return sphere_hessian(self.params.rho, theta)

    def coupling_jacobians(self) -> F64:
        """j_wi (3, 2, 3) in m/rad (4.47–4.50)."""
        return self._jw.copy()

    # -- the chain ----------------------------------------------------------------------
    def _motion(
        self,
        theta: ArrayLike,
        tangent: ArrayLike,
        curvature: ArrayLike,
        speed: ArrayLike,
        check_limits: bool,
    ) -> tuple[F64, F64, F64, F64, tuple[int, ...]]:
        """θ, T, kN (checked, broadcast to one shape), U (checked) and that shape: the
        inputs of :meth:`chain` and :meth:`steering_rates`."""
        th = self._theta(theta, check_limits)
        T = self._unit(tangent, "tangent")
        K = _joint._as3(curvature, "curvature")
        U = self._speed(speed)
        shape = np.broadcast_shapes(th.shape, T.shape, K.shape, (*U.shape, 3))
        if shape != th.shape or shape != T.shape or shape != K.shape:
            th, T, K = (np.broadcast_to(a, shape) for a in (th, T, K))
        return th, T, K, U, shape

    def chain(
        self,
        theta: ArrayLike,
        tangent: ArrayLike,
        curvature: ArrayLike,
        speed: ArrayLike,
        *,
        check_limits: bool = False,
    ) -> ChainResult:
        """Walk the five spaces for a handle moving at θ with unit tangent T, curvature
        vector kN = dT/ds (1/m) and speed U (m/s); see :class:`ChainResult`.

        A component of kN along T has no effect (it would change |T|, not its direction).
        Raises :class:`SingularityError` on the singular sets of J_J and J_B. The joint
        limits are not applied by default (the module docstring says why: this is the
        kernel's map, evaluated wherever the arm is); ``check_limits=True`` raises
        :class:`JointLimitError` for a θ outside them, as :meth:`forward_kinematics` does.
        """
        th, T, K, U, shape = self._motion(theta, tangent, curvature, speed, check_limits)
        o = _chain.chain_core(
            backend(len(shape)),
            self._k,
            *columns(th),
            *columns(T),
            *columns(K),
            _scalar_or(np.broadcast_to(U, shape[:-1])),
        )
        batch = shape[:-1]
        if not batch:  # single configuration: build the arrays straight from the floats
            w = [o[14 + 8 * i : 22 + 8 * i] for i in range(3)]
            nw = np.array([w[0][0], w[1][0], w[2][0]])
            return ChainResult(
                tangent=np.array(T),
                curvature=np.array(K),
                joint_tangent=np.array(o[1:4]),
                joint_curvature=np.array(o[4:7]),
                joint_speed_ratio=np.array(o[0]),
                sphere_tangent=np.array(o[8:11]),
                sphere_curvature=np.array(o[11:14]),
                sphere_speed_ratio=np.array(o[7]),
                coupling_tangent=np.array([wi[1:3] for wi in w]),
                coupling_curvature=np.array([wi[3:5] for wi in w]),
                coupling_signed_curvature=np.array([wi[5] for wi in w]),
                coupling_speed_ratio=nw,
                rolling_speed=np.array([wi[6] for wi in w]),
                steering_rates=np.array([wi[7] for wi in w]),
                wheel_singular=nw <= _chain.WHEEL_TOL * self.params.r_ball,
            )
        o = tuple(np.broadcast_to(np.asarray(v, dtype=np.float64), batch) for v in o)
        wheels = [o[14 + 8 * i : 22 + 8 * i] for i in range(3)]

        def per_wheel(j: int) -> F64:
            return np.stack([w[j] for w in wheels], axis=-1)

        def per_wheel2(j: int) -> F64:
            return np.stack([np.stack([w[j], w[j + 1]], axis=-1) for w in wheels], axis=-2)

        speed_ratio = per_wheel(0)
        return ChainResult(
            tangent=np.array(T),
            curvature=np.array(K),
            joint_tangent=np.stack(o[1:4], axis=-1),
            joint_curvature=np.stack(o[4:7], axis=-1),
            joint_speed_ratio=np.array(o[0]),
            sphere_tangent=np.stack(o[8:11], axis=-1),
            sphere_curvature=np.stack(o[11:14], axis=-1),
            sphere_speed_ratio=np.array(o[7]),
            coupling_tangent=per_wheel2(1),
            coupling_curvature=per_wheel2(3),
            coupling_signed_curvature=per_wheel(5),
            coupling_speed_ratio=speed_ratio,
            rolling_speed=per_wheel(6),
            steering_rates=per_wheel(7),
            wheel_singular=speed_ratio <= _chain.WHEEL_TOL * self.params.r_ball,
        )

    def steering_rates(
        self,
        theta: ArrayLike,
        tangent: ArrayLike,
        curvature: ArrayLike,
        speed: ArrayLike,
        *,
        check_limits: bool = False,
    ) -> F64:
        """φ̇ (..., 3) in rad/s: ``chain(...).steering_rates`` by the compact form (faster);
        ``check_limits`` as for :meth:`chain`."""
        th, T, K, U, shape = self._motion(theta, tangent, curvature, speed, check_limits)
        r = _chain.rates_core(
            backend(len(shape)),
            self._k,
            *columns(th),
            *columns(T),
            *columns(K),
            _scalar_or(np.broadcast_to(U, shape[:-1])),
        )
        if len(shape) == 1:
            return np.array(r)
        return np.stack([np.broadcast_to(v, shape[:-1]) for v in r], axis=-1)

    def steering_for_tangent(
        self,
        theta: ArrayLike,
        tangent: ArrayLike,
        previous: ArrayLike | None = None,
        *,
        check_limits: bool = False,
    ) -> F64:
        """Steering angles φ (..., 3) in rad that let the handle move along ``tangent``
        (Fig. 5.6: T → T_J → T_B → t_wi → φ_i = atan2(t_y, t_x), 4.53).

        φ_i is defined modulo π; with ``previous`` the representative nearest it is
        returned, otherwise atan2's value in (−π, π]. A wheel whose contact does not move
        (T_B ∥ z_i) keeps ``previous`` (0 without one): any angle satisfies its constraint.
        ``check_limits`` as for :meth:`chain`.
        """
        th = self._theta(theta, check_limits)
        T = self._unit(tangent, "tangent")
        has_prev = previous is not None
        P = np.zeros(3) if previous is None else _steer.noslip._angles(previous, "previous")
        shape = np.broadcast_shapes(th.shape, T.shape, P.shape)
        if shape != th.shape or shape != T.shape or shape != P.shape:
            th, T, P = (np.broadcast_to(a, shape) for a in (th, T, P))
        out = _chain.steering_core(
            backend(len(shape)),
            self._k,
            *columns(th),
            *columns(T),
            *columns(P),
            1.0 if has_prev else 0.0,
        )
        if len(shape) == 1:
            return np.array(out)
        return np.stack([np.broadcast_to(v, shape[:-1]) for v in out], axis=-1)

    # -- steering space ---------------------------------------------------------------
    def allowed_axis(self, steering: ArrayLike, tol: float = _steer.LOCK_TOL) -> F64:
        """Unit sphere axis T_B (..., 3) the wheels allow; :class:`LockedError` if none."""
        return _steer.allowed_axis(self.params, steering, tol)

    def allowed_tangent(
        self, theta: ArrayLike, steering: ArrayLike, tol: float = _steer.LOCK_TOL
    ) -> F64:
        """Unit handle direction (..., 3) the wheels allow at θ (either sign: the one in
        which the fastest-rolling wheel rolls forward along (cos φ_i, sin φ_i)).

        Raises :class:`LockedError` when |δ| = |det N| > ``tol`` (default
        :data:`cobot3d.steering.LOCK_TOL` = 1e-6): the wheels admit no motion.
        """
        th = _joint.check_theta(self.params.L1, self.params.L2, theta, sphere=True)
        omega = self.allowed_axis(steering, tol)
        shape = np.broadcast_shapes(th.shape, omega.shape)
        th, omega = np.broadcast_to(th, shape), np.broadcast_to(omega, shape)
        theta_dot = np.linalg.solve(self.sphere_jacobian(th), omega[..., None])[..., 0]
        v = np.einsum("...ij,...j->...i", self.fk_jacobian(th), theta_dot)
        out: F64 = v / np.linalg.norm(v, axis=-1, keepdims=True)
        return out

    def steering_state(self, theta: ArrayLike, steering: ArrayLike) -> SteeringState:
        """δ, σ_min(N), i_ac, the pairwise axes and the allowed motion (or locked)."""
        phi = _steer.noslip._angles(steering)
        delta = -np.linalg.det(_steer.no_slip_matrix(self.params, phi))
        locked = np.abs(delta) > _steer.LOCK_TOL
        with np.errstate(all="ignore"):
            iac = _steer.axis_check_index(phi)
        tangent = None if np.any(locked) else self.allowed_tangent(theta, phi)
        return SteeringState(
            delta=np.asarray(delta),
            sigma_min=_steer.sigma_min(self.params, phi),
            axis_check_index=np.asarray(iac),
            axis_vectors=_steer.axis_vectors(self.params, phi),
            locked=np.asarray(locked),
            tangent=tangent,
        )

    def nearest_consistent(self, steering: ArrayLike) -> F64:
        """Project steering onto the consistent set δ = 0 (nearest point in φ)."""
        return _steer.nearest_consistent(steering)

    # -- helpers ----------------------------------------------------------------------
    def _theta(self, theta: ArrayLike, check_limits: bool) -> F64:
        """θ checked off the singular sets (J_J and J_B) and, with ``check_limits``,
        inside the joint limits (the singular check first: it is never skipped)."""
        th = _joint.check_theta(self.params.L1, self.params.L2, theta, sphere=True)
        if check_limits:
            _joint.check_joint_limits(self.params.joint_limits, th)
        return th

    def _far(self, p: F64) -> NDArray[np.bool_]:
        """Rows (...,) with a component beyond 2 (L1 + L2): unreachable whatever the
        others are, and far enough out that |R|² may overflow (|x| > 1.3e154 m), which the
        IK's formulas would turn into NaN. NaN rows are not far (they are refused as such)."""
        with np.errstate(invalid="ignore"):
            far: NDArray[np.bool_] = np.max(np.abs(p), axis=-1) > 2.0 * (
                self.params.L1 + self.params.L2
            )
        return far

    def _far_error(self, p: F64, far: NDArray[np.bool_]) -> WorkspaceError:
        """The :class:`WorkspaceError` of a batch with far rows: |R| computed without
        overflow (scaled by the largest component), every unreachable row listed."""
        L1, L2 = self.params.L1, self.params.L2
        scale = np.max(np.abs(p), axis=-1, keepdims=True)
        scale = np.where(scale > 0, scale, 1.0)
        r = scale[..., 0] * np.sqrt(np.sum((p / scale) ** 2, axis=-1))
        outside = np.maximum(r - (L1 + L2), abs(L1 - L2) - r)
        bad = far | (outside > _joint.SINGULAR_TOL)
        idx = np.unravel_index(int(np.argmax(outside)), outside.shape) if outside.ndim else ()
        rows = _joint._rows(bad)
        where = f"position row {idx[0] if len(idx) == 1 else idx} " if idx else "position "
        return WorkspaceError(
            f"{where}{np.array2string(p[idx], precision=6)} m is unreachable: |R| = "
            f"{float(r[idx]):.6g} m lies {float(outside[idx]):.3g} m outside the reachable "
            f"shell {abs(L1 - L2):.6g} <= |R| <= {L1 + L2:.6g} m"
            + _joint._rows_text(rows, p.shape[:-1], "unreachable"),
            float(outside[idx]),
            rows=rows,
        )

    @staticmethod
    def _speed(speed: ArrayLike) -> F64:
        U = _joint._real(speed, "speed")
        if not np.all(np.isfinite(U)) or np.any(U < 0):
            raise InputError(f"speed = {speed!r}: must be finite and >= 0 m/s", "speed", speed)
        return U

    @staticmethod
    def _unit(value: ArrayLike, name: str) -> F64:
        v = _joint._as3(value, name)
        if v.ndim == 1:
            n1 = math.sqrt(float(v[0]) ** 2 + float(v[1]) ** 2 + float(v[2]) ** 2)
            if abs(n1 - 1.0) <= UNIT_TOL:
                return v
        n = np.linalg.norm(v, axis=-1)
        if np.any(np.abs(n - 1.0) > UNIT_TOL):
            bad = float(np.ravel(n)[int(np.argmax(np.abs(n - 1.0)))])
            raise InputError(
                f"{name}: must be a unit vector (|{name}| = {bad:.6g}; allowed 1 ± {UNIT_TOL:g})",
                name,
                bad,
            )
        return v


@dataclass(frozen=True, slots=True)
class SteeringState:
    """The steering space at one (or a batch of) steering setting(s) (chapter 5.2)."""

    delta: F64
    sigma_min: F64
    axis_check_index: F64
    axis_vectors: F64
    locked: NDArray[np.bool_]
    tangent: Any
