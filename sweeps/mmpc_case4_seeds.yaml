# Zhao 2012 ch. 4 Case 4 (mission_files/zhao_ch4_case4.yaml): the line formation past a pop-up
# pole sighted 5 m ahead, over 20 seeds of sensor noise. Is separation (>= 0.6 m, the mission's
# d_safe criterion) kept, and is the pole never touched, in every draw?
# Our choices: 20 seeds (the issue's number), the batch simulator, the metrics below.
name: mmpc_case4_seeds
mission: ../mission_files/zhao_ch4_case4.yaml
simulator: batch
seeds: {start: 0, count: 20}
metrics: [min_separation_m, obstacle_clearance_min_m, slot_error_rms_m, waypoint_miss_max_m]
timeout_s: 600
