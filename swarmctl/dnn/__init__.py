"""The DNN stage of `swarmctl run`: split inference at each target the leader reaches.

`tasks` turns the planned route into the task stream (`SwarmEnv` on the route), `stage`
decides each task's split with the policy, dispatches it over zenoh and collects the result
(re-planning when a follower is lost), and `setup` opens the run's bus session, policy slot
and vehicles around a flight (`session`: the run's bus name and session; `nodes`: the
`swarmctl node` vehicles found on a router and joined to the run). `submit` (the leader's
side of a task on the bus) and `policy_push` (the operator's side of a hot-swap) are the
ground's bus roles; the vehicles' sides are `vehicles_sim.compute`.
"""
