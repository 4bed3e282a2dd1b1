"""MAVLink interface of the autopilot: wire codec (``codec``) over pymavlink, fast path.

Import the submodules explicitly (``autopilot.mavlink.codec``); this package imports nothing,
so that ``sitl.link`` can use the wire-format module ``autopilot.mavlink.fastpath`` without
loading the autopilot's decoders.
"""
