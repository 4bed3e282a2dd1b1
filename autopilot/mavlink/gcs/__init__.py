"""The autopilot's ground-station endpoint, sans-IO (:class:`GcsEndpoint`), by job:

- ``endpoint``: feed (deframing, peers, the one target check, dispatch), tick, node hooks;
- ``base``: the shared state, the send queue, STATUSTEXT, the path to the command handler;
- ``config``: :class:`GcsConfig` and the stream table;
- ``commands``: COMMAND_LONG / COMMAND_INT / SET_MODE (the command table);
- ``params``: the parameter protocol;
- ``streams``: telemetry streams and their intervals;
- ``manual``: setpoint streams (MANUAL_CONTROL, SET_ATTITUDE_TARGET, ...) and the failsafe;
- ``missions``: the mission protocol and flying the mission;
- ``routing``: messages addressed to the plant's component, to the plant link and back.
"""

from __future__ import annotations

from autopilot.mavlink.gcs.config import DEFAULT_RATES_HZ, STREAMS, GcsConfig
from autopilot.mavlink.gcs.endpoint import GcsEndpoint
from autopilot.mavlink.gcs.manual import manual_to_targets

__all__ = ["DEFAULT_RATES_HZ", "STREAMS", "GcsConfig", "GcsEndpoint", "manual_to_targets"]
