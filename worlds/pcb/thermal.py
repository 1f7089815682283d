"""Hot air, solder joints and the vacuum pick-up: why a component comes off only after enough heat.

Each component's joints are one lumped thermal mass (first-order model, time constant `tau_s` that
grows with the package's area): dT/dt = (T_drive - T) / tau, integrated exactly over each step
(T <- T_drive + (T - T_drive) exp(-dt / tau)), so any step length is stable. T_drive is the ambient
plus the hot-air jet's excess temperature, scaled by how well the jet reaches the component: it
falls off with stand-off height and with lateral distance from the nozzle axis. The gun's own air
temperature follows its heater with a short time constant. The solder (SAC305: liquidus 217 C) is
molten while T is above the melt point: only then does the vacuum lift the component.

Figures (time constants, jet size, heater lag) are typical of a hand rework station; the paper
leaves desoldering to future work (section 4), so they are assumptions, documented in the config.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class HotAirSpec:
    """The hot-air gun: set point range, heater lag and the jet's reach."""

    ambient_c: float = 25.0
    setpoint_c: float = 350.0
    max_setpoint_c: float = 480.0
    heater_tau_s: float = 2.0         # the air temperature's lag behind the set point
    jet_radius_mm: float = 5.0        # 1-sigma lateral reach of the jet on the board
    standoff_ref_mm: float = 6.0      # stand-off at which the jet's excess temperature halves


@dataclass(frozen=True, slots=True)
class SolderSpec:
    melt_c: float = 217.0             # SAC305 liquidus
    damage_c: float = 300.0           # above this the mask and the part start to suffer
    tau_base_s: float = 5.0           # time constant of the smallest part ...
    tau_per_mm2_s: float = 0.35       # ... plus this much per mm^2 of body


def jet_efficiency(spec: HotAirSpec, standoff_mm: float, lateral_mm: float) -> float:
    """Share (0..1) of the jet's excess temperature a component at that stand-off and offset sees."""
    if standoff_mm < 0:
        standoff_mm = 0.0
    vertical = 1.0 / (1.0 + (standoff_mm / spec.standoff_ref_mm) ** 2)
    lateral = math.exp(-0.5 * (lateral_mm / spec.jet_radius_mm) ** 2)
    return vertical * lateral


def time_constant_s(solder: SolderSpec, body_area_mm2: float) -> float:
    return solder.tau_base_s + solder.tau_per_mm2_s * max(0.0, body_area_mm2)


def relax(value: float, target: float, dt: float, tau: float) -> float:
    """Exact first-order step from `value` toward `target` over `dt`."""
    if dt <= 0:
        return value
    return target + (value - target) * math.exp(-dt / tau)


@dataclass
class JointState:
    """One component's solder joints over time: temperature, peak, seconds spent above damage."""

    tau_s: float
    temperature_c: float
    peak_c: float = 0.0
    overheat_s: float = 0.0

    def step(self, drive_c: float, dt: float, solder: SolderSpec) -> None:
        before = self.temperature_c
        self.temperature_c = relax(before, drive_c, dt, self.tau_s)
        self.peak_c = max(self.peak_c, self.temperature_c)
        if self.temperature_c > solder.damage_c:
            self.overheat_s += dt

    def molten(self, solder: SolderSpec) -> bool:
        return self.temperature_c >= solder.melt_c
