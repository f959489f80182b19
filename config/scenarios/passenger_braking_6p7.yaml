# Passenger braking volunteer tests (Östh 2014, Paper II): 6.7 m/s^2 peak, 1.4 s.
name: passenger_braking_6p7
description: passenger, braking pulse 6.7 m/s^2 peak, 1.4 s, standard belt
occupant: {position: passenger}
pulse: {plateau_mps2: 6.7, onset_s: 0.5, ramp_s: 0.25, duration_s: 1.4, release_s: 0.25}
belt: {pretension: {force_n: 0.0}}
control: {anticipatory: false, co_contraction: 0.04}
sim: {end_s: 2.3}
