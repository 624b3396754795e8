# A vehicle-dynamics measurement (a valid mu or a lower bound) as evidence of the road type:
# its likelihood under each particle's own hypothesis, from the friction fusion to the
# classifier's particle weights (docs/design.md, "Friction evidence is road-type evidence").
std_msgs/Header header          # stamp of the tyre measurement (the valid mu or the bound)
string run_id                   # the classifier run whose particles these are (ParticleSet.run_id)
uint64 step                     # the classifier step whose particle set the values refer to (ParticleSet.step)
uint8 kind                      # 1: a valid mu, 2: a lower bound
float64[] log_likelihood        # log p(measurement | particle i's associations and mu filter), one per particle
