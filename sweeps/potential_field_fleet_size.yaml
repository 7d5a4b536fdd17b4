# Liao 2014's potential field over the fleet size: N = 3, 10 and 30 quads in the generated grid
# formation (gcs/mission/generated.py: a near-square grid 6 m apart behind a virtual leader, the
# 4-neighbour graph, the paper's gains), 5 seeds each. How do separation, the settle time and the
# shape error grow with N?
# Our choices: N (the issue's), 5 seeds per N, 90 s (the generated mission's default), batch.
name: potential_field_fleet_size
generated: {kind: grid, duration_s: 90}
simulator: batch
seeds: {start: 0, count: 5}
axes:
  n_vehicles: [3, 10, 30]
metrics: [min_separation_m, formation_error_rms_m, formation_error_settle_s, slot_error_max_m]
timeout_s: 900
