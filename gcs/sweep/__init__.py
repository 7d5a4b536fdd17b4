"""`gcs sweep`: Monte-Carlo and parameter sweeps over a mission (issue 18).

spec (the sweep file) -> expand (every combination, validated before anything runs) ->
run_local / run_ray (each run in its own process, retried once) -> results (a row per run,
resumable) -> summary (per axis value) -> report (the sweep's HTML page). cli ties them.
"""
