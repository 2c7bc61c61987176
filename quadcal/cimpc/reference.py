"""Reference trajectories for CI-MPC: storage (npz + JSON settings), feasibility check, linearization.

A reference of T knots holds configurations q̄_0..q̄_{T+1} (T+2, 18), inputs ū_0..ū_{T−1} (T, 12) and
the step solutions w̄_t (T, n_w) with q̄_{t+2} = s(q̄_t, q̄_{t+1}, ū_t). A periodic reference repeats with
q̄_{t+T} = q̄_t + stride (body and feet shifted by stride_x_m along world x); a non-periodic one holds its
last knot, which must be a static pose.
"""

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from quadcal.cimpc.dynamics import ContactDynamics
from quadcal.cimpc.linearized import LinearizedTrajectory, linearize_knot
from quadcal.cimpc.model import N_Q, CentroidalModel, CentroidalParams
from quadcal.cimpc.surfaces import Environment
from quadcal.errors import InputError

X_COORDS = np.array([0, 6, 9, 12, 15])


@dataclass
class Reference:
    """A reference trajectory and the settings it was generated with."""

    name: str
    dt_s: float
    q: np.ndarray
    u: np.ndarray
    w: np.ndarray
    env: Environment
    params: CentroidalParams
    periodic: bool
    stride_x_m: float = 0.0
    settings: dict[str, Any] = field(default_factory=dict)

    @property
    def n_knots(self) -> int:
        return self.u.shape[0]

    def shift(self) -> np.ndarray:
        """Configuration offset (18) of one period: stride along x for the body and each foot."""
        out = np.zeros(N_Q)
        out[X_COORDS] = self.stride_x_m
        return out

    def dynamics(self) -> ContactDynamics:
        return ContactDynamics(CentroidalModel(self.params), self.env, self.dt_s)

    def theta(self, t: int) -> np.ndarray:
        """θ̄_t = (q̄_t, q̄_{t+1}, ū_t)."""
        return np.concatenate([self.q[t], self.q[t + 1], self.u[t]])

    def linearize(self) -> LinearizedTrajectory:
        """Offline linearization of every knot (eq. 3.28)."""
        dyn = self.dynamics()
        knots = [linearize_knot(dyn, self.w[t], self.theta(t)) for t in range(self.n_knots)]
        return LinearizedTrajectory(knots, self.params.friction_coefficient)

    def save(self, path: str | Path) -> None:
        """Write `path`.npz (arrays) and `path`.json (settings)."""
        base = Path(path).with_suffix("")
        np.savez(base.with_suffix(".npz"), q=self.q, u=self.u, w=self.w)
        p = self.params
        meta = {
            "name": self.name, "dt_s": self.dt_s, "periodic": self.periodic, "stride_x_m": self.stride_x_m,
            "environment": self.env.to_dict(),
            "params": {"body_mass_kg": p.body_mass_kg, "body_inertia_kgm2": np.asarray(p.body_inertia_kgm2).tolist(),
                       "foot_mass_kg": p.foot_mass_kg, "gravity_m_s2": p.gravity_m_s2,
                       "friction_coefficient": p.friction_coefficient},
            "settings": self.settings,
        }
        base.with_suffix(".json").write_text(json.dumps(meta, indent=2))

    @staticmethod
    def load(path: str | Path) -> "Reference":
        """Read a reference written by `save`."""
        base = Path(path).with_suffix("")
        try:
            meta = json.loads(base.with_suffix(".json").read_text())
            arrays = np.load(base.with_suffix(".npz"))
        except (OSError, ValueError) as exc:
            raise InputError(f"cannot read reference {base}: {exc}") from exc
        pm = meta["params"]
        params = CentroidalParams(pm["body_mass_kg"], np.array(pm["body_inertia_kgm2"]), pm["foot_mass_kg"],
                                  pm["gravity_m_s2"], pm["friction_coefficient"])
        return Reference(meta["name"], float(meta["dt_s"]), arrays["q"], arrays["u"], arrays["w"],
                         Environment.from_dict(meta["environment"]), params, bool(meta["periodic"]),
                         float(meta["stride_x_m"]), meta.get("settings", {}))


@dataclass(frozen=True)
class FeasibilityReport:
    """Worst violations of eq. 3.10–3.18 at κ = 0 over all knots."""

    max_equality_residual: float
    max_complementarity: float
    min_slack: float
    max_resolve_error_m: float

    def ok(self, tol: float = 1e-6) -> bool:
        return (self.max_equality_residual <= tol and self.max_complementarity <= tol
                and self.min_slack >= -tol and self.max_resolve_error_m <= 1e-4)

    def to_dict(self) -> dict[str, float]:
        return {"max_equality_residual": self.max_equality_residual,
                "max_complementarity": self.max_complementarity, "min_slack": self.min_slack,
                "max_resolve_error_m": self.max_resolve_error_m}


def check_feasibility(ref: Reference) -> FeasibilityReport:
    """Residual of every knot at κ = 0, and the hard re-solve of each step against q̄_{t+2}."""
    dyn = ref.dynamics()
    lay = dyn.layout
    eq, comp, slack, resolve = 0.0, 0.0, np.inf, 0.0
    for t in range(ref.n_knots):
        theta = ref.theta(t)
        r = dyn.residual.residual(ref.w[t], theta, 0.0)
        eq = max(eq, float(np.abs(r[lay.linear_rows]).max()))
        comp = max(comp, float(np.abs(r[lay.central_rows]).max()))
        slack = min(slack, float(ref.w[t][lay.x].min()), float(ref.w[t][lay.z].min()))
        q2 = dyn.step(ref.q[t], ref.q[t + 1], ref.u[t]).q2
        resolve = max(resolve, float(np.abs(q2 - ref.q[t + 2]).max()))
    return FeasibilityReport(eq, comp, slack, resolve)
