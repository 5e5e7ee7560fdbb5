"""Ground side of the MAVLink mission protocol: sans-IO state machines, codec, transports, client.

Import from the defining modules (``gcqap_mission.mavlink.client`` ...); this package re-exports
nothing so that importing it stays cheap (pymavlink loads only with the codec).
"""

__all__: list[str] = []
