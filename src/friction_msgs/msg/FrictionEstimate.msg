# Friction potential of the road under the car, one per road measurement.
std_msgs/Header header          # stamp of the road measurement
uint8 road_type                 # road type under the car; 0: none known (start, or clutter for unknown_road_after): mu is then the most conservative type's
float64 mu                      # weighted mean over particles of the current type's mu (eq. 17)
float64 mu_variance             # variance of the Gaussian mixture (eq. 17)
float64[] type_mu               # per road type, type 1 first
float64[] type_mu_variance
# --- additional outputs ---
float64 mu_lower_quantile       # lower quantile of the mixture (the conservative figure for braking)
float64 quantile_level          # probability of that quantile (0.05 by default)
float64 mu_best_particle        # the highest-weight particle's mean for the current type
float64[] type_mu_lower_quantile
string[] type_names             # names of the road types, type 1 first
uint32 mu_measurements_fused    # valid vehicle-dynamics mu measurements fused since start
bool synchronized               # false while re-synchronising with the classifier
bool evidence_conflict          # the road type under the car: its last valid mu contradicted it (a changed surface or a wrong fit), held until a later one agrees
