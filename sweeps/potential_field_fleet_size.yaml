# Liao 2014's potential field over the fleet size: N = 3, 10 and 30 quads in the generated grid
# formation (gcs/mission/generated.py: a near-square grid 6 m apart behind a virtual leader, the
# 4-neighbour graph, the paper's gains), 5 seeds each. How do separation, the distance errors and the
# shape error grow with N?
# The generated mission has no random process, so the sweep adds GPS noise for the seeds to
# draw: 0.5 m horizontal / 1 m vertical (our choice: half Liao's low-cost receiver, 1 m / 3 m,
# which would put the 6 m grid's neighbours inside the 3 m separation criterion now and then).
# Our choices: N (the issue's), 5 seeds per N, 90 s (the generated mission's default), batch.
name: potential_field_fleet_size
generated: {kind: grid, duration_s: 90}
simulator: batch
set:
  environment.gps_noise: {horizontal_sigma_m: 0.5, vertical_sigma_m: 1.0}
seeds: {start: 0, count: 5}
axes:
  n_vehicles: [3, 10, 30]
metrics: [min_separation_m, formation_error_rms_m, steady_distance_error_max_m, max_speed_fleet_mps]
timeout_s: 900
