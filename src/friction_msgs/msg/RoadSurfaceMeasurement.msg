# One road-surface sensor sample (RoadEye-like, typically 20 Hz). Fixed to the field.
std_msgs/Header header
float64[] values                # backscattered intensity per wavelength (3 for RoadEye)
