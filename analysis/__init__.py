"""Engine-agnostic analysis of forced oscillators (numpy/scipy only; never MuJoCo, never a cluster).

Inputs are plain arrays (t, x, v, strobe points) or the step / tangent-map protocol of a map:
``step(X) -> X_next`` advances states one interval, ``tangent_step(x) -> (x_next, J)`` also
returns the Jacobian. One module per concept:

* :mod:`analysis.sections` -- Poincare sections: ``stroboscopic`` and hyperplane ``poincaresos``;
* :mod:`analysis.periodicity` -- ``recurrence_period``, the one periodicity detector;
* :mod:`analysis.classify` -- ``classify``: periodic / quasi-periodic / chaotic / divergent;
* :mod:`analysis.exponents` -- ``lyapunov``, ``lyapunov_many``, ``lyapunovspectrum``;
* :mod:`analysis.wolf` -- ``wolf``: Wolf et al. (1985) from one scalar series, checked by
  :mod:`analysis.surrogates` (``determinism``: iAAFT surrogates, a rank test); the delay embedding
  both use is :mod:`analysis.embedding`;
* :mod:`analysis.frequency_response` -- jumps and non-period-1 regions of stepped-sine sweeps;
* :mod:`analysis.recording` -- the rerun recording format, read back without MuJoCo;
* :mod:`analysis.validate` -- ``ParameterError`` and the argument checks every layer uses.

Results share one vocabulary: ``ok`` (did it work), ``reason`` (why not; empty when ok) and
``units``; exponents are in nats per unit of time with ``*_bits`` views.
"""
