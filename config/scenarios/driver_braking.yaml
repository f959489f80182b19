# Driver-initiated braking (Östh 2014, Paper VI): anticipatory postural control on and
# driver bracing (higher co-contraction). Target C6: head forward reduced 50-80 %
# against aeb_driver_standard with the same pulse.
name: driver_braking
description: driver brakes 11 m/s^2 themselves, anticipatory reference and bracing
occupant: {position: driver}
pulse: {plateau_mps2: 11.0, onset_s: 0.5, ramp_s: 0.3, duration_s: 1.6, release_s: 0.3}
belt: {pretension: {force_n: 0.0}}
control: {anticipatory: true, co_contraction: 0.10}
sim: {end_s: 2.5}
