"""Wiring a torque source to the gearbox FMU's torque inputs (held part + harmonic part).

The gearbox FMU takes each torque as ``Td + Td_amp sin(Td_omega t + Td_phase)`` (and the same
for ``Tg``). A source that publishes its signal's parts (:class:`cosim.sources.HarmonicTorque`:
``T_mean``, ``T_amp``, ``T_omega``, ``T_phase``) hands over the whole signal, exact within every
communication step; any other torque output feeds the held part, the harmonic inputs stay 0.
"""

from __future__ import annotations

from .master import Master

#: harmonic source output -> suffix of the gearbox torque input it feeds
HARMONIC_PARTS = (("T_mean", ""), ("T_amp", "_amp"), ("T_omega", "_omega"), ("T_phase", "_phase"))


def harmonic_inputs(dst: str) -> list[str]:
    """The harmonic-part inputs that go with the torque input ``dst`` ('gearbox.Td')."""
    return [dst + suffix for _, suffix in HARMONIC_PARTS[1:]]


def connect_torque(m: Master, src: str, dst: str, whole: bool = True) -> Master:
    """Connect the torque ``src`` ('drive.T') to the gearbox input ``dst`` ('gearbox.Td').

    If ``whole`` and ``src``'s component also outputs the harmonic parts, all four are connected
    (the whole signal); otherwise ``src`` → ``dst`` (sampled by the master at each communication
    step) and the harmonic inputs of ``dst`` are left at 0.
    """
    comp, _ = src.split(".", 1)
    if comp not in m.components:
        raise KeyError(f"unknown component {comp!r} in {src!r}")
    outs = set(m.components[comp].outputs)
    if whole and all(part in outs for part, _ in HARMONIC_PARTS):
        for part, suffix in HARMONIC_PARTS:
            m.connect(f"{comp}.{part}", dst + suffix)
    else:
        m.connect(src, dst)
        for ref in harmonic_inputs(dst):
            m.leave_unconnected(ref)
    return m
