# Autonomous emergency braking, driver, standard belt (Östh 2014, Papers III-V).
# Calibration target C1: head forward 153 mm (AHBM, Paper V), +-15 %.
name: aeb_driver_standard
description: AEB 11 m/s^2 for about 1.6 s, driver holding the wheel, standard 3-point belt
occupant: {position: driver}
pulse: {plateau_mps2: 11.0, onset_s: 0.5, ramp_s: 0.3, duration_s: 1.6, release_s: 0.3}
belt: {pretension: {force_n: 0.0}}
control: {anticipatory: false, co_contraction: 0.04}
sim: {end_s: 2.5}
