"""The car's studies: what the package exports beyond the engine (its Lyapunov exponents and a
label per value, its periodic orbits continued, scans of many runs), computed from the engine and
the reference with the estimators of analysis/. No command line, no files, no cluster here.
"""
