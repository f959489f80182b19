# Autonomous braking, passenger, reversible pre-tensioner 170 N fired 0.2 s before onset
# Target C5 (male passengers, Paper IV): head forward reduced 25-50 % vs the standard belt.
# (Östh 2014, Papers IV-V).
name: aeb_passenger_pretension_170n
description: AEB 11 m/s^2, passenger, motorised pre-tension 170 N from 0.2 s before onset
occupant: {position: passenger}
pulse: {plateau_mps2: 11.0, onset_s: 0.5, ramp_s: 0.3, duration_s: 1.6, release_s: 0.3}
belt: {pretension: {force_n: 170.0, trigger_s: -0.2, rise_s: 0.1}}
control: {anticipatory: false, co_contraction: 0.04}
sim: {end_s: 2.5}
