# ChassisSignals from the powertrain CAN of a Volkswagen MQB car (front-wheel drive, DQ/DSG gearbox),
# for the public DBC opendbc/dbc/vw_mqb.dbc of commaai/opendbc (as of commit 7343a66d4, 2026-08-22), which the
# user brings (docs/can.md: how to check this mapping against it, and the entries to set for a car).
description: Volkswagen MQB (opendbc vw_mqb.dbc), front-wheel drive with a DQ gearbox
wheel_radius: 0.316           # [m] SET FOR THE CAR: radius the ESC turns wheel rotation into km/h with
timeout: 0.1                  # [s]: the public DBC gives no cycle times
fields:
  wheel_speed:                # ESP_19 carries rear left, rear right, front left, front right (HL HR VL VR)
    front_left:  {message: ESP_19, signal: ESP_VL_Radgeschw_02, unit: km/h, timeout: 0.05}
    front_right: {message: ESP_19, signal: ESP_VR_Radgeschw_02, unit: km/h, timeout: 0.05}
    rear_left:   {message: ESP_19, signal: ESP_HL_Radgeschw_02, unit: km/h, timeout: 0.05}
    rear_right:  {message: ESP_19, signal: ESP_HR_Radgeschw_02, unit: km/h, timeout: 0.05}
  # engine torque times the gearbox's current ratio GE_Uefkt; gear_ratio: the final drive if
  # GE_Uefkt leaves it out (check it: docs/can.md)
  driveshaft_torque:
    message: Motor_11
    signal: MO_Mom_Ist_Summe
    unit: N m
    gear_ratio_signal: {message: Getriebe_11, signal: GE_Uefkt}
    gear_ratio: 1.0
    timeout: 0.05
  # steering-wheel angle, magnitude and sign bit (1: right); SET steering_ratio FOR THE CAR
  # (progressive racks: the ratio near centre)
  steering_angle: {message: LWI_01, signal: LWI_Lenkradwinkel, sign_signal: LWI_VZ_Lenkradwinkel,
                   unit: deg, steering_ratio: 15.0, timeout: 0.05}
  # magnitude and sign bit; the sign convention is not in the DBC: check it in a left turn
  yaw_rate: {message: ESP_02, signal: ESP_Gierrate, sign_signal: ESP_VZ_Gierrate, unit: deg/s}
  longitudinal_acceleration: {message: ESP_02, signal: ESP_Laengsbeschl, unit: m/s^2}
  lateral_acceleration: {message: ESP_02, signal: ESP_Querbeschleunigung, unit: g}
  brake_active: {message: ESP_05, signal: ESP_Fahrer_bremst}
