# Vehicle-input mapping for an IMU log (sensor_msgs/Imu, x forward as mounted, REP-103):
# the longitudinal acceleration is linear_acceleration.x, recorded sign kept; the sensor
# bias (mounting pitch, offset) is removed with the pre-onset median. The log has no belt
# pre-tension, so the pre-tension is 0 N. See config/vehicle_mapping.yaml for every key.
accel:
  topic: /imu/data
  type: sensor_msgs/msg/Imu
  field: linear_acceleration.x
  column: accel_x_mps2
  units: m/s^2
  sign: 1
  scale: 1.0
  stamp: header
  bias: pre_onset_median
  max_gap_s: 0.05
pretension: null
event:
  onset: detect
  onset_at_s: 0.5
  threshold_mps2: 1.0
  fit_to_mps2: 2.0
  filter_s: 0.03
