"""Mission files and what `swarmctl plan` makes of them.

`files` reads a mission YAML into a typed `Mission`; the planner (`swarmctl.planner`) orders
its targets into a `route.Route`; `builder` turns the route into one MAVLink mission per
vehicle (`items`) and `upload` into ArduPilot's upload layout; `plan_files`, `plan_outputs`,
`route_plot` and `flight_energy` are the files and figures `swarmctl plan` writes. Nothing
here opens a socket or imports `swarmctl.flight` / `swarmctl.dnn`.
"""
