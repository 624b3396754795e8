"""Vehicle parameters of the front-wheel-drive car (defaults of the estimator and the simulator)."""
from __future__ import annotations

from dataclasses import asdict, dataclass, fields


@dataclass(frozen=True)
class VehicleParameters:
    """Geometry and mass of the car. Defaults are the project's reference car (README)."""

    mass: float = 1500.0                 # m [kg]
    wheelbase: float = 2.6               # l [m]
    cg_to_front_axle: float = 1.0        # distance of the centre of gravity behind the front axle [m]
    cg_height: float = 0.55              # h [m]
    wheel_radius: float = 0.31           # nominal (unloaded-static) wheel radius r_w [m]
    radius_load_sensitivity: float = 1.5e-6  # dynamic rolling radius shrink per N of wheel load above static [m/N]
    gravity: float = 9.81                # g [m/s^2]

    @property
    def cg_to_rear_axle(self) -> float:
        return self.wheelbase - self.cg_to_front_axle

    @property
    def static_front_axle_load(self) -> float:
        """Static vertical load on the front axle [N]."""
        return self.mass * self.gravity * self.cg_to_rear_axle / self.wheelbase

    @property
    def static_rear_axle_load(self) -> float:
        return self.mass * self.gravity * self.cg_to_front_axle / self.wheelbase

    def validate(self) -> None:
        """Raise ValueError naming the first parameter that makes no physical sense."""
        for f in fields(self):
            value = getattr(self, f.name)
            if not value == value or value < 0 or (value == 0 and f.name != 'radius_load_sensitivity'):
                raise ValueError(f'vehicle parameter {f.name} must be positive, got {value}')
        if not 0 < self.cg_to_front_axle < self.wheelbase:
            raise ValueError('vehicle parameter cg_to_front_axle must lie between the axles '
                             f'(0 < {self.cg_to_front_axle} < wheelbase {self.wheelbase})')

    def as_dict(self) -> dict:
        return asdict(self)
