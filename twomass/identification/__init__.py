"""The plant learned from the rig: fits to break-away ramps and torque steps
(:mod:`~twomass.identification.identify`), to recorded run sets (:mod:`~twomass.identification.runfit`),
and the closed loop design → runs → identify → redesign (:mod:`~twomass.identification.loop`)."""
