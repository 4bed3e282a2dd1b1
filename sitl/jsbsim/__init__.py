"""JSBSim's F-16 as a second plant behind the same wire (issue 15).

``aircraft``: the derived aircraft definition (installed ``f16.xml``, FCS bypassed), written
at run time; ``plant``: one JSBSim instance in our state layout; ``trim``: its trim through
our trim's unknowns; ``environment``: the env-like object the lockstep server and the offline
loop drive (``f16-sitl serve --plant jsbsim``, scenario ``aircraft.plant: jsbsim``).
"""
