# Vehicle-dynamics friction estimate for one chassis sample (longitudinal) or one lateral evaluation.
# Header stamp is the stamp of the ChassisSignals sample it was computed from.
uint8 SOURCE_LONGITUDINAL=0
uint8 SOURCE_LATERAL=1

# driving_condition values (see vehicle_dynamics_estimator README section)
uint8 CONDITION_INVALID_INPUT=0     # sample rejected (NaN, spike, stamp backwards); nothing estimated from it
uint8 CONDITION_STANDSTILL=1        # standstill or crawling speed
uint8 CONDITION_FREE_ROLLING=2      # no torque, no brake, straight: rolling-radius ratio identified here
uint8 CONDITION_TRACTION=3          # positive driveshaft torque, straight: longitudinal model holds
uint8 CONDITION_BRAKING=4           # brake active: rear wheels not free-rolling, no slip reference
uint8 CONDITION_CORNERING=5         # steering / yaw above threshold
uint8 CONDITION_WHEEL_SPIN=6        # wheel-spin or traction-control event
uint8 CONDITION_TORQUE_TRANSIENT=7  # fast torque change (gear shift), driveline not in steady state

std_msgs/Header header
uint8 source
float64 slip                    # longitudinal slip kappa (eq. 1) or slip angle [rad] for SOURCE_LATERAL
float64 normalized_force        # F_x / F_z (eq. 2, 3) or F_y / F_z for SOURCE_LATERAL
float64 slip_stiffness          # normalised slip stiffness C (d F_norm / d kappa) or cornering stiffness [1/rad]
float64 slip_stiffness_variance
bool mu_valid                   # true only where mu is identifiable from the data (variance under threshold)
float64 mu                      # friction potential mu_max (NaN when no fit)
float64 mu_variance
# --- additional outputs ---
uint8 driving_condition
float64 utilization             # |normalized_force| / mu, NaN without a mu
float64 mu_lower_bound          # mu_max >= this: the latest excitation episode's highest resultant utilisation less its noise margin (held)
bool low_friction_detected      # moderate force already needs large slip
float64 ground_speed            # [m/s], from the non-driven rear wheels
float64 longitudinal_acceleration_used  # [m/s^2], sensor or differentiated rear wheel speed
float64 front_axle_load         # [N], eq. 3
float64 longitudinal_force      # [N], eq. 2 (lateral force for SOURCE_LATERAL)
float64 rolling_radius_ratio    # identified front/rear dynamic rolling-radius ratio
float64 rolling_radius_ratio_variance
float64 slip_offset             # identified slip offset
float64 yaw_rate_nominal        # [rad/s], single-track model from steering angle and speed
float64 yaw_rate_error          # [rad/s], measured minus nominal
# --- the data that identified mu (read by the fusion to attribute mu to a road type) ---
int64 excitation_start_ns       # header-clock stamp [ns] of the first chassis sample of the excitation
int64 excitation_end_ns         # ... and of its last one; both 0 unless mu_valid or mu_lower_bound_valid
# --- one-sided information (read by the fusion as a censored update of the type under the car) ---
bool mu_lower_bound_valid       # true on the one output that closes an excitation episode without a valid mu: mu_lower_bound is its bound, excitation_start_ns..end_ns its span
# --- the car as it is today: effective mass M = m / g_T learnt on line (vehicle_dynamics_estimator README) ---
float64 effective_mass          # [kg] vehicle mass over the torque signal's gain; F_z (eq. 3) and F_norm use it
float64 effective_mass_std      # [kg] its standard deviation (the prior's, vehicle.mass x effective_mass_prior_std, at start)
# --- how far the lower bound may be trusted (read by the fusion's soft censored update) ---
float64 mu_lower_bound_variance # variance of mu_lower_bound: its noise and the consistency checks' residuals over the sustained stretch; NaN unless mu_lower_bound_valid
