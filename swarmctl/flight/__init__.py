"""Flying: `swarmctl run` from the uploaded missions to report.json.

`controller` uploads, starts and follows the swarm through a `transport.Transport`
(`link.UdpTransport`: MAVSDK commanding, pymavlink listening, `signing_relay` for MAVLink 2
signing); `state`, `odometer`, `preflight` and `tlog` keep the ground's view of it;
`processes` and `nodes` run the vehicles (one OS process each, or `swarmctl node` hosts);
`run` ties a flight together, and `outcome`, `report`, `plot` and `live_view` say how it
went. The flight room reads `swarmctl.mission`; only `nodes` reaches into the DNN stage (for
its bus session), and only inside a function.
"""
