# Autonomous emergency braking, passenger, standard belt (Östh 2014, Papers III-V).
# Calibration target C2: head forward 232 mm (AHBM, Paper V), +-15 %.
name: aeb_passenger_standard
description: AEB 11 m/s^2 for about 1.6 s, passenger, hands on the thighs, standard 3-point belt
occupant: {position: passenger}
pulse: {plateau_mps2: 11.0, onset_s: 0.5, ramp_s: 0.3, duration_s: 1.6, release_s: 0.3}
belt: {pretension: {force_n: 0.0}}
control: {anticipatory: false, co_contraction: 0.04}
sim: {end_s: 2.5}
