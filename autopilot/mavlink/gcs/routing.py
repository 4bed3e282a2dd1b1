"""Routing to the plant's component: ground-station messages addressed to the plant go to
the plant link, the plant's answers come back to the ground station that asked.

MAVLink routing by target system and component (the MAVLink "Routing" rules, as
mavlink-router and ArduPilot's ``MAVLink_routing`` apply them): a message on the
ground-station link whose ``target_system`` / ``target_component`` is the plant's
(``autopilot.protocol.PLANT_SYSID`` / ``PLANT_COMPID``; exactly, broadcasts stay with the
autopilot) is not the autopilot's to handle: it is forwarded, sender's ids and sequence
number kept, to the plant link (re-signed there when that link is signed: the ground-station
signature was checked here and belongs to the other link). The plant's answers to such
requests (PARAM_VALUE, PARAM_ERROR, STATUSTEXT, COMMAND_ACK from the plant's ids: they carry
no target) go back to the ground station that last spoke to the plant, signed as everything
on the ground-station link is. This is how a ground station reaches the plant's live
``SIM_*`` parameters (``sitl.simparams``) through the autopilot. Everything else is
unchanged.

Counters: ``routed_to_plant``, ``routed_from_plant``, ``unrouted`` (a plant answer with no
ground station to take it).
"""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as _apm

from autopilot import protocol
from autopilot.mavlink.gcs.base import EndpointBase, Peer

__all__ = ["PLANT_ANSWERS", "RoutingMixin"]

PLANT_ANSWERS = frozenset({"PARAM_VALUE", "PARAM_ERROR", "STATUSTEXT", "COMMAND_ACK"})
"""Messages of the plant that answer a routed request."""


class RoutingMixin(EndpointBase):
    """Plant routing of the ground-station endpoint (see the module docstring)."""

    routed_to_plant = 0
    """Ground-station messages forwarded to the plant link."""
    routed_from_plant = 0
    """Plant answers forwarded to a ground station."""
    unrouted = 0
    """Plant answers dropped: no ground station had spoken to the plant."""

    def _routing_init(self) -> None:
        self._for_plant: list[bytes] = []
        self._plant_asker: Any = None  # address of the ground station that last asked
        self._repack = _apm.MAVLink(None, 0, 0)  # packs with the original sender's ids

    def _route_to_plant(self, peer: Peer, msg: Any, sysid: int, compid: int, seq: int) -> bool:
        """Forward ``msg`` if it is addressed to the plant (True: routed, not ours)."""
        if (getattr(msg, "target_system", None) != protocol.PLANT_SYSID
                or getattr(msg, "target_component", None) != protocol.PLANT_COMPID):
            return False
        self._for_plant.append(self._packed(msg, sysid, compid, seq))
        self._plant_asker = peer.addr
        self.routed_to_plant += 1
        return True

    def take_for_plant(self) -> list[bytes]:
        """Unsigned datagrams for the plant link since the last call (drains them)."""
        out, self._for_plant = self._for_plant, []
        return out

    def from_plant(self, msg: Any, sysid: int, compid: int, seq: int) -> bool:
        """A message the plant sent outside its frames: forwarded to the ground station that
        asked when it is an answer (True: forwarded)."""
        if (sysid != protocol.PLANT_SYSID or compid != protocol.PLANT_COMPID
                or msg.get_type() not in PLANT_ANSWERS):
            return False
        asker = self._plant_asker
        if asker is None or asker not in self._peers:
            self.unrouted += 1
            return False
        enc = _apm.MAVLink(None, sysid, compid)
        self.signer.configure(enc)  # signed like everything on the ground-station link
        enc.seq = seq
        try:
            self.enqueue(msg.pack(enc), asker)
        except Exception:  # noqa: BLE001 - a value pymavlink cannot pack: drop, count
            self.stats.internal_errors += 1
            return False
        self.routed_from_plant += 1
        return True

    def _packed(self, msg: Any, sysid: int, compid: int, seq: int) -> bytes:
        enc = self._repack
        enc.srcSystem, enc.srcComponent, enc.seq = sysid, compid, seq
        return bytes(msg.pack(enc))
