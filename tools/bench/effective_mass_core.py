"""Core-only figures of the effective mass (not a test; prints one JSON line per drive): the estimator in
process on simulated paper drives of a car MASS x GAIN off its 1500 kg configuration; effective
mass error at 60 s and at the end, valid mu, median |error| and largest overestimate.

usage: source tools/env.sh; python tools/bench/effective_mass_core.py 1350x0.95,1875x1.05 0,1,2,3,4
"""
import json, sys
from dataclasses import replace
import numpy as np
from friction_fusion.sim import load_scenario, simulate_drive
from friction_fusion.sim.drive import chassis_fields
from vehicle_dynamics_estimator.estimator import VehicleDynamicsEstimator
from vehicle_dynamics_estimator.vehicle import VehicleParameters
from vehicle_dynamics_estimator.truth import mu_errors
for case in sys.argv[1].split(','):
    mass, gain = map(float, case.split('x'))
    for seed in map(int, sys.argv[2].split(',')):
        sc = load_scenario('paper')
        sc = replace(sc, vehicle=VehicleParameters(mass=mass), car=replace(sc.car, torque_signal_gain=gain))
        d = simulate_drive(sc, seed)
        est = VehicleDynamicsEstimator.from_params(None)
        m60 = None; valid = []
        for k in range(len(d.chassis_stamp_ns)):
            s = chassis_fields(d, k); s['stamp_ns'] = int(d.chassis_stamp_ns[k])
            o = est.process(s)[0]
            if k == 6000: m60 = o['effective_mass']
            if o['mu_valid']: valid.append(o)
        err, exc = mu_errors([o['mu'] for o in valid], [o['stamp_ns'] for o in valid], [o['excitation_start_ns'] for o in valid],
                             [o['excitation_end_ns'] for o in valid], d.road_stamp_ns, d.truth_mu)
        print(json.dumps({'mass': mass, 'gain': gain, 'seed': seed, 'm_err_60s': round(m60 / d.effective_mass - 1, 4),
                          'm_err_end': round(est.effective_mass.mass / d.effective_mass - 1, 4),
                          'valid': len(valid), 'medae': round(float(np.median(np.abs(err))), 4),
                          'max_over': round(float(exc.max()), 4)}), flush=True)
