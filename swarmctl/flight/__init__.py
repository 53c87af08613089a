"""Flying: `swarmctl run` from the uploaded missions to report.json.

`controller` uploads, starts and follows the swarm through a `transport.Transport`
(`link.UdpTransport`: MAVSDK commanding, pymavlink listening, `signing_relay` for MAVLink 2
signing); `state`, `odometer`, `preflight` and `tlog` keep the ground's view of it;
`processes` runs the vehicles as OS processes of their own (the `swarmctl node` vehicles,
found and joined over the bus, are `swarmctl.dnn.nodes`); `run` ties a flight together, and
`outcome`, `report`, `plot` and `live_view` say how it went. The flight room reads
`swarmctl.mission` and nothing of the DNN stage.
"""
