# Estimator noise parameters matching noisy.yaml's CAN noise (what a user sets for their car);
# the vehicle_dynamics_estimator defaults assume 0.05 rad/s, 2 % + 5 N m, 0.05 m/s^2.
estimator_node:
  ros__parameters:
    wheel_speed_noise: 0.06
    torque_noise_relative: 0.04
    torque_noise_absolute: 10.0
    acceleration_noise: 0.1
