"""Hybrid (discrete-continuous) model of the torsional line.

Every shaft macro-element keeps its continuously distributed properties
(eq. 1); rigid bodies and coupling hubs are lumped at element ends and
couplings are massless springs (the angle jumps across them).  For the
eigenproblem the forcing and viscous terms are dropped, and separation of
variables gives in macro-element i (local coordinate xi in [0, l_i])

    Theta_i(xi) = A_i cos(kappa_i xi) + B_i sin(kappa_i xi),
    kappa_i = omega sqrt(rho (J_Ei + J_Ii) / (G_i J_Ei)).

Conformity (2a) and the dynamic boundary conditions (2b) make the
homogeneous system C(omega) D = 0 (eq. 3) for the coefficients D.  It is
solved here in its transfer-matrix form: the state (Theta, T = G J_E Theta')
is carried from the free left end (Theta = 1, T = 0) across each
macro-element, rigid body and coupling, and the natural frequencies are the
zeros of the torque left over at the free right end,

    F(omega) = T_end(omega) / (omega^2 I_total),

which is the determinant of C(omega) up to a non-vanishing factor, is an
entire function of omega (no poles) and equals -1 at omega = 0, so the
rigid-body root is divided out.  Roots are isolated with the
Wittrick-Williams count (the number of natural frequencies below omega from
the sign count of the dynamic stiffness matrix plus the clamped-clamped
modes of each macro-element), so none is missed or duplicated however
closely spaced, and each is then refined with brentq on F.

Units: x in m, omega in rad/s, Theta dimensionless (rad per unit modal
coordinate), torques in N m per unit modal coordinate, gamma^2 in kg m^2.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np

from .linear import LinearLine
from .rig import Chain, Rig, build_chain

DEFAULT_MODAL_FMAX_HZ = 1500.0


@dataclass(frozen=True)
class Mode:
    """One eigenmode of the hybrid model.

    Attributes
    ----------
    omega : natural circular frequency [rad/s].
    theta : (n_nodes,) Theta at the nodes (normalised max |Theta| = 1).
    torque : (n_nodes,) G J_E Theta' just right of each node [N m].
    gamma2 : modal mass gamma_m^2 [kg m^2].
    """

    omega: float
    theta: np.ndarray
    torque: np.ndarray
    gamma2: float


def _sin_over_k(k: float, xi):
    """sin(k xi) / k, with the limit xi for k -> 0."""
    return xi * np.sinc(k * np.asarray(xi) / math.pi)


@dataclass(frozen=True)
class HybridModel:
    """Hybrid model of a rig; build with ``build(rig)``.

    Attributes
    ----------
    rig : the rig description.
    chain : nodes and links of the line.
    """

    rig: Rig
    chain: Chain
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    # ---------------------------------------------------------------- state
    def _propagate(self, omega: float, keep: bool = False):
        """Carry (Theta, T) from the free left end to the right end.

        Returns T at the free right end, or (theta, torque) at every node
        (torque just right of the node) when ``keep``.
        """
        ch = self.chain
        w2 = omega * omega
        th = 1.0
        t = -w2 * ch.inertia_kgm2[0] * th  # eq. 2b at the free left end
        ths, ts = [th], [t]
        for n, link in enumerate(ch.links):
            if link.kind == "shaft":
                gj = link.torsional_rigidity
                k = omega * link.wave_number_factor()
                l = link.length_m
                c, s_k = math.cos(k * l), float(_sin_over_k(k, l))
                th, t = c * th + s_k * t / gj, -gj * k * k * s_k * th + c * t
            else:
                th = th + t / link.stiffness_nm_rad
            t = t - w2 * ch.inertia_kgm2[n + 1] * th  # eq. 2b at node n + 1
            ths.append(th)
            ts.append(t)
        if keep:
            return np.array(ths), np.array(ts)
        return t

    def characteristic_function(self, omega: float) -> float:
        """F(omega) = T_end / (omega^2 I_total): zero at the elastic natural
        frequencies, -1 at omega = 0 (dimensionless)."""
        if omega == 0.0:
            return -1.0
        return self._propagate(omega) / (omega * omega * self.rig.total_inertia_kgm2)

    def count_below(self, omega: float) -> int:
        """Number of natural frequencies (rigid mode included) below omega.

        Wittrick-Williams: J = J_0 + s{K(omega)}, with J_0 the sum over the
        macro-elements of their clamped-clamped modes below omega
        (floor(kappa l / pi)) and s the number of negative pivots of the
        tridiagonal dynamic stiffness matrix of the nodes.
        """
        if omega <= 0.0:
            return 0
        ch = self.chain
        w2 = omega * omega
        diag = [-w2 * i for i in ch.inertia_kgm2]
        off = []
        j0 = 0
        for n, link in enumerate(ch.links):
            if link.kind == "shaft":
                gj = link.torsional_rigidity
                kl = omega * link.wave_number_factor() * link.length_m
                j0 += int(math.floor(kl / math.pi))
                s = math.sin(kl)
                if abs(s) < 1e-13:
                    s = math.copysign(1e-13, s if s != 0 else 1.0)
                a = gj * (kl / link.length_m) / s
                kd, ko = a * math.cos(kl), -a
            else:
                kd, ko = link.stiffness_nm_rad, -link.stiffness_nm_rad
            diag[n] += kd
            diag[n + 1] += kd
            off.append(ko)
        neg = 0
        d = diag[0]
        scale = max(abs(x) for x in diag) or 1.0
        for n in range(len(diag)):
            if n > 0:
                d = diag[n] - off[n - 1] ** 2 / d
            if d == 0.0:
                d = -1e-300 * scale
            if d < 0:
                neg += 1
        return j0 + neg

    # ------------------------------------------------------------ frequencies
    def natural_frequencies(self, f_max_hz: float) -> np.ndarray:
        """All natural frequencies up to ``f_max_hz`` [rad/s], ascending, the
        rigid-body mode (0) first."""
        w_max = 2.0 * math.pi * float(f_max_hz)
        key = ("roots", w_max)
        if key not in self._cache:
            # start just above the rigid-body root, where the count is 1
            # (at much smaller omega the pivots lose omega^2 I to rounding)
            lo = 1e-9 * w_max
            while self.count_below(lo) != 1 and lo < w_max:
                lo *= 4.0
            roots = [0.0]
            self._isolate(lo, w_max, 1, self.count_below(w_max), roots)
            self._cache[key] = np.array(sorted(roots))
        return self._cache[key].copy()

    def _isolate(self, a, b, na, nb, out):
        n = nb - na
        if n <= 0:
            return
        if n == 1 or (b - a) <= 1e-13 * b:
            if n == 1:
                fa, fb = self.characteristic_function(a), self.characteristic_function(b)
                if fa == 0.0:
                    out.append(a)
                elif fb == 0.0:
                    out.append(b)
                elif fa * fb < 0:
                    from scipy.optimize import brentq  # lazy: heavy import
                    out.append(brentq(self.characteristic_function, a, b,
                                      xtol=1e-13 * b, rtol=1e-15, maxiter=200))
                else:  # numerically degenerate bracket: fall back on bisection
                    while (b - a) > 1e-14 * b:
                        m = 0.5 * (a + b)
                        if self.count_below(m) > na:
                            b = m
                        else:
                            a = m
                    out.append(0.5 * (a + b))
            else:
                out.extend([0.5 * (a + b)] * n)
            return
        m = 0.5 * (a + b)
        nm = self.count_below(m)
        self._isolate(a, m, na, nm, out)
        self._isolate(m, b, nm, nb, out)

    def omega(self, m: int) -> float:
        """Natural frequency of mode m (0 = rigid-body mode) [rad/s]."""
        f = 2000.0
        while True:
            w = self._cache.get(("all", f))
            if w is None:
                w = self.natural_frequencies(f)
                self._cache[("all", f)] = w
            if len(w) > m:
                return float(w[m])
            f *= 2.0

    # ------------------------------------------------------------------ modes
    def mode(self, m: int) -> Mode:
        """Eigenmode m (0 = rigid-body mode), normalised max |Theta| = 1."""
        key = ("mode", m)
        if key in self._cache:
            return self._cache[key]
        w = self.omega(m)
        th, t = self._propagate(w, keep=True)
        peak = self._peak(w, th, t)
        th, t = th / peak, t / peak
        mode = Mode(w, th, t, 0.0)
        g2 = self._inner(mode, mode, "mass")
        mode = Mode(w, th, t, g2)
        self._cache[key] = mode
        return mode

    def _peak(self, w, th, t) -> float:
        """Signed value of Theta of largest magnitude over the line."""
        cand = list(th)
        for n, link in enumerate(self.chain.links):
            if link.kind != "shaft" or w == 0.0:
                continue
            k = w * link.wave_number_factor()
            a, b = th[n], t[n] / (link.torsional_rigidity * k)
            # extrema of a cos(k xi) + b sin(k xi): k xi = atan2(b, a) + j pi
            phi = math.atan2(b, a)
            kl = k * link.length_m
            for j in range(int(math.floor(-phi / math.pi)),
                           int(math.ceil((kl - phi) / math.pi)) + 1):
                z = phi + j * math.pi
                if 0.0 <= z <= kl:
                    cand.append(a * math.cos(z) + b * math.sin(z))
        cand = np.array(cand)
        return float(cand[np.argmax(np.abs(cand))])

    def _locate(self, x):
        x = np.atleast_1d(np.asarray(x, dtype=float))
        xs = np.asarray(self.chain.x_m)
        idx = np.clip(np.searchsorted(xs, x, side="right") - 1, 0,
                      len(self.chain.links) - 1)
        return x, idx, x - xs[idx]

    def _eval(self, m: int, x, what: str):
        return self._eval_mode(self.mode(m), x, what)

    def eigenfunction(self, m: int, x) -> np.ndarray:
        """Theta_m(x) (dimensionless, max |Theta_m| = 1); x in m, any shape
        flattened.  Inside a coupling of non-zero length Theta is linear."""
        return self._eval(m, x, "theta")

    def torque_shape(self, m: int, x) -> np.ndarray:
        """Modal elastic torque G J_E Theta'_m(x) [N m per unit modal
        coordinate]; inside a coupling its spring torque."""
        return self._eval(m, x, "torque")

    def slope(self, m: int, x) -> np.ndarray:
        """Theta'_m(x) [1/m]."""
        return self._eval(m, x, "slope")

    def modal_mass(self, m: int) -> float:
        """gamma_m^2 = int rho (J_E + J_I) Theta_m^2 dx + sum I_0 Theta_m^2
        [kg m^2] (hub inertias included)."""
        return self.mode(m).gamma2

    # ---------------------------------------------------------- projections
    def _gauss(self, link, n_modes_max_w):
        k = n_modes_max_w * link.wave_number_factor() * link.length_m
        npts = int(12 + 3 * k)
        g, wts = _leggauss(npts)
        xi = 0.5 * link.length_m * (g + 1.0)
        return link.x_start_m + xi, 0.5 * link.length_m * wts

    def _inner(self, a: Mode, b: Mode, what: str) -> float:
        """Inner products of two modes: "mass" (rho (J_E+J_I), I_0),
        "stiffness" (G J_E, k_c), "voigt" (tau G J_E), "damping" (c, d_c)."""
        return float(self._project([a, b], what)[0, 1])

    def _project(self, modes: list, what: str) -> np.ndarray:
        ch = self.chain
        n = len(modes)
        out = np.zeros((n, n))
        w_max = max(md.omega for md in modes)
        th_nodes = np.array([md.theta for md in modes])  # (n, nodes)
        if what == "mass":
            out += (th_nodes * np.asarray(ch.inertia_kgm2)) @ th_nodes.T
        for ln, link in enumerate(ch.links):
            if link.kind == "shaft":
                xq, wq = self._gauss(link, w_max)
                if what in ("mass", "damping"):
                    coef = (link.inertia_per_length if what == "mass"
                            else link.external_damping)
                    if coef == 0.0:
                        continue
                    v = np.array([self._eval_mode(md, xq, "theta") for md in modes])
                else:
                    coef = link.torsional_rigidity
                    if what == "voigt":
                        coef *= link.retardation_s
                    if coef == 0.0:
                        continue
                    v = np.array([self._eval_mode(md, xq, "slope") for md in modes])
                out += coef * (v * wq) @ v.T
            else:
                if what == "mass":
                    continue
                coef = {"stiffness": link.stiffness_nm_rad,
                        "damping": link.damping_nms_rad, "voigt": 0.0}[what]
                if coef == 0.0:
                    continue
                dth = th_nodes[:, ln + 1] - th_nodes[:, ln]
                out += coef * np.outer(dth, dth)
        return out

    def _eval_mode(self, mode: Mode, x, what: str) -> np.ndarray:
        """Theta ("theta"), Theta' ("slope") or G J_E Theta' ("torque") of a
        mode at the points x [m]."""
        x, idx, xi = self._locate(x)
        out = np.empty_like(x)
        for j, (n, z) in enumerate(zip(idx, xi)):
            link = self.chain.links[n]
            a, t = mode.theta[n], mode.torque[n]
            if link.kind == "shaft":
                gj = link.torsional_rigidity
                k = mode.omega * link.wave_number_factor()
                c = math.cos(k * z)
                s_k = float(_sin_over_k(k, z))
                if what == "theta":
                    out[j] = a * c + t * s_k / gj
                else:
                    tq = -gj * k * k * s_k * a + t * c
                    out[j] = tq if what == "torque" else tq / gj
            elif what == "theta":
                frac = z / link.length_m if link.length_m > 0 else 0.0
                out[j] = a + (mode.theta[n + 1] - a) * frac
            elif what == "torque":
                out[j] = t
            elif link.length_m > 0:
                out[j] = t / (link.stiffness_nm_rad * link.length_m)
            else:  # a jump: no finite slope
                out[j] = math.nan
        return out

    def projected_matrix(self, modes: list[int], what: str) -> np.ndarray:
        """Phi^T X Phi for X = "mass", "stiffness", "voigt" or "damping"
        (external c and coupling damping) over the given mode indices."""
        return self._project([self.mode(m) for m in modes], what)

    def mean_over(self, m: int, x0: float, x1: float) -> float:
        """Mean of Theta_m over the shaft parts of [x0, x1] (the generalised
        force of a unit torque spread uniformly there); Theta_m(x0) if the
        range has no shaft length (a point load)."""
        total = covered = 0.0
        xs = self.chain.x_m
        mode = self.mode(m)
        for n, link in enumerate(self.chain.links):
            a, b = max(x0, xs[n]), min(x1, xs[n + 1])
            if b <= a or link.kind != "shaft":
                continue
            k = mode.omega * link.wave_number_factor()
            g, wts = np.polynomial.legendre.leggauss(int(12 + 3 * k * (b - a)))
            xq = a + 0.5 * (b - a) * (g + 1.0)
            total += 0.5 * (b - a) * float(wts @ self._eval_link(mode, n, xq))
            covered += b - a
        if covered == 0.0:
            return float(self.eigenfunction(m, 0.5 * (x0 + x1))[0])
        return total / covered

    def _eval_link(self, mode: Mode, n: int, x) -> np.ndarray:
        """Theta of a mode at points x [m] of shaft link n."""
        link = self.chain.links[n]
        z = np.asarray(x) - self.chain.x_m[n]
        k = mode.omega * link.wave_number_factor()
        return (mode.theta[n] * np.cos(k * z)
                + mode.torque[n] * _sin_over_k(k, z) / link.torsional_rigidity)


def build(rig: Rig) -> HybridModel:
    """Hybrid model of ``rig``."""
    return HybridModel(rig, build_chain(rig))


@functools.lru_cache(maxsize=64)
def _leggauss(npts: int):
    """Gauss-Legendre nodes and weights on [-1, 1] (kept: the projections
    ask for the same few point counts thousands of times)."""
    g, w = np.polynomial.legendre.leggauss(npts)
    g.setflags(write=False)
    w.setflags(write=False)
    return g, w


def modal_line(rig: Rig, n_modes: int | None = None,
               f_max_hz: float | None = None) -> LinearLine:
    """The hybrid model's line in modal coordinates (kind "hybrid", eqs. 4 and 8).

    Parameters
    ----------
    rig : rig description.
    n_modes : number of modal coordinates *including* the rigid-body mode 0.
    f_max_hz : keep all modes up to this frequency [Hz] (default 1500 Hz when
        ``n_modes`` is not given either).

    Returns
    -------
    LinearLine with M = diag(gamma_m^2), K = diag(gamma_m^2 omega_m^2), C the
    projection of the Voigt (tau), external (c) and coupling damping (a full
    matrix), b_motor / b_tool the mean of Theta_m over the motor / tool
    segment, B_damper[m, j] = Theta_m(x_j), C_sensor[s, m] = Theta_m(x_s),
    S_k[g, m] = G J_E Theta'_m(x_g), S_c = tau S_k.
    """
    model = build(rig)
    if n_modes is None:
        w = model.natural_frequencies(f_max_hz if f_max_hz is not None
                                      else DEFAULT_MODAL_FMAX_HZ)
        n = len(w)
    else:
        if n_modes < 1:
            raise ValueError("n_modes must be >= 1 (the rigid-body mode)")
        n = int(n_modes)
        if f_max_hz is not None:
            n = min(n, len(model.natural_frequencies(f_max_hz)))
    idx = list(range(n))
    modes = [model.mode(m) for m in idx]
    omega = np.array([md.omega for md in modes])
    g2 = np.array([md.gamma2 for md in modes])
    C = model._project(modes, "voigt") + model._project(modes, "damping")
    C = 0.5 * (C + C.T)
    b_motor = np.array([model.mean_over(m, *rig.motor_segment) for m in idx])
    b_tool = np.array([model.mean_over(m, *rig.tool_segment) for m in idx])
    B = np.array([[float(model.eigenfunction(m, d.x_m)[0]) for d in rig.dampers]
                  for m in idx]).reshape(n, len(rig.dampers))
    Cs = np.array([[float(model.eigenfunction(m, s.x_m)[0]) for m in idx]
                   for s in rig.sensors]).reshape(len(rig.sensors), n)
    Sk = np.array([[float(model.torque_shape(m, g.x_m)[0]) for m in idx]
                   for g in rig.segments]).reshape(len(rig.segments), n)
    tau = np.array([_shaft_at(rig, g.x_m).retardation_s for g in rig.segments])
    return LinearLine(
        kind="hybrid", M=np.diag(g2), C=C, K=np.diag(g2 * omega ** 2),
        b_motor=b_motor, b_tool=b_tool, B_damper=B, C_sensor=Cs,
        S_k=Sk, S_c=tau[:, None] * Sk,
        sensor_names=tuple(s.name for s in rig.sensors),
        segment_names=tuple(g.name for g in rig.segments),
        damper_names=tuple(d.name for d in rig.dampers), omega=omega)


def _shaft_at(rig: Rig, x: float):
    for e in rig.elements:
        if e.kind == "shaft" and e.x_start_m <= x <= e.x_end_m:
            return e
    raise ValueError(f"x = {x} m is not on a shaft")
