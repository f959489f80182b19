# Real-traffic autonomous braking at 4 m/s^2 (Carlsson & Davidsson 2011, in Östh 2014).
# Target C3: head forward 96 mm mean, SD 47 mm.
name: aeb_passenger_4mps2
description: passenger, autonomous braking 4 m/s^2, standard belt (below the lock threshold)
occupant: {position: passenger}
pulse: {plateau_mps2: 4.0, onset_s: 0.5, ramp_s: 0.3, duration_s: 1.6, release_s: 0.3}
belt: {pretension: {force_n: 0.0}}
control: {anticipatory: false, co_contraction: 0.04}
sim: {end_s: 2.5}
