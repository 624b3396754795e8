# What the friction fusion needs to mirror the classifier's particle set, one per classified measurement.
std_msgs/Header header          # stamp of the road measurement of this step
string run_id                   # changes whenever the classifier (re)starts: a new run means re-synchronise
uint64 step                     # 0-based step counter within the run (consecutive; a gap means lost messages)
uint32[] ancestors              # particle i of this step descends from particle ancestors[i] of the previous step
uint8[] associations            # association drawn by particle i for this measurement (0 clutter, 1..T)
float64[] weights               # normalised importance weight of particle i after this step's update
# --- road types born on line (appended) ---
string[] type_names             # name of each association id 1..T+G (trained, then born new_1, ...); empty: as configured
