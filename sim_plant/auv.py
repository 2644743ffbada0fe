"""Six-degree-of-freedom model of the thesis's seven-foot NPS AUV.

The thesis (Starsman 1991, ch. IV.D) calls a compiled routine and does not print its model. Following
``reference/nps-auv-model.md`` the plant is the Healey/Lienard swimmer delivery vehicle (SDV): its
nondimensional (primed) derivatives, nondimensional mass and inertias and zG/L, scaled geometrically to
L = 7 ft, in ft, slug, s, rad and RPM.

State (thesis eq. 4-7 order), ``x`` = [u v w p q r x y z phi theta psi]
(ft/s, rad/s, ft, rad; body axes x forward, y starboard, z down; earth frame NED).
Input ``u_act`` = [stern rudder, bow rudder, stern planes, bow planes (both planes), shaft RPM]
(rad, rad, rad, rad, RPM): actual surface deflections, see :mod:`sim_plant.actuators` for limits.

Signs (SNAME): +stern rudder turns to port (psi_dot < 0); +stern planes dive (z_dot > 0);
+bow planes rise. Bow rudder: see :class:`AuvParams.bow_rudder`.

Equations: ``M nu_dot = f(nu, eta, u)`` with the rigid-body plus added-mass matrix ``M`` (inverted once when
the parameter set is built), rigid-body Coriolis and centripetal terms written out, hydrodynamic derivatives,
restoring forces, strip-theory cross-flow drag with the physically consistent signs of reference section 2
(not the sign-slipped heave and pitch forms of the public MATLAB files, reference section 6.4/6.5) and the SDV
propulsion model. Kinematics are the zyx Euler angle equations; an optional constant earth-frame water current
is added to the position rates (a kinematic drift; the hydrodynamics see the vehicle's own velocity).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from .actuators import ActuatorModel
from .integrators import Rk4

__all__ = [
    "STATE_NAMES",
    "INPUT_NAMES",
    "SDV_COEFFICIENTS",
    "AuvParams",
    "nps_auv",
    "rigid_body_only",
    "auv_derivatives",
    "trim_rpm",
    "kinetic_energy",
    "AuvPlant",
]

#: state names with units, thesis eq. 4-7 order
STATE_NAMES = ("u_fps", "v_fps", "w_fps", "p_rps", "q_rps", "r_rps",
               "x_ft", "y_ft", "z_ft", "phi_rad", "theta_rad", "psi_rad")
#: input names with units
INPUT_NAMES = ("stern_rudder_rad", "bow_rudder_rad", "stern_planes_rad", "bow_planes_rad", "shaft_rpm")

#: SDV primed derivatives (Healey & Lienard 1993 via MSS npsauv.m; reference section 3a).
#: ``...db2`` multiply the sum of the two bow planes (each plane counted once).
SDV_COEFFICIENTS = {
    # surge
    "Xpp": 7.0e-3, "Xqq": -1.5e-2, "Xrr": 4.0e-3, "Xpr": 7.5e-4, "Xudot": -7.6e-3, "Xwq": -2.0e-1,
    "Xvp": -3.0e-3, "Xvr": 2.0e-2, "Xqds": 2.5e-2, "Xqdb2": -1.3e-3, "Xrdr": -1.0e-3, "Xvv": 5.3e-2,
    "Xww": 1.7e-1, "Xvdr": 1.7e-3, "Xwds": 4.6e-2, "Xwdb2": 0.5e-2, "Xdsds": -1.0e-2, "Xdbdb2": -4.0e-3,
    "Xdrdr": -1.0e-2, "Xqdsn": 2.0e-3, "Xwdsn": 3.5e-3, "Xdsdsn": -1.6e-3,
    # sway
    "Ypdot": 1.2e-4, "Yrdot": 1.2e-3, "Ypq": 4.0e-3, "Yqr": -6.5e-3, "Yvdot": -5.5e-2, "Yp": 3.0e-3,
    "Yr": 3.0e-2, "Yvq": 2.4e-2, "Ywp": 2.3e-1, "Ywr": -1.9e-2, "Yv": -1.0e-1, "Yvw": 6.8e-2, "Ydr": 2.7e-2,
    # heave
    "Zqdot": -6.8e-3, "Zpp": 1.3e-4, "Zpr": 6.7e-3, "Zrr": -7.4e-3, "Zwdot": -2.4e-1, "Zq": -1.4e-1,
    "Zvp": -4.8e-2, "Zvr": 4.5e-2, "Zw": -3.0e-1, "Zvv": -6.8e-2, "Zds": -7.3e-2, "Zdb2": -1.3e-2,
    "Zqn": -2.9e-3, "Zwn": -5.1e-3, "Zdsn": -1.0e-2,
    # roll
    "Kpdot": -1.0e-3, "Krdot": -3.4e-5, "Kpq": -6.9e-5, "Kqr": 1.7e-2, "Kvdot": 1.2e-4, "Kp": -1.1e-2,
    "Kr": -8.4e-4, "Kvq": -5.1e-3, "Kwp": -1.3e-4, "Kwr": 1.4e-2, "Kv": 3.1e-3, "Kvw": -1.9e-1,
    "Kdb2": 0.0, "Kpn": -5.7e-4, "Kprop": 0.0,
    # pitch
    "Mqdot": -1.7e-2, "Mpp": 5.3e-5, "Mpr": 5.0e-3, "Mrr": 2.9e-3, "Mwdot": -6.8e-3, "Muq": -6.8e-2,
    "Mvp": 1.2e-3, "Mvr": 1.7e-2, "Muw": 1.0e-1, "Mvv": -2.6e-2, "Mds": -4.1e-2, "Mdb2": 3.5e-3,
    "Mqn": -1.6e-3, "Mwn": -2.9e-3, "Mdsn": -5.2e-3,
    # yaw
    "Npdot": -3.4e-5, "Nrdot": -3.4e-3, "Npq": -2.1e-2, "Nqr": 2.7e-3, "Nvdot": 1.2e-3, "Np": -8.4e-4,
    "Nr": -1.6e-2, "Nvq": -1.0e-2, "Nwp": -1.7e-2, "Nwr": 7.4e-3, "Nv": -7.4e-3, "Nvw": -2.7e-2,
    "Ndr": -1.3e-2, "Nprop": 0.0,
}

# SDV nondimensional mass properties (S1 basis, reference section 3a)
_SDV_M_PRIME = 0.073276
_SDV_IX_PRIME = 9.747e-4
_SDV_IYZ_PRIME = 6.4979e-3
_SDV_IPROD_PRIME = -6.495e-6
#: bow rudder moment arm as a fraction of L (NPS AUV II, reference section 3b: +0.283 L, stern -0.377 L)
BOW_RUDDER_ARM_FRACTION = 0.283


@dataclass(frozen=True, eq=False)
class AuvParams:
    """One vehicle's parameter set (dimensional mass properties, primed derivatives, drag, propulsion).

    Build it with a factory (:func:`nps_auv`, :func:`rigid_body_only`) and vary it with
    ``dataclasses.replace``; derived dimensional constants and the inverse mass matrix are computed once in
    ``__post_init__``.

    Attributes
    ----------
    name : str
    L_ft, rho_slug_ft3, g_fps2 : float
        Length, water density, gravity.
    m_slug : float
        Mass. ``W_lb`` and ``B_lb`` weight and buoyancy (``W_lb = m g`` for the thesis vehicle).
    xG_ft, yG_ft, zG_ft, xB_ft, yB_ft, zB_ft : float
        Centre of gravity and of buoyancy in body axes.
    Ix, Iy, Iz, Ixy, Iyz, Ixz : float
        Inertias and products of inertia, slug ft^2 (products enter the mass matrix with a minus sign).
    coef : dict
        Primed hydrodynamic derivatives (keys as in :data:`SDV_COEFFICIENTS`; missing keys are 0).
    bow_rudder : str
        ``"mirror"`` (default): the bow rudder gets the stern rudder's side force ``Y'dr`` at the arm
        ``+bow_rudder_arm_frac * L`` (forward of the centre), so ``N'db = arm * Y'dr > 0`` opposes the stern
        rudder's ``N'dr < 0``: driving bow = -stern (as the thesis's firmware does) cancels the side forces
        and adds the yaw moments, turning the same way as the stern rudder alone, only harder.
        ``"drag_only"``: the SDV sources' bow rudder, which has drag ``X'dbdb/2`` only.
    bow_rudder_arm_frac : float
        Bow rudder arm / L (0.283, the NPS AUV II ratio).
    crossflow : bool
        Strip-theory cross-flow drag on or off.
    xf_x_ft, xf_h_ft, xf_b_ft, xf_w_ft : tuple of float
        Cross-flow stations, hull height (with ``Cdy``), hull breadth (with ``Cdz``) and integration weights.
    Cdy, Cdz : float
        Cross-flow drag coefficients.
    propulsion : bool
        Propeller on (the axial force ``q2 Cd0 (c^2 n|n| - u|u|)``) or off.
    c_fps_per_rpm, Cd0 : float
        Steady speed per RPM (u = c n in straight flight) and the effective drag coefficient.
    prop_wash : bool
        The SDV propeller-wash factor epsilon on the ``...n`` derivatives (0 at trim).
    Ct1 : float
        Thrust coefficient at eta_p = 1 in the epsilon formula (SDV basis 0.008 L^2/2 with L = 5.3 m: 0.1124,
        kept as a nondimensional constant; reference section 6.7).
    """

    name: str = "nps_auv"
    L_ft: float = 7.0
    rho_slug_ft3: float = 1.94
    g_fps2: float = 32.174
    m_slug: float = 0.0
    W_lb: float = 0.0
    B_lb: float = 0.0
    xG_ft: float = 0.0
    yG_ft: float = 0.0
    zG_ft: float = 0.0864
    xB_ft: float = 0.0
    yB_ft: float = 0.0
    zB_ft: float = 0.0
    Ix: float = 0.0
    Iy: float = 0.0
    Iz: float = 0.0
    Ixy: float = 0.0
    Iyz: float = 0.0
    Ixz: float = 0.0
    coef: dict = field(default_factory=dict)
    bow_rudder: str = "mirror"
    bow_rudder_arm_frac: float = BOW_RUDDER_ARM_FRACTION
    crossflow: bool = True
    xf_x_ft: tuple = ()
    xf_h_ft: tuple = ()
    xf_b_ft: tuple = ()
    xf_w_ft: tuple = ()
    Cdy: float = 0.5
    Cdz: float = 0.6
    propulsion: bool = True
    c_fps_per_rpm: float = 0.0045804
    Cd0: float = 0.022164
    prop_wash: bool = True
    Ct1: float = 0.1124

    def __post_init__(self):
        if self.bow_rudder not in ("mirror", "drag_only"):
            raise ValueError(f"bow_rudder must be 'mirror' or 'drag_only', not {self.bow_rudder!r}")
        n = len(self.xf_x_ft)
        if not (len(self.xf_h_ft) == len(self.xf_b_ft) == len(self.xf_w_ft) == n):
            raise ValueError("cross-flow station tables must have equal lengths")
        unknown = set(self.coef) - set(SDV_COEFFICIENTS)
        if unknown:
            raise ValueError(f"unknown hydrodynamic coefficients: {sorted(unknown)}")
        object.__setattr__(self, "_d", _Derived(self))

    # convenience
    @property
    def minv(self) -> np.ndarray:
        """Inverse of the 6x6 mass matrix (read-only copy)."""
        return self._d.minv.copy()

    @property
    def mass_matrix(self) -> np.ndarray:
        """The 6x6 rigid-body plus added-mass matrix."""
        return self._d.mass.copy()

    @property
    def rigid_mass_matrix(self) -> np.ndarray:
        """The 6x6 rigid-body mass matrix (kinetic energy is 1/2 nu^T M_RB nu)."""
        return self._d.mass_rb.copy()


class _Derived:
    """Dimensional constants computed once per parameter set."""

    def __init__(self, p: AuvParams):
        c = {k: 0.0 for k in SDV_COEFFICIENTS}
        c.update(p.coef)
        L = p.L_ft
        half_rho = 0.5 * p.rho_slug_ft3
        q2, q3, q4, q5 = half_rho * L ** 2, half_rho * L ** 3, half_rho * L ** 4, half_rho * L ** 5
        self.q2, self.q3, self.q4, self.q5 = q2, q3, q4, q5
        self.half_rho = half_rho
        m = p.m_slug
        xG, yG, zG = p.xG_ft, p.yG_ft, p.zG_ft
        self.m, self.xG, self.yG, self.zG = m, xG, yG, zG
        self.Ix, self.Iy, self.Iz = p.Ix, p.Iy, p.Iz
        self.Ixy, self.Iyz, self.Ixz = p.Ixy, p.Iyz, p.Ixz
        self.WmB = p.W_lb - p.B_lb
        W, B = p.W_lb, p.B_lb
        self.xGB = xG * W - p.xB_ft * B
        self.yGB = yG * W - p.yB_ft * B
        self.zGB = zG * W - p.zB_ft * B
        # dimensional hydrodynamic coefficients, grouped by the q_k each multiplies
        # surge
        self.X3 = (q3 * c["Xvr"], q3 * c["Xwq"], q3 * c["Xvp"])
        self.X4 = (q4 * c["Xqq"], q4 * c["Xrr"], q4 * c["Xpr"], q4 * c["Xpp"])
        self.X2 = (q2 * c["Xvv"], q2 * c["Xww"])
        self.Xc3 = (q3 * c["Xrdr"], q3 * c["Xqds"], q3 * c["Xqdb2"])
        self.Xc2 = (q2 * c["Xvdr"], q2 * c["Xwds"], q2 * c["Xwdb2"], q2 * c["Xdsds"], q2 * c["Xdbdb2"],
                    q2 * c["Xdrdr"])
        self.Xn = (q3 * c["Xqdsn"], q2 * c["Xwdsn"], q2 * c["Xdsdsn"])
        # sway
        self.Y2 = (q2 * c["Yv"], q2 * c["Yvw"])
        self.Y3 = (q3 * c["Yp"], q3 * c["Yr"], q3 * c["Yvq"], q3 * c["Ywp"], q3 * c["Ywr"])
        self.Y4 = (q4 * c["Ypq"], q4 * c["Yqr"])
        self.Ydr = q2 * c["Ydr"]
        # heave
        self.Z2 = (q2 * c["Zw"], q2 * c["Zvv"])
        self.Z3 = (q3 * c["Zq"], q3 * c["Zvp"], q3 * c["Zvr"])
        self.Z4 = (q4 * c["Zpp"], q4 * c["Zpr"], q4 * c["Zrr"])
        self.Zc = (q2 * c["Zds"], q2 * c["Zdb2"])
        self.Zn = (q3 * c["Zqn"], q2 * c["Zwn"], q2 * c["Zdsn"])
        # roll
        self.K3 = (q3 * c["Kv"], q3 * c["Kvw"])
        self.K4 = (q4 * c["Kp"], q4 * c["Kr"], q4 * c["Kvq"], q4 * c["Kwp"], q4 * c["Kwr"])
        self.K5 = (q5 * c["Kpq"], q5 * c["Kqr"])
        self.Kn = q4 * c["Kpn"]
        self.Kc = (q3 * c["Kprop"], q3 * c["Kdb2"])
        # pitch
        self.M3 = (q3 * c["Muw"], q3 * c["Mvv"])
        self.M4 = (q4 * c["Muq"], q4 * c["Mvp"], q4 * c["Mvr"])
        self.M5 = (q5 * c["Mpp"], q5 * c["Mpr"], q5 * c["Mrr"])
        self.Mn = (q4 * c["Mqn"], q3 * c["Mwn"], q3 * c["Mdsn"])
        self.Mc = (q3 * c["Mds"], q3 * c["Mdb2"])
        # yaw
        self.N3 = (q3 * c["Nv"], q3 * c["Nvw"])
        self.N4 = (q4 * c["Np"], q4 * c["Nr"], q4 * c["Nvq"], q4 * c["Nwp"], q4 * c["Nwr"])
        self.N5 = (q5 * c["Npq"], q5 * c["Nqr"])
        self.Nc = (q3 * c["Nprop"], q3 * c["Ndr"])
        # bow rudder (documented assumption, see AuvParams.bow_rudder)
        if p.bow_rudder == "mirror":
            self.Ydb = q2 * c["Ydr"]
            self.Ndb = q3 * p.bow_rudder_arm_frac * c["Ydr"]
        else:
            self.Ydb = 0.0
            self.Ndb = 0.0
        # cross-flow
        self.crossflow = bool(p.crossflow) and len(p.xf_x_ft) > 0
        self.xf = tuple(zip(p.xf_x_ft, (p.Cdy * h for h in p.xf_h_ft), (p.Cdz * b for b in p.xf_b_ft),
                            p.xf_w_ft))
        # propulsion
        self.propulsion = bool(p.propulsion)
        self.prop_k = q2 * p.Cd0
        self.prop_c = p.c_fps_per_rpm
        self.prop_wash = bool(p.prop_wash)
        self.Ct1 = p.Ct1
        self.eps_den = math.sqrt(p.Ct1 + 1.0) - 1.0
        # mass matrices
        mrb = np.array([
            [m, 0, 0, 0, m * zG, -m * yG],
            [0, m, 0, -m * zG, 0, m * xG],
            [0, 0, m, m * yG, -m * xG, 0],
            [0, -m * zG, m * yG, p.Ix, -p.Ixy, -p.Ixz],
            [m * zG, 0, -m * xG, -p.Ixy, p.Iy, -p.Iyz],
            [-m * yG, m * xG, 0, -p.Ixz, -p.Iyz, p.Iz],
        ], dtype=float)
        ma = np.array([
            [-q3 * c["Xudot"], 0, 0, 0, 0, 0],
            [0, -q3 * c["Yvdot"], 0, -q4 * c["Ypdot"], 0, -q4 * c["Yrdot"]],
            [0, 0, -q3 * c["Zwdot"], 0, -q4 * c["Zqdot"], 0],
            [0, -q4 * c["Kvdot"], 0, -q5 * c["Kpdot"], 0, -q5 * c["Krdot"]],
            [0, 0, -q4 * c["Mwdot"], 0, -q5 * c["Mqdot"], 0],
            [0, -q4 * c["Nvdot"], 0, -q5 * c["Npdot"], 0, -q5 * c["Nrdot"]],
        ], dtype=float)
        self.mass_rb = mrb
        self.mass = mrb + ma
        self.minv = np.linalg.inv(self.mass)
        self.minv_rows = tuple(tuple(float(v) for v in row) for row in self.minv)


def _sdv_crossflow_stations(L_ft: float):
    """MSS strip layout: 11 stations, spacing L/10, both ends included, h = b = L/10."""
    x = tuple(float(v) for v in np.linspace(-0.5 * L_ft, 0.5 * L_ft, 11))
    hb = (0.1 * L_ft,) * 11
    w = (0.1 * L_ft,) * 11
    return x, hb, hb, w


def nps_auv(zG_ft: float = 0.0864, bow_rudder: str = "mirror", crossflow: bool = True,
            prop_wash: bool = True, rho_slug_ft3: float = 1.94, g_fps2: float = 32.174) -> AuvParams:
    """The thesis's seven-foot NPS AUV: the SDV model scaled to L = 7 ft (reference section 3a).

    Parameters
    ----------
    zG_ft : float
        Centre-of-gravity depth below the centre of buoyancy: 0.0864 (default; matches the thesis's
        depth-rate DC gain 2.080 ft/s per rad) or 0.0806 (pure geometric scaling of the SDV, DC 2.265).
    bow_rudder : {"mirror", "drag_only"}
        Bow-rudder yaw authority assumption, see :class:`AuvParams`.
    crossflow, prop_wash : bool
        Switch the cross-flow drag and the propeller-wash terms.
    rho_slug_ft3, g_fps2 : float
        Water density and gravity (with W = B = m g the dynamics do not depend on rho).

    Returns
    -------
    AuvParams
        W = B = m g, xG = xB = 0, c = 0.0045804 ft/s per RPM and Cd0 = 0.022164 (reproduce the thesis surge fit).
    """
    L = 7.0
    half_rho = 0.5 * rho_slug_ft3
    q3, q5 = half_rho * L ** 3, half_rho * L ** 5
    m = _SDV_M_PRIME * q3
    W = m * g_fps2
    x, h, b, w = _sdv_crossflow_stations(L)
    return AuvParams(
        name="nps_auv", L_ft=L, rho_slug_ft3=rho_slug_ft3, g_fps2=g_fps2, m_slug=m, W_lb=W, B_lb=W,
        zG_ft=zG_ft, Ix=_SDV_IX_PRIME * q5, Iy=_SDV_IYZ_PRIME * q5, Iz=_SDV_IYZ_PRIME * q5,
        Ixy=_SDV_IPROD_PRIME * q5, Iyz=_SDV_IPROD_PRIME * q5, Ixz=_SDV_IPROD_PRIME * q5,
        coef=dict(SDV_COEFFICIENTS), bow_rudder=bow_rudder, crossflow=crossflow,
        xf_x_ft=x, xf_h_ft=h, xf_b_ft=b, xf_w_ft=w, propulsion=True,
        c_fps_per_rpm=0.0045804, Cd0=0.022164, prop_wash=prop_wash, Ct1=0.1124,
    )


def rigid_body_only(base: AuvParams | None = None) -> AuvParams:
    """``base`` (default :func:`nps_auv`) with every hydrodynamic derivative, added mass, cross-flow drag,
    propulsion and restoring force removed: a free rigid body whose kinetic energy must be conserved."""
    base = nps_auv() if base is None else base
    return dataclasses.replace(base, name=base.name + "_rigid", coef={}, W_lb=0.0, B_lb=0.0,
                               crossflow=False, propulsion=False, prop_wash=False)


def kinetic_energy(params: AuvParams, x) -> float:
    """Rigid-body kinetic energy 1/2 nu^T M_RB nu (ft lb) of state ``x``."""
    nu = np.asarray(x, dtype=float)[:6]
    return 0.5 * float(nu @ params._d.mass_rb @ nu)


def auv_derivatives(params: AuvParams, x, u_act, out=None, current_ned_fps=None):
    """State derivative of the NPS AUV.

    Parameters
    ----------
    params : AuvParams
    x : array_like, shape (12,)
        [u v w p q r x y z phi theta psi] (ft/s, rad/s, ft, rad).
    u_act : array_like, shape (5,)
        Actual [stern rudder, bow rudder, stern planes, bow planes, shaft RPM] (rad, RPM). Not limited here.
    out : ndarray, shape (12,), optional
        Written in place and returned.
    current_ned_fps : sequence of 3 float, optional
        Constant earth-frame water current added to the position rates.

    Returns
    -------
    ndarray, shape (12,)
    """
    d = params._d
    if out is None:
        out = np.empty(12)
    u, v, w, p, q, r = float(x[0]), float(x[1]), float(x[2]), float(x[3]), float(x[4]), float(x[5])
    phi, th, psi = float(x[9]), float(x[10]), float(x[11])
    dr, db, ds, dbow, n = float(u_act[0]), float(u_act[1]), float(u_act[2]), float(u_act[3]), float(u_act[4])
    dbp = 2.0 * dbow  # (dbp + dbs): both bow planes follow the one bow-planes command

    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(th), math.cos(th)
    sps, cps = math.sin(psi), math.cos(psi)
    m, xG, yG, zG = d.m, d.xG, d.yG, d.zG
    Ix, Iy, Iz, Ixy, Iyz, Ixz = d.Ix, d.Iy, d.Iz, d.Ixy, d.Iyz, d.Ixz
    uu = u * u

    # propulsion: net axial force and propeller-wash factor epsilon (0 at trim, eta_p = 1)
    if d.propulsion:
        cn = d.prop_c * n
        Xprop = d.prop_k * (cn * abs(cn) - u * abs(u))
        if d.prop_wash and abs(u) > 1e-3:
            eta = cn / u
            Ct = d.Ct1 * abs(eta) * eta
            sgn = (1.0 if n >= 0.0 else -1.0) * (1.0 if u >= 0.0 else -1.0)
            eps = -1.0 + sgn * (math.sqrt(max(Ct + 1.0, 0.0)) - 1.0) / d.eps_den
        else:
            eps = 0.0
    else:
        Xprop = 0.0
        eps = 0.0

    # cross-flow drag (strip theory), physically consistent signs (reference section 2)
    Ycf = Zcf = Mcf = Ncf = 0.0
    if d.crossflow:
        for xs, ch, cb, wt in d.xf:
            vx = v + xs * r
            wx = w - xs * q
            ucf = math.sqrt(vx * vx + wx * wx)
            if ucf > 1e-9:
                dd = (ch * vx * vx + cb * wx * wx) * wt / ucf
                Ycf -= dd * vx
                Zcf -= dd * wx
                Mcf += dd * wx * xs
                Ncf -= dd * vx * xs
        hr = d.half_rho
        Ycf *= hr
        Zcf *= hr
        Mcf *= hr
        Ncf *= hr

    # surge
    X3, X4, X2, Xc3, Xc2, Xn = d.X3, d.X4, d.X2, d.Xc3, d.Xc2, d.Xn
    fX = (m * (v * r - w * q + xG * (q * q + r * r) - yG * p * q - zG * p * r)
          + X3[0] * v * r + X3[1] * w * q + X3[2] * v * p
          + X4[0] * q * q + X4[1] * r * r + X4[2] * p * r + X4[3] * p * p
          + X2[0] * v * v + X2[1] * w * w
          - d.WmB * sth
          + Xc3[0] * u * r * dr + (Xc3[1] * ds + Xc3[2] * dbp) * u * q
          + Xc2[0] * u * v * dr + (Xc2[1] * ds + Xc2[2] * dbp) * u * w
          + (Xc2[3] * ds * ds + Xc2[4] * db * db + Xc2[5] * dr * dr) * uu
          + eps * (Xn[0] * u * q * ds + Xn[1] * u * w * ds + Xn[2] * uu * ds * ds)
          + Xprop)
    # sway
    Y2, Y3, Y4 = d.Y2, d.Y3, d.Y4
    fY = (-m * (u * r - w * p + xG * p * q - yG * (p * p + r * r) + zG * q * r)
          + Y2[0] * u * v + Y2[1] * v * w
          + Y3[0] * u * p + Y3[1] * u * r + Y3[2] * v * q + Y3[3] * w * p + Y3[4] * w * r
          + Y4[0] * p * q + Y4[1] * q * r
          + d.WmB * cth * sph
          + (d.Ydr * dr + d.Ydb * db) * uu + Ycf)
    # heave
    Z2, Z3, Z4, Zc, Zn = d.Z2, d.Z3, d.Z4, d.Zc, d.Zn
    fZ = (-m * (v * p - u * q + xG * p * r + yG * q * r - zG * (p * p + q * q))
          + Z2[0] * u * w + Z2[1] * v * v
          + Z3[0] * u * q + Z3[1] * v * p + Z3[2] * v * r
          + Z4[0] * p * p + Z4[1] * p * r + Z4[2] * r * r
          + d.WmB * cth * cph
          + (Zc[0] * ds + Zc[1] * dbp) * uu
          + eps * (Zn[0] * u * q + Zn[1] * u * w + Zn[2] * uu * ds)
          + Zcf)
    # roll
    K3, K4, K5, Kc = d.K3, d.K4, d.K5, d.Kc
    fK = ((Iy - Iz) * q * r - Ixy * p * r - Iyz * (r * r - q * q) + Ixz * p * q
          - m * (yG * (v * p - u * q) - zG * (u * r - w * p))
          + K3[0] * u * v + K3[1] * v * w
          + K4[0] * u * p + K4[1] * u * r + K4[2] * v * q + K4[3] * w * p + K4[4] * w * r
          + K5[0] * p * q + K5[1] * q * r
          + d.yGB * cth * cph - d.zGB * cth * sph
          + eps * d.Kn * u * p + Kc[0] * uu + Kc[1] * uu * dbp)
    # pitch
    M3, M4, M5, Mn, Mc = d.M3, d.M4, d.M5, d.Mn, d.Mc
    fM = ((Iz - Ix) * p * r + Ixy * q * r - Iyz * p * q - Ixz * (p * p - r * r)
          + m * (xG * (v * p - u * q) - zG * (w * q - v * r))
          + M3[0] * u * w + M3[1] * v * v
          + M4[0] * u * q + M4[1] * v * p + M4[2] * v * r
          + M5[0] * p * p + M5[1] * p * r + M5[2] * r * r
          - d.xGB * cth * cph - d.zGB * sth
          + eps * (Mn[0] * u * q + Mn[1] * u * w + Mn[2] * uu * ds)
          + (Mc[0] * ds + Mc[1] * dbp) * uu + Mcf)
    # yaw
    N3, N4, N5, Nc = d.N3, d.N4, d.N5, d.Nc
    fN = ((Ix - Iy) * p * q + Ixy * (p * p - q * q) + Iyz * p * r - Ixz * q * r
          - m * (xG * (u * r - w * p) - yG * (w * q - v * r))
          + N3[0] * u * v + N3[1] * v * w
          + N4[0] * u * p + N4[1] * u * r + N4[2] * v * q + N4[3] * w * p + N4[4] * w * r
          + N5[0] * p * q + N5[1] * q * r
          + d.xGB * cth * sph + d.yGB * sth
          + Nc[0] * uu + (Nc[1] * dr + d.Ndb * db) * uu + Ncf)

    # accelerations: nu_dot = M^-1 f
    for i, row in enumerate(d.minv_rows):
        out[i] = row[0] * fX + row[1] * fY + row[2] * fZ + row[3] * fK + row[4] * fM + row[5] * fN

    # kinematics (zyx Euler angles)
    xd = cps * cth * u + (cps * sth * sph - sps * cph) * v + (sps * sph + cps * cph * sth) * w
    yd = sps * cth * u + (cps * cph + sph * sth * sps) * v + (sth * sps * cph - cps * sph) * w
    zd = -sth * u + cth * sph * v + cth * cph * w
    if current_ned_fps is not None:
        xd += current_ned_fps[0]
        yd += current_ned_fps[1]
        zd += current_ned_fps[2]
    out[6] = xd
    out[7] = yd
    out[8] = zd
    tth = sth / cth
    out[9] = p + sph * tth * q + cph * tth * r
    out[10] = cph * q - sph * r
    out[11] = (sph * q + cph * r) / cth
    return out


def trim_rpm(params: AuvParams, speed_fps: float) -> float:
    """Shaft RPM that holds ``speed_fps`` straight and level (root of the surge acceleration).

    Parameters
    ----------
    params : AuvParams
        Vehicle parameters (with propulsion).
    speed_fps : float
        Trim speed, ft/s (> 0).

    Returns
    -------
    float
        Shaft RPM (Brent's method to ~1e-13 RPM); ValueError for a bad speed or no propulsion.
    """
    if not (math.isfinite(speed_fps) and speed_fps > 0.0):
        raise ValueError(f"trim speed must be a positive number of ft/s, got {speed_fps!r}")
    if not params.propulsion or params.c_fps_per_rpm <= 0.0:
        raise ValueError("the parameter set has no propulsion")
    x = np.zeros(12)
    x[0] = speed_fps
    ua = np.zeros(5)
    buf = np.empty(12)

    def udot(n):
        ua[4] = n
        return auv_derivatives(params, x, ua, buf)[0]

    n_guess = speed_fps / params.c_fps_per_rpm
    lo, hi = 0.5 * n_guess, 2.0 * n_guess
    return float(optimize.brentq(udot, lo, hi, xtol=1e-13, rtol=4 * np.finfo(float).eps, maxiter=200))


class AuvPlant:
    """The NPS AUV with actuators, integrated at a fixed step.

    Parameters
    ----------
    params : AuvParams, optional
        Default :func:`nps_auv`.
    x0 : array_like, shape (12,), optional
        Initial state; default straight and level at ``speed_fps``.
    speed_fps : float
        Initial trim speed when ``x0`` is not given (2 ft/s).
    actuators : sim_plant.actuators.ActuatorModel, optional
        Default: an ``ActuatorModel`` (thesis limits, no lag, ``strict=True``) initialised at trim.
    h_max_s : float
        Largest RK4 sub-step; ``step(dt)`` uses ceil(dt / h_max_s) equal sub-steps.
    current_ned_fps : sequence of 3 float, optional
        Constant earth-frame water current.

    Notes
    -----
    ``command(u_cmd)`` hands a commanded input to the actuator model; ``step(dt)`` advances the actuators and
    the vehicle by one control period. ``x`` is the state (updated in place), ``t`` the time in s.
    """

    def __init__(self, params: AuvParams | None = None, x0=None, speed_fps: float = 2.0, actuators=None,
                 h_max_s: float = 0.05, current_ned_fps=None):
        self.params = nps_auv() if params is None else params
        if x0 is None:
            x0 = np.zeros(12)
            x0[0] = speed_fps
            n0 = trim_rpm(self.params, speed_fps)
        else:
            n0 = None
        self.x = np.array(x0, dtype=float).reshape(12)
        if actuators is None:
            init = np.zeros(5)
            init[4] = n0 if n0 is not None else 110.0
            actuators = ActuatorModel(initial=init)
        self.actuators = actuators
        if h_max_s <= 0.0:
            raise ValueError("h_max_s must be positive")
        self.h_max_s = float(h_max_s)
        self.current_ned_fps = None if current_ned_fps is None else tuple(float(c) for c in current_ned_fps)
        self.t = 0.0
        self._u = np.zeros(5)
        p, cur, ua = self.params, self.current_ned_fps, self._u

        def f(t, x, out):
            return auv_derivatives(p, x, ua, out, cur)

        self._rk4 = Rk4(f, 12)

    def command(self, u_cmd):
        """Pass a commanded input [rad, rad, rad, rad, RPM] to the actuator model (validated there)."""
        return self.actuators.command(u_cmd)

    def step(self, dt: float):
        """Advance by ``dt`` seconds: actuators and RK4 sub-steps (actuator held over each sub-step)."""
        nsub = max(1, int(math.ceil(dt / self.h_max_s - 1e-9)))
        h = dt / nsub
        for _ in range(nsub):
            self._u[:] = self.actuators.update(h)
            self._rk4.step(self.t, self.x, h)
            self.t += h
        return self.x

    def derivatives(self, out=None):
        """State derivative at the current state and actual actuator positions."""
        return auv_derivatives(self.params, self.x, self.actuators.actual, out, self.current_ned_fps)
