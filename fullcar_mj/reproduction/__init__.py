"""The reproduction of the paper: its numbers and captions (paper), the stages that run the jobs
and their cache (stages), the claims read from the outputs (claims, wolf_claims, sweep_tables) in
one vocabulary (statuses) and REPORT.md (report).
"""
