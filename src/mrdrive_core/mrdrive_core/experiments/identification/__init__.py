"""Parameter identification, in one place: every rig or motor parameter the
paper does not print, fitted to a datum it does print.

``calibrate``  model updating of the line: chosen rig parameters fitted to
               natural frequencies and the total inertia (the paper's f1,
               f3 and J, ``model.natural_frequencies``; on a real rig the
               measured ones): ``fit``, ``fit_paper``.
``unknowns``   the rig's remaining unknowns from uncontrolled runs only: f2
               (with f1, f3, J held), the line damping, the ring inertia
               (the MR drum design), the identification table and writing
               the values into a rig file (``identify``, ``mrdrive
               identify``).
``from_log``   model updating from a rig's own recordings of off and
               passive start-ups (encoders and torque meters only): the
               stiffness, damping, ring and motor-circuit scales by
               re-simulating the batch core (``fit_record``, ``mrdrive
               identify --from``; docs/identification.md section 9).
``motor``      the paper's five motor figures computed from the model, their
               targets and the fit of the motor parameters to them
               (``figures``, ``compare``, ``TARGETS``, ``fit_params``,
               ``mrdrive motor``).

docs/identification.md and docs/motor.md hold the arguments and numbers.
"""
