"""The benchmarks behind `swarmctl bench ...`, apart from the code they measure.

A command module per bench (`bus`, `decision`, `oracle`, `planner`, `policy`, `processes`,
`run`, `set_actors`, `sim`: click options, tables, `--json`; registered by
`swarmctl.cli.benches`) and the harnesses they drive (`bus_codec`, `bus_fleet`,
`planner_gaps`, `processes_pss`, `sim_capacity`), which import the heavy packages and run
real processes. Nothing outside this package and the tests imports it.
"""
