# A small, fast mission: 6 targets within 2 km of home, a swarm of 4 (leader + 3 followers).
# Schema: docs/mission-files.md. Coordinates east/north in metres from `origin`.
name: demo
origin: {lat: 47.397742, lon: 8.545594, alt_m: 488}  # PX4 SITL home, as `swarmctl sim`
altitude_m: 60
speed_mps: 20
swarm: {vehicles: 4, formation: v, spacing_m: 25}
planner: {method: randomized-greedy, k: 5, theta: 0.5, rho: 0.5,
          processing_rate_gb_per_min: 10, restarts: 64, seed: 1}
targets:
  - {id: T1, east_m: 420.0, north_m: 310.0, task_gb: 12.0}
  - {id: T2, east_m: 950.0, north_m: -180.0, task_gb: 30.0}
  - {id: T3, east_m: 1400.0, north_m: 620.0, task_gb: 8.0}
  - {id: T4, east_m: 600.0, north_m: 1250.0, task_gb: 22.0}
  - {id: T5, east_m: -350.0, north_m: 900.0, task_gb: 15.0}
  - {id: T6, east_m: -700.0, north_m: 150.0, task_gb: 5.0}
