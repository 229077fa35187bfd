"""Linearised modes and the mesh's linear frequency response (ρ = 0, mesh in contact).

About the static operating point the mesh force is ``Fm = km (g·q − e) + cm (g·q̇ − ė)``
(eq. 4-6 with f(δ) = δ − b, the constant b dropped), ``g`` = ∂δ/∂X (``mesh_gradient``),
so the transmission error ``e = er sin(ωm t)`` excites ``M q̈ + C q̇ + K q = g (km e + cm ė)``.
A mode's share of the mesh compliance, ``km (g·φ_r)² / ω_r²`` (φ_r mass-normalised), tells
which resonance the mesh component of the response peaks at when ``ωm = z1 ω1`` meets ω_r.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import linear_matrices, mesh_gradient
from .parameters import Parameters

__all__ = ["MeshModes", "mesh_modes", "mesh_response"]


@dataclass(frozen=True)
class MeshModes:
    """Undamped modes (ascending) and their shares of the static mesh compliance."""

    omega: np.ndarray  # natural frequencies [rad/s] (8,)
    shapes: np.ndarray  # mass-normalised mode shapes, one column per mode (8 × 8)
    mesh_share: np.ndarray  # km (g·φ_r)² / ω_r² over the sum of the elastic modes' (8,), 0 for rigid

    def dominant(self) -> float:
        """The natural frequency [rad/s] with the largest share of the mesh compliance."""
        return float(self.omega[int(np.argmax(self.mesh_share))])


def mesh_modes(p: Parameters) -> MeshModes:
    """Modes of the system linearised about ρ = 0 with the mesh in contact."""
    import scipy.linalg

    M, _, K = linear_matrices(p, in_contact=True)
    lam, V = scipy.linalg.eigh(K, M)
    omega = np.sqrt(np.clip(lam, 0.0, None))
    elastic = lam > 1e-9 * lam.max()
    c = np.zeros(len(lam))
    c[elastic] = p.km * (mesh_gradient(p) @ V[:, elastic]) ** 2 / lam[elastic]
    return MeshModes(omega, V, c / c.sum())


def mesh_response(p: Parameters, Omega: np.ndarray | float,
                  damped: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Linear response to a transmission error ``e = Re(ê exp(iΩt))`` per unit ê, at each Ω > 0 [rad/s].

    Returns ``(d, q)``: the complex amplitudes of δ (dimensionless, δ̂/ê) and of the 8
    coordinates X (per metre of ê; rows follow Ω). The mesh force is ``(km + iΩ cm) d`` ê.
    """
    Om = np.atleast_1d(np.asarray(Omega, float))
    if np.any(~np.isfinite(Om)) or np.any(Om <= 0):
        raise ValueError("Omega must be finite and > 0 rad/s (the free rotation makes Ω = 0 singular)")
    M, C, K = linear_matrices(p, in_contact=True)
    if not damped:
        C = np.zeros_like(C)
    g = mesh_gradient(p)
    cm = p.cm if damped else 0.0
    q = np.array([np.linalg.solve(K - w * w * M + 1j * w * C, g * (p.km + 1j * w * cm)) for w in Om])
    return q @ g - 1.0, q
