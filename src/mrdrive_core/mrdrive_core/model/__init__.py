"""Stage 1, the model: rig files -> the torsional line.

``rig`` loads and validates a rig file into a frozen ``Rig``; ``hybrid`` (the
paper's hybrid model, eqs. 1-4 and 8) and ``fem`` (eq. 5) turn it into the one
``linear.LinearLine`` form the plant, the FRFs and the controllers share;
``lines.build_line`` picks the model by name; ``natural_frequencies`` gives a
rig's natural frequencies and the paper's (the fits to them are
``experiments.identification``).  Imports nothing from the other stages.
"""
