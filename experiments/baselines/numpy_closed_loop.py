"""A straightforward NumPy closed loop of the paper's ellipse fuzzy PID, written from docs/model.md.

The speed baseline of ``experiments/benchmark.py``: what a careful engineer writes in NumPy
without JAX. It does not import ``jaxauv``; ``tests/test_baselines.py`` checks it computes the
same numbers as ``jaxauv.simulate``, so the benchmark compares equal computations.

Honest, not crippled: the batch is vectorised (each state component is an array of shape
(B,), contiguous), the time loop is Python, and everything loop-invariant is computed once
(the rule table's index sets, the 101-point output grids and their memberships, model
products). Both defuzzifiers of docs/model.md ('Fuzzy gain scheduler'): the 101-point
discrete centroid ("centroid") and the continuous centroid of the triangular sets ("exact").

Usage::

    from experiments.baselines.numpy_closed_loop import EllipseFuzzyPID
    sim = EllipseFuzzyPID(defuzz="exact")
    out = sim.run(initial_states, n_samples)   # initial_states (B, 10)
"""

from __future__ import annotations

import math

import numpy as np

# The paper's Table 6.
NOMINAL = {
    "W": 10690.9, "GML": 0.0065,
    "m11": 1116.0, "m22": 2133.0, "m33": 2133.0, "m55": 4061.0, "m66": 4061.0,
    "d11": 25.5, "d22": 138.0, "d33": 138.0, "d55": 490.0, "d66": 490.0,
}
CASE2 = {
    "W": 0.55, "GML": 0.55, "m11": 0.85, "m22": 1.00, "m33": 0.80, "m55": 0.55, "m66": 1.45,
    "d11": 0.55, "d22": 1.00, "d33": 1.00, "d55": 0.80, "d66": 0.80,
}

# The paper's rule tables (Tables 2-4), rows = e (NB..PB), columns = ec; entries are output set
# indices 0..6.
_LABELS = ("NB", "NM", "NS", "ZE", "PS", "PM", "PB")
_RULES = (
    # dkp
    """PB PB PM PM PS ZE ZE  PB PB PM PS PS ZE NS  PB PM PM PS ZE NS NS  PB PM PS ZE NS NM NM
       PS PS ZE NS NS NM NM  PS ZE NS NM NM NM NB  ZE ZE NM NM NM NB NB""",
    # dki
    """NB NB NM NM NS ZE ZE  NB NB NM NS NS ZE ZE  NB NM NS NS ZE PS PS  NM NM NS ZE PS PM PM
       NM NS ZE PS PS PM PB  ZE ZE PS PS PM PB PB  ZE ZE PS PM PM PB PB""",
    # dkd
    """PS NS NB NB NB NM PS  PS NS NB NM NM NS ZE  ZE NS NM NM NS NS ZE  ZE NS NS NS NS NS ZE
       ZE ZE ZE ZE ZE ZE ZE  PS NS PS PS PS PB PB  PS PM PM PM PS PS PB""",
)
RULE_TABLE = np.array([[_LABELS.index(c) for c in t.split()] for t in _RULES]).reshape(3, 7, 7)
INPUT_UNIVERSE = np.array([[-0.3, 0.3], [-1.5, 1.5]])
OUTPUT_UNIVERSE = np.array([[0.0, 3.0], [-0.005, 0.005], [-1.0, 4.0]])


def _triangles(centres: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Grades (..., 7) of x (...) in 7 triangles with feet at the neighbouring centres;
    the end sets are shoulders (inputs clipped to the universe beforehand)."""
    x = x[..., None]
    prev = np.concatenate([centres[:1] - 1.0, centres[:-1]])
    nxt = np.concatenate([centres[1:], centres[-1:] + 1.0])
    rising = np.clip((x - prev) / (centres - prev), 0.0, 1.0)
    falling = np.clip((nxt - x) / (nxt - centres), 0.0, 1.0)
    rising[..., 0] = 1.0
    falling[..., -1] = 1.0
    return np.minimum(rising, falling)


class EllipseFuzzyPID:
    """The paper's Example 2 under the fuzzy PID with the case-2 model.

    Defaults are the settings of docs/model.md, the initial gains ``kp0``, ``ki0``, ``kd0``
    (u, θ, ψ) the previous defaults, chosen before the calibration (jaxauv's reference defaults
    are calibrated: pass them to compare with jaxauv); ``defuzz`` is "centroid" (101 points) or
    "exact".
    """

    def __init__(self, defuzz: str = "centroid", T: float = 0.05, resolution: int = 101,
                 kp0=(0.5, 1.0, 1.0), ki0=(0.005, 0.002, 0.002), kd0=(0.1, 1.0, 1.0)):
        if defuzz not in ("centroid", "exact"):
            raise ValueError(f"defuzz is {defuzz!r}; expected 'centroid' or 'exact'")
        self.defuzz, self.T = defuzz, T
        p = NOMINAL
        self.plant = p
        self.model = {k: p[k] * CASE2[k] for k in p}
        # Path (ellipse), guidance, disturbance (example 2).
        self.R, self.omega_p, self.a_z, self.depth = 60.0, 0.2618, 1.0, 5.0
        self.Ud, self.kx, self.ky, self.kz, self.Dy, self.Dz = 2.0, 1.0, 1.0, 1.0, 10.0, 10.0
        masses = np.array([p["m11"], p["m22"], p["m33"], p["m55"], p["m66"]])
        self.dist_force = np.array([-0.5, 0.02, 0.02, -0.15, -0.15]) * masses
        self.window, self.dist_a, self.dist_omega = (70.0, 140.0), 0.1, 0.2
        # Initial gains (u, θ, ψ) as given, and the fuzzy scales (the reference defaults).
        self.k0 = np.stack([np.asarray(kp0, float), np.asarray(ki0, float),
                            np.asarray(kd0, float)], axis=-1)  # (channel, (kp, ki, kd))
        self.out_scale = np.array([[0.05] * 3, [1.0] * 3, [1.0] * 3])
        self.in_scale = np.ones((3, 2))
        # Fuzzy system, loop-invariant parts.
        frac = np.linspace(0.0, 1.0, 7)
        self.in_centres = INPUT_UNIVERSE[:, :1] + np.diff(INPUT_UNIVERSE, axis=1) * frac
        self.out_centres = OUTPUT_UNIVERSE[:, :1] + np.diff(OUTPUT_UNIVERSE, axis=1) * frac
        # For each output o and set j, the flat (e, ec) cells whose consequent is j.
        flat = RULE_TABLE.reshape(3, 49)
        self.cells = [[np.flatnonzero(flat[o] == j) for j in range(7)] for o in range(3)]
        self.grid = OUTPUT_UNIVERSE[:, :1] + np.diff(OUTPUT_UNIVERSE, axis=1) * np.linspace(
            0.0, 1.0, resolution
        )  # (3, m)
        self.grid_grades = np.stack(
            [_triangles(self.out_centres[o], self.grid[o]) for o in range(3)]
        )  # (3, m, 7)
        self.midpoint = OUTPUT_UNIVERSE.mean(axis=1)

    # -- path and guidance (eqs. 5–7, 10–15) -------------------------------------------

    def guidance(self, x, y, z, s, full: bool):
        """Errors (xe, ye, ze), ṡ and, if ``full``, (χd, υd)."""
        a = self.omega_p * s
        c, sn = np.cos(a), np.sin(a)
        # p'(s) of the ellipse, by hand.
        w = self.omega_p
        xp, yp, zp = -self.R * w * sn, self.R * w * c, self.a_z * w * c
        h = np.hypot(xp, yp)
        norm = np.sqrt(h * h + zp * zp)
        cps, sps, cth, sth = xp / h, yp / h, h / norm, -zp / norm
        dx, dy, dz = x - self.R * c, y - self.R * sn, z - (self.a_z * sn + self.depth)
        along = cps * dx + sps * dy
        xe, ye, ze = cth * along - sth * dz, -sps * dx + cps * dy, sth * along + cth * dz
        tpsi, tth = -self.ky * ye / self.Dy, self.kz * ze / self.Dz
        # cos(atan x) = 1/√(1+x²): no trigonometry for the LOS angles.
        cpr = 1.0 / np.sqrt(1.0 + tpsi * tpsi)
        cthr = 1.0 / np.sqrt(1.0 + tth * tth)
        s_dot = (self.Ud * cpr * cthr + self.kx * xe) / norm
        if not full:
            return s_dot
        spr, sthr = tpsi * cpr, tth * cthr
        fx, fy, fz = cthr * cpr, cthr * spr, -sthr
        rx, rz = cth * fx + sth * fz, -sth * fx + cth * fz
        chi_d = np.arctan2(sps * rx + cps * fy, cps * rx - sps * fy)
        ups_d = np.arcsin(np.clip(-rz, -1.0, 1.0))
        return (xe, ye, ze), s_dot, chi_d, ups_d

    # -- plant (eqs. 2–3) -----------------------------------------------------------------

    def dynamics(self, X, tau, tw):
        p = self.plant
        x, y, z, th, ps, u, v, w, q, r = X
        cth, sth, cps, sps = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
        hor = u * cth + w * sth
        return (
            hor * cps - v * sps,
            hor * sps + v * cps,
            -u * sth + w * cth,
            q,
            r / cth,
            (p["m22"] * v * r - p["m33"] * w * q - p["d11"] * u + tau[0] + tw[0]) / p["m11"],
            (-p["m11"] * u * r - p["d22"] * v + tw[1]) / p["m22"],
            (p["m11"] * u * q - p["d33"] * w + tw[2]) / p["m33"],
            ((p["m33"] - p["m11"]) * u * w - p["d55"] * q - p["W"] * p["GML"] * sth
             + tau[1] + tw[3])
            / p["m55"],
            ((p["m11"] - p["m22"]) * u * v - p["d66"] * r + tau[2] + tw[4]) / p["m66"],
        )

    def disturbance(self, t: float) -> np.ndarray:
        if not self.window[0] <= t <= self.window[1]:
            return np.zeros_like(self.dist_force)
        return self.dist_force * (1.0 + self.dist_a * math.sin(self.dist_omega * t))

    # -- fuzzy scheduler (Tables 2–5) --------------------------------------------------

    def strengths(self, e, ec):
        """Output-set activations (..., 3, 7) of the clipped inputs e, ec (...)."""
        e = np.clip(e, *INPUT_UNIVERSE[0])
        ec = np.clip(ec, *INPUT_UNIVERSE[1])
        mu_e, mu_ec = _triangles(self.in_centres[0], e), _triangles(self.in_centres[1], ec)
        act = np.minimum(mu_e[..., :, None], mu_ec[..., None, :]).reshape(*e.shape, 49)
        W = np.zeros((*e.shape, 3, 7))
        for o in range(3):
            for j in range(7):
                if len(self.cells[o][j]):
                    W[..., o, j] = act[..., self.cells[o][j]].max(axis=-1)
        return W

    def discrete_centroid(self, W):
        # mu(y_k) = max_j min(W_j, mu_j(y_k)) on the precomputed grid memberships.
        mu = np.minimum(W[..., :, None, 0], self.grid_grades[..., 0])
        for j in range(1, 7):
            mu = np.maximum(mu, np.minimum(W[..., :, None, j], self.grid_grades[..., j]))
        area = mu.sum(axis=-1)
        moment = (mu * self.grid).sum(axis=-1)
        return np.where(area > 0, moment / np.where(area > 0, area, 1.0), self.midpoint)

    def exact_centroid(self, W):
        """Continuous centroid of the aggregated triangular set (piecewise-linear, exact).

        On [c_i, c_{i+1}], with t the local coordinate, mu = max(min(W_i, 1−t), min(W_{i+1}, t))
        has kinks at min(1−W_i, t*), t*, max(W_{i+1}, t*) with t* the crossing; the universe
        ends sit on the end centres, so no shoulder lies inside the universe.
        """
        W = np.minimum(W, 1.0)
        wa, wb = W[..., :-1], W[..., 1:]
        cross = np.where(wa <= wb, np.minimum(wa, 0.5), 1.0 - np.minimum(wb, 0.5))
        knots = np.stack(
            [np.zeros_like(wa), np.minimum(1.0 - wa, cross), cross, np.maximum(wb, cross),
             np.ones_like(wa)],
            axis=-1,
        )
        f = np.maximum(np.minimum(wa[..., None], 1.0 - knots), np.minimum(wb[..., None], knots))
        a, b, fa, fb = knots[..., :-1], knots[..., 1:], f[..., :-1], f[..., 1:]
        dt = b - a
        area_t = (0.5 * dt * (fa + fb)).sum(axis=-1)
        moment_t = (dt / 6.0 * ((2 * a + b) * fa + (a + 2 * b) * fb)).sum(axis=-1)
        left = self.out_centres[:, :-1]
        h = self.out_centres[:, 1:] - left
        area = (h * area_t).sum(axis=-1)
        moment = (h * (left * area_t + h * moment_t)).sum(axis=-1)
        return np.where(area > 0, moment / np.where(area > 0, area, 1.0), self.midpoint)

    def infer(self, e, ec):
        """(dkp, dki, dkd) (..., 3) for inputs e, ec (...)."""
        W = self.strengths(e, ec)
        return self.exact_centroid(W) if self.defuzz == "exact" else self.discrete_centroid(W)

    # -- closed loop (eqs. 16–19; docs/model.md, 'Discretisation in time') -------------

    def run(self, initial_states: np.ndarray, n_samples: int, s0: float = 0.0) -> dict:
        """Run B realisations for ``n_samples`` samples from ``initial_states`` (B, 10).

        Returns the final state (B, 10), s (B,), and the per-run statistics of
        ``jaxauv.summarize``: mse, mae, max_error, control_effort.
        """
        T, md = self.T, self.model
        X = [np.array(col, dtype=float) for col in np.asarray(initial_states, dtype=float).T]
        B = X[0].shape[0]
        s = np.full(B, s0)
        e_prev, e_sum = np.zeros((3, B)), np.zeros((3, B))
        sums = np.zeros((4, B))
        mwr = md["W"] * md["GML"]
        for k in range(n_samples):
            t = k * T
            x, y, z, th, ps, u, v, w, q, r = X
            (xe, ye, ze), s_dot, chi_d, ups_d = self.guidance(x, y, z, s, full=True)
            cth, sth, cps, sps = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
            hor = u * cth + w * sth
            xd, yd, zd = hor * cps - v * sps, hor * sps + v * cps, -u * sth + w * cth
            chi, ups = np.arctan2(yd, xd), np.arctan2(-zd, np.hypot(xd, yd))
            u_d = self.Ud * u / np.sqrt(u * u + v * v + w * w)
            dchi = chi_d - chi
            e = np.stack([u_d - u, ups_d - ups, np.pi - np.mod(np.pi - dchi, 2.0 * np.pi)])
            ec = (e - e_prev) / T if k > 0 else np.zeros_like(e)
            e_sum = e_sum + e
            e_prev = e
            dk = self.infer((self.in_scale[:, :1] * e).T, (self.in_scale[:, 1:] * ec).T)  # (B,3,3)
            K = self.k0 + self.out_scale * dk  # (B, channel, (kp, ki, kd))
            a = K[..., 0].T * e + K[..., 1].T * e_sum + K[..., 2].T * ec
            tau = (
                -md["m22"] * v * r + md["m33"] * w * q + md["d11"] * u + md["m11"] * a[0],
                -(md["m33"] - md["m11"]) * u * w + md["d55"] * q + mwr * sth + md["m55"] * a[1],
                (md["m22"] - md["m11"]) * u * v + md["d66"] * r + md["m66"] * a[2],
            )
            # RK4 of (X, s) with τ held; ṡ from guidance at each stage.
            tw0 = self.disturbance(t)
            tw_half, tw1 = self.disturbance(t + 0.5 * T), self.disturbance(t + T)
            k1 = (self.dynamics(X, tau, tw0), s_dot)
            X2 = [xi + 0.5 * T * di for xi, di in zip(X, k1[0], strict=True)]
            s2 = s + 0.5 * T * k1[1]
            k2 = (self.dynamics(X2, tau, tw_half), self.guidance(*X2[:3], s2, full=False))
            X3 = [xi + 0.5 * T * di for xi, di in zip(X, k2[0], strict=True)]
            s3 = s + 0.5 * T * k2[1]
            k3 = (self.dynamics(X3, tau, tw_half), self.guidance(*X3[:3], s3, full=False))
            X4 = [xi + T * di for xi, di in zip(X, k3[0], strict=True)]
            s4 = s + T * k3[1]
            k4 = (self.dynamics(X4, tau, tw1), self.guidance(*X4[:3], s4, full=False))
            X = [
                xi + (T / 6.0) * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
                for xi, a1, a2, a3, a4 in zip(X, k1[0], k2[0], k3[0], k4[0], strict=True)
            ]
            s = s + (T / 6.0) * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1])
            err_sq = xe * xe + ye * ye + ze * ze
            err = np.sqrt(err_sq)
            sums[0] += err_sq
            sums[1] += err
            np.maximum(sums[2], err, out=sums[2])
            sums[3] += tau[0] ** 2 + tau[1] ** 2 + tau[2] ** 2
        return {
            "state": np.stack(X, axis=-1),
            "s": s,
            "mse": sums[0] / n_samples,
            "mae": sums[1] / n_samples,
            "max_error": sums[2],
            "control_effort": sums[3] / n_samples,
        }
