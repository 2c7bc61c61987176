"""Contact surfaces as signed distances φ(p) of a foot point p (world, m), and contact environments.

Each surface also has a constant contact frame (rows t₁, t₂, n, world): the normal force acts along n and
the four friction directions of the linearized pyramid are ±t₁, ±t₂. For the smooth box step the frame
stays vertical, as in ContactImplicitMPC.jl's box model; only its signed distance follows the step.
"""

from dataclasses import dataclass
from typing import Any

import numpy as np

from quadcal.cimpc.model import N_FEET


def _frame_from_normal(normal: np.ndarray) -> np.ndarray:
    """Rows (t₁, t₂, n): t₁ is world x projected on the plane for floor-like normals, else z × n."""
    n = normal / np.linalg.norm(normal)
    if abs(n[2]) >= 0.9:
        t1 = np.array([1.0, 0.0, 0.0]) - n[0] * n
    else:
        t1 = np.cross(np.array([0.0, 0.0, 1.0]), n)
    t1 /= np.linalg.norm(t1)
    return np.stack([t1, np.cross(n, t1), n])


@dataclass(frozen=True)
class Plane:
    """Half-space n·p ≥ offset: φ(p) = n·p − offset (n is normalized)."""

    normal: tuple[float, float, float] = (0.0, 0.0, 1.0)
    offset_m: float = 0.0

    def distance(self, p_m: np.ndarray) -> float:
        n = np.asarray(self.normal) / np.linalg.norm(self.normal)
        return float(n @ p_m - self.offset_m)

    def gradient(self, p_m: np.ndarray) -> np.ndarray:
        return np.asarray(self.normal, dtype=float) / np.linalg.norm(self.normal)

    def frame(self) -> np.ndarray:
        return _frame_from_normal(np.asarray(self.normal, dtype=float))

    def to_dict(self) -> dict[str, Any]:
        return {"type": "plane", "normal": list(self.normal), "offset_m": self.offset_m}


@dataclass(frozen=True)
class TanhStep:
    """Smooth box step: φ(p) = z − h (1 + tanh(k (x − x₀))) / 2 (defaults: the box of FACTS §6)."""

    height_m: float = 0.2
    edge_x_m: float = 0.25
    sharpness_per_m: float = 200.0

    def elevation(self, x_m: float) -> float:
        """Surface height h (1 + tanh(k (x − x₀))) / 2 at x."""
        return 0.5 * self.height_m * (1.0 + np.tanh(self.sharpness_per_m * (x_m - self.edge_x_m)))

    def distance(self, p_m: np.ndarray) -> float:
        return float(p_m[2] - self.elevation(p_m[0]))

    def gradient(self, p_m: np.ndarray) -> np.ndarray:
        sech2 = 1.0 - np.tanh(self.sharpness_per_m * (p_m[0] - self.edge_x_m)) ** 2
        return np.array([-0.5 * self.height_m * self.sharpness_per_m * sech2, 0.0, 1.0])

    def frame(self) -> np.ndarray:
        return np.eye(3)

    def to_dict(self) -> dict[str, Any]:
        return {"type": "tanh_step", "height_m": self.height_m, "edge_x_m": self.edge_x_m,
                "sharpness_per_m": self.sharpness_per_m}


Surface = Plane | TanhStep


def surface_from_dict(data: dict[str, Any]) -> Surface:
    """Inverse of `to_dict` of either surface type."""
    kind = data["type"]
    if kind == "plane":
        return Plane(normal=tuple(data["normal"]), offset_m=float(data["offset_m"]))
    if kind == "tanh_step":
        return TanhStep(float(data["height_m"]), float(data["edge_x_m"]), float(data["sharpness_per_m"]))
    raise ValueError(f"unknown surface type {kind!r}")


@dataclass(frozen=True)
class Contact:
    """One foot–surface contact pair."""

    foot: int
    surface: Surface


@dataclass(frozen=True)
class Environment:
    """A named set of contact pairs (one signed distance, normal force and pyramid each)."""

    name: str
    contacts: tuple[Contact, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name,
                "contacts": [{"foot": c.foot, "surface": c.surface.to_dict()} for c in self.contacts]}

    @staticmethod
    def from_dict(data: dict[str, Any]) -> "Environment":
        contacts = tuple(Contact(int(c["foot"]), surface_from_dict(c["surface"])) for c in data["contacts"])
        return Environment(str(data["name"]), contacts)


def flat_ground(height_m: float = 0.0) -> Environment:
    """Every foot against the plane z = height."""
    ground = Plane((0.0, 0.0, 1.0), height_m)
    return Environment("flat", tuple(Contact(i, ground) for i in range(N_FEET)))


def box_step(height_m: float = 0.2, edge_x_m: float = 0.25, sharpness_per_m: float = 200.0) -> Environment:
    """Every foot against the smooth step (ground for x < x₀, box top for x > x₀)."""
    step = TanhStep(height_m, edge_x_m, sharpness_per_m)
    return Environment("box", tuple(Contact(i, step) for i in range(N_FEET)))


def wall(wall_x_m: float = 0.25, ground_height_m: float = 0.0) -> Environment:
    """Every foot against the ground and against the wall x ≤ wall_x (8 contacts)."""
    ground = Plane((0.0, 0.0, 1.0), ground_height_m)
    face = Plane((-1.0, 0.0, 0.0), -wall_x_m)
    contacts = tuple(Contact(i, ground) for i in range(N_FEET)) + tuple(Contact(i, face) for i in range(N_FEET))
    return Environment("wall", contacts)
