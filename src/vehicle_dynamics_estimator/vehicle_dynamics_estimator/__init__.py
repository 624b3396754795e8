"""vehicle_dynamics_estimator package."""
