"""What the command-line jobs share: their options and error handling (cli), outputs with metadata
(output), figures (figures), the paper's numbers and captions (paper), the car's Lyapunov exponents
and a label per value (exponents), the sweep's tables (sweep_tables), rerun logging (rerun_log), and
the reproduction's stages, claims and report (stages, claims, report).
"""
