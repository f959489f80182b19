# Vehicle-input mapping for replay (ahbm run --vehicle-bag, vehicle_source, io/bags.py).
# Default: the graph's own topics, so a bag recorded from the graph (or written by
# `ahbm run --bag`) and a run's timeseries.csv replay as they are.
#
# Per signal: topic/type/field locate the value in a rosbag2 bag (MCAP or sqlite3);
# column names it in a CSV file (time column t_s). SI value = sign * scale * units * value,
# REP-103 (vehicle frame x forward, so braking is negative acceleration).
# stamp: auto (header.stamp if the type has a header, else the bag's log time) | header | log.
# bias: none | pre_onset_median (subtract the median before the onset; for IMUs).
# max_gap_s: a longer gap between samples is an error. optional: a missing topic/column
# gives 0 (only sensible for the pre-tension). Set `pretension: null` for 0 N throughout.
accel:
  topic: /vehicle/accel
  type: geometry_msgs/msg/AccelStamped
  field: accel.linear.x
  column: vehicle_accel_x_mps2
  units: m/s^2          # m/s^2 | g | cm/s^2 | ft/s^2
  sign: 1               # 1: recorded as REP-103; -1: recorded deceleration positive
  scale: 1.0
  stamp: auto
  bias: none
  max_gap_s: 0.05
pretension:
  topic: /vehicle/belt_pretension
  type: geometry_msgs/msg/WrenchStamped
  field: wrench.force.x
  column: pretension_command_n
  units: N              # N | daN | kN | lbf
  sign: 1
  scale: 1.0
  stamp: auto
  optional: true        # no pre-tension topic in the bag -> 0 N
  max_gap_s: 0.05
# Event time. recorded: the bag's time is event time (bags and CSVs of the graph and of
# `ahbm run` are stamped with it). detect / <bag time of the onset, s>: t_event = t_bag -
# t_onset + onset_at_s, so the deceleration onset lands at onset_at_s and t = 0 is a
# settled moment before the pulse (the data must reach back that far).
event:
  onset: recorded       # recorded | detect | <bag time of the onset, s>
  onset_at_s: 0.5
  threshold_mps2: 1.0   # detection: low-pass filtered deceleration above baseline crosses this
  fit_to_mps2: 2.0      # the onset is fitted on the rise up to this deceleration
  filter_s: 0.03        # centred moving-average window of the detection low-pass filter
