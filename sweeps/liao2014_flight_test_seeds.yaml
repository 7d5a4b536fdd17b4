# Liao 2014's flight test (mission_files/liao2014_flight_test.yaml: 4 m/s north-west wind with
# Dryden turbulence, the paper's low-cost GPS) over 50 seeds. The mission's seed draws the GPS
# noise and the turbulence, so 50 seeds are 50 draws of the same conditions: how often does the
# potential field keep the criteria the paper's Section V implies (its one flight met them)?
# Our choices: 50 seeds (the issue's number), the batch simulator (simulator: sitl flies each
# run over MAVLink in lockstep instead, some 10x slower), the metrics below.
#   python -m gcs sweep sweeps/liao2014_flight_test_seeds.yaml [--workers N] [--ray ADDRESS]
name: liao2014_flight_test_seeds
mission: ../mission_files/liao2014_flight_test.yaml
simulator: batch
seeds: {start: 1, count: 50}
metrics:
  - min_separation_m
  - steady_horizontal_distance_error_max_m
  - steady_vertical_distance_error_max_m
  - leader_path_deviation_max_m
timeout_s: 900    # ours: a 400 s batch run takes 10-60 s on a loaded 2-core machine
