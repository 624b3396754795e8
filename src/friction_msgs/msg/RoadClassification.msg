# RBMCDA road-type classification of one road-surface measurement.
std_msgs/Header header          # stamp of the measurement classified
uint8 road_type                 # road type of the highest-weight particle (0 = clutter, 1..T)
float64[] probabilities         # association probabilities, index 0 clutter, then each road type
string[] type_names             # index-aligned with probabilities ("clutter" first)
float64 effective_sample_size
# --- additional outputs ---
uint32 dimension                # d, dimension of the measurement space
uint8[] component_type          # road type id (1..T) of each Gaussian component
float64[] region_means          # weighted component means, row-major (n_components x d)
float64[] region_covariances    # weighted component measurement-region covariances (n_components x d x d)
bool smoothed                   # true on /road/classification_smoothed (fixed-lag or final best particle)
