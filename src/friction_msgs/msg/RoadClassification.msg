# RBMCDA road-type classification of one road-surface measurement.
std_msgs/Header header          # stamp of the measurement classified
uint8 road_type                 # argmax of probabilities (0 = clutter, 1..T)
float64[] probabilities         # association marginal (smoothed: fixed-lag marginal), index 0 clutter, then each type
string[] type_names             # index-aligned with probabilities ("clutter" first)
float64 effective_sample_size
# --- additional outputs ---
uint32 dimension                # d, dimension of the measurement space
uint8[] component_type          # road type id (1..T) of each Gaussian component
float64[] region_means          # weighted component means, row-major (n_components x d)
float64[] region_covariances    # weighted component measurement-region covariances (n_components x d x d)
bool smoothed                   # true on /road/classification_smoothed (fixed-lag marginal) and _retrospective
# --- the whole posterior (appended) ---
uint8 best_particle_type        # association drawn by the highest-weight particle (smoothed: its ancestral line's)
float64 step_log_likelihood     # log p(y_k | y_1:k-1) of the step whose posterior gave this message
float64 log_evidence            # log p(y_1:k), the running sum up to that step
