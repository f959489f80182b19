# Sled test of a relaxed volunteer (gain tuning, Östh 2014 Paper V; reflex onset of
# Ejima et al.): 8 m/s^2. Target C4: muscle onset 50-150 ms after acceleration onset.
name: sled_8mps2_passenger
description: relaxed passenger on a sled, 8 m/s^2 pulse with a fast ramp
occupant: {position: passenger}
pulse: {plateau_mps2: 8.0, onset_s: 0.5, ramp_s: 0.1, duration_s: 0.8, release_s: 0.1}
belt: {pretension: {force_n: 0.0}}
control: {anticipatory: false, co_contraction: 0.03}
sim: {end_s: 1.5}
