"""Drive simulator: a front-wheel-drive car with brush tyres, a driver and a road sensor.

    from friction_fusion.sim import load_scenario, simulate_drive, write_bag
    scenario = load_scenario('paper')          # bundled name or path to a YAML file
    drive = simulate_drive(scenario, seed=0)   # deterministic for a seed
    write_bag(drive, 'bags/paper', storage='mcap')

Modules: :mod:`.tyre` brush model, :mod:`.car` vehicle physics, :mod:`.driver` driver and curves,
:mod:`.road_sensor` measurement regions and clutter, :mod:`.scenario` YAML scenarios,
:mod:`.drive` the drive and its bag, :mod:`.cli` the ``simulate`` executable.
"""
from .drive import Drive, simulate_drive, write_bag
from .scenario import Scenario, ScenarioError, bundled_scenarios, load_scenario

__all__ = ['Drive', 'Scenario', 'ScenarioError', 'bundled_scenarios', 'load_scenario',
           'simulate_drive', 'write_bag']
